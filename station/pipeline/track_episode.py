"""Closed-loop trials: a conveyor or handover scenario, the servo and the tracking supervisor in
one diagram (:func:`make_track_diagram`), one seeded trial (:func:`run_track_trial`), many
through the batch runner (:func:`run_track_trials`) and their totals (:func:`summarize_track`).

A trial's seed picks the carried object (category ``TRACK_CATEGORIES[seed % n]``, its size
and yaw from the seed) and jitters where the mover starts (conveyor: +-6 cm across the belt;
handover: +-4 cm each way), so trials differ while each repeats bit for bit.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from perception.detectors import Detector
from station.camera_frames import camera_spec
from station.cameras import intrinsics_matrix
from station.detection import detection_workspace, scenario_detector
from station.errors import StationError
from station.mover import grip_released, place_carried, release
from station.pipeline.capture import connect_camera, robot_render_labels
from station.pipeline.servo import GraspServo, ServoLimits
from station.pipeline.track_state import TrackOutcome
from station.pipeline.track_targets import TrackConfig
from station.pipeline.tracking import TrackSupervisor
from station.planning_model import make_planning_model
from station.scenario import ProceduralObject, Scenario, dump_scenario, load_scenario_text
from station.station_builder import Station, make_station

#: The carried objects' categories, cycled by trial seed.
TRACK_CATEGORIES = ("cuboid", "soda_can", "bottle", "mug", "cylinder")
#: Simulated seconds per AdvanceTo between the trial loop's checks (release, the end).
CHUNK = 0.1
#: Simulated seconds the cell rests before the mover starts and tracking begins.
SETTLE = 0.3


@dataclasses.dataclass
class TrackDiagram:
    """The built closed loop: diagram and handles."""

    diagram: Diagram
    station: Station
    servo: GraspServo
    supervisor: TrackSupervisor
    config: TrackConfig


def make_track_diagram(
    scenario: Scenario,
    config: TrackConfig | None = None,
    *,
    detector: Detector | None = None,
    detector_name: str = "antipodal",
    limits: ServoLimits | None = None,
    meshcat: Meshcat | None = None,
) -> TrackDiagram:
    """Station (with its mover), servo and tracking supervisor for ``scenario`` (which needs
    a ``mover`` and a camera with a label image)."""
    cfg = config or TrackConfig()
    if not scenario.mover.kind:
        raise StationError(
            "closed-loop tracking needs a moving object: give the scenario a mover "
            "(mover: {kind: conveyor} or {kind: handover}; the named scenarios conveyor and "
            "handover have one)"
        )
    if not scenario.cameras:
        raise StationError("closed-loop tracking needs a camera; add one under 'cameras'")
    detector = detector or scenario_detector(scenario, detector_name)
    station = make_station(scenario, meshcat=meshcat, cameras=True)
    spec = camera_spec(station, None)
    if not spec.label_image:
        raise StationError(f"camera {spec.name!r} needs label_image: true (the robot filter)")
    model = make_planning_model(scenario)
    arm = model.ur5e_arm()
    checker = model.collision_checker(padding=0.005)
    lim = limits or ServoLimits()
    q0 = np.asarray(scenario.arm.initial_q, float)
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    servo = builder.AddSystem(GraspServo(arm, q0, lim, checker))
    servo.set_name("servo")
    sup = builder.AddSystem(
        TrackSupervisor(
            detector,
            arm,
            station.gripper_spec,
            cfg,
            K=intrinsics_matrix(spec),
            camera=spec.name,
            robot_labels=robot_render_labels(station),
            carried_body_index=int(station.objects[0].body.index()),
            workspace=detection_workspace(scenario),
            checker=checker,
            v_max=np.asarray(lim.v_max),
            a_max=np.asarray(lim.a_max),
            hands_over=scenario.mover.kind == "handover",
            look_q=np.asarray(scenario.arm.initial_q, float),
        )
    )
    sup.set_name("track_supervisor")
    c = builder.Connect
    c(servo.GetOutputPort("arm_desired_state"), st.GetInputPort("arm.desired_state"))
    c(servo.GetOutputPort("arm_desired_acceleration"), st.GetInputPort("arm.desired_acceleration"))
    c(sup.GetOutputPort("servo_target"), servo.GetInputPort("target"))
    c(sup.GetOutputPort("gripper_command"), st.GetInputPort("gripper.command"))
    c(st.GetOutputPort("arm.measured_state"), sup.GetInputPort("arm_measured_state"))
    c(servo.GetOutputPort("arm_desired_state"), sup.GetInputPort("arm_desired_state"))
    c(servo.GetOutputPort("arm_desired_acceleration"), sup.GetInputPort("arm_desired_acceleration"))
    c(st.GetOutputPort("gripper.measured_width"), sup.GetInputPort("gripper_width"))
    c(st.GetOutputPort("gripper.measured_force"), sup.GetInputPort("gripper_force"))
    connect_camera(builder, st, sup, spec.name)
    c(st.GetOutputPort("body_poses"), sup.GetInputPort("body_poses"))
    return TrackDiagram(builder.Build(), station, servo, sup, cfg)


@dataclasses.dataclass
class TrackResult:
    """One closed-loop trial: its outcome and message, the carried object, when the gripper
    closed (simulated s after the start; the last close), the perception rate and latency
    (simulated), the detector's wall time per frame, the servo's largest joint speed and
    acceleration as a share of their limits, wall and simulated time, the detector's name and
    how many times the gripper closed (a failed close is retried, ``TrackConfig.retries``)."""

    seed: int
    kind: str
    speed: float
    outcome: TrackOutcome
    message: str
    object: str
    t_grasp: float | None
    frames: int
    perception_hz: float
    latency_s: float
    detect_ms_median: float | None
    max_v_ratio: float
    max_a_ratio: float
    wall_s: float
    sim_time: float
    detector: str = ""
    closes: int = 0

    @classmethod
    def failed(
        cls, seed: int, kind: str, speed: float, message: str, wall_s: float, detector: str
    ) -> TrackResult:
        """A trial that could not run (its task raised): a simulation error with ``message``."""
        return cls(
            seed, kind, speed, TrackOutcome.SIMULATION_ERROR, message, "", None, 0, 0.0, 0.0,
            None, 0.0, 0.0, wall_s, 0.0, detector,
        )  # fmt: skip

    @property
    def success(self) -> bool:
        return self.outcome is TrackOutcome.SUCCESS

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["outcome"] = self.outcome.value
        d["success"] = self.success
        return d


def trial_scenario(
    scenario: Scenario, seed: int, categories: Sequence[str] | None = TRACK_CATEGORIES
) -> Scenario:
    """The scenario of trial ``seed``: the mover's start jittered from the seed; the object
    of category ``categories[seed % n]`` (None: the scenario's own objects, sized by the
    seed)."""
    s = copy.deepcopy(scenario)
    s.random_seed = int(seed)
    rng = np.random.default_rng([int(seed), 4049])
    if categories:
        s.objects = [ProceduralObject(category=categories[int(seed) % len(categories)])]
    m = s.mover
    if m.kind == "conveyor":
        d = np.asarray(m.direction, float) / np.linalg.norm(m.direction)
        across = np.array([-d[1], d[0]])
        m.start = [float(x) for x in np.asarray(m.start) + rng.uniform(-0.06, 0.06) * across]
    elif m.kind == "handover":
        m.start = [float(x) for x in np.asarray(m.start) + rng.uniform(-0.04, 0.04, 3)]
    return s


def run_track_trial(
    scenario: Scenario,
    seed: int,
    config: TrackConfig | None = None,
    *,
    detector: Detector | None = None,
    detector_name: str = "antipodal",
    limits: ServoLimits | None = None,
    replay: str | Path | None = None,
    categories: Sequence[str] | None = TRACK_CATEGORIES,
) -> TrackResult:
    """One seeded trial on ``scenario`` (see :func:`trial_scenario` for ``categories``). A
    Drake simulation error ends it with that reason (never raised)."""
    cfg = dataclasses.replace(config or TrackConfig(), seed=int(seed))
    t_wall = time.perf_counter()
    sc = trial_scenario(scenario, seed, categories)
    meshcat = None
    if replay is not None:
        from station.replay import frame_cell, make_meshcat

        meshcat = make_meshcat()
        frame_cell(meshcat)
    td = make_track_diagram(
        sc, cfg, detector=detector, detector_name=detector_name, limits=limits, meshcat=meshcat
    )
    st = td.station
    sim = Simulator(td.diagram)
    root = sim.get_mutable_context()
    rng = np.random.default_rng([int(seed), 77])
    place_carried(st, root, float(rng.uniform(-np.pi, np.pi)))
    st.mover_driver.set_start(st.mover_driver.GetMyMutableContextFromRoot(root), SETTLE)
    sim.Initialize()
    if meshcat is not None:
        from station.replay import start_recording

        start_recording(meshcat)
    sup = td.supervisor
    ctx = sup.GetMyMutableContextFromRoot(root)
    message = ""
    try:
        sim.AdvanceTo(SETTLE)
        sup.start(ctx, st.gripper_spec.max_opening)
        while not sup.finished(ctx):
            if root.get_time() > SETTLE + cfg.max_time + 10.0:
                sup.stop(ctx, TrackOutcome.NOT_REACHED, "the trial ran out of time")
                break
            sim.AdvanceTo(root.get_time() + CHUNK)
            if sup.state(ctx).release_requested and not grip_released(st, root):
                release(st, root)
    except RuntimeError as e:
        message = " ".join(str(e).split())[:300]
        sup.stop(ctx, TrackOutcome.SIMULATION_ERROR, f"simulation error: {message}")
    s = sup.state(ctx)
    tracked_s = max(root.get_time() - SETTLE, 1e-9)
    result = TrackResult(
        seed=int(seed),
        kind=sc.mover.kind,
        speed=float(sc.mover.speed),
        outcome=s.outcome or TrackOutcome.NOT_REACHED,
        message=s.message,
        object=st.objects[0].name,
        t_grasp=s.t_grasp,
        frames=len(s.detect_ms),  # detections (frames during the close track the object only)
        # detections per simulated second spent detecting (a close has none)
        perception_hz=len(s.detect_ms) / max(min(s.detect_time, tracked_s), 1e-9),
        latency_s=cfg.perception_period,
        detect_ms_median=float(np.median(s.detect_ms)) if s.detect_ms else None,
        max_v_ratio=s.max_v_ratio,
        max_a_ratio=s.max_a_ratio,
        wall_s=time.perf_counter() - t_wall,
        sim_time=root.get_time(),
        detector=td.supervisor.detector.name,
        closes=s.closes,
    )
    if meshcat is not None:
        from station.replay import write_html_replay

        write_html_replay(meshcat, replay)
    return result


@dataclasses.dataclass(frozen=True)
class TrackJob:
    """What every trial task shares (picklable)."""

    scenario_yaml: str
    config: TrackConfig
    seeds: tuple[int, ...]
    detector: str = "antipodal"
    replay_first: str | None = None
    categories: tuple[str, ...] | None = TRACK_CATEGORIES


def track_task(job: TrackJob, index: int) -> TrackResult:
    """Task ``index``: the trial with seed ``job.seeds[index]`` (runs in a worker)."""
    scenario = load_scenario_text(job.scenario_yaml)
    replay = job.replay_first if index == 0 else None
    return run_track_trial(
        scenario,
        job.seeds[index],
        job.config,
        detector_name=job.detector,
        replay=replay,
        categories=job.categories,
    )


def run_track_trials(
    scenario: Scenario,
    seeds: list[int],
    config: TrackConfig | None = None,
    *,
    detector: str = "antipodal",
    replay_first: str | Path | None = None,
    workers: int | None = 1,
    progress: bool = True,
    categories: Sequence[str] | None = TRACK_CATEGORIES,
) -> list[TrackResult]:
    """One trial per seed through the batch runner, in seed order; a trial that raises comes
    back as a ``SIMULATION_ERROR`` result with the error (nothing lost)."""
    from station.runner import run_batch

    seeds = [int(s) for s in seeds]
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise StationError(f"seeds must be distinct integers >= 0 (at least one), got {seeds}")
    job = TrackJob(
        dump_scenario(scenario),
        config or TrackConfig(),
        tuple(seeds),
        detector,
        str(Path(replay_first).resolve()) if replay_first else None,
        tuple(categories) if categories else None,
    )
    batch = run_batch(track_task, job, len(seeds), workers=workers, progress=progress,
                      desc="trials")  # fmt: skip
    out = []
    for r, seed in zip(batch.results, seeds, strict=True):
        if r.ok:
            out.append(r.value)
        else:
            out.append(
                TrackResult.failed(
                    seed,
                    scenario.mover.kind,
                    scenario.mover.speed,
                    f"task failed: {r.error}",
                    r.wall_s,
                    detector,
                )  # fmt: skip
            )
    return out


def summarize_track(results: list[TrackResult]) -> dict[str, Any]:
    """Totals: ``success_rate``, ``trials``, ``perception_hz`` (median, simulated),
    ``latency_s``, ``detect_ms`` (median wall time per frame), the failure counts, the
    largest servo speed and acceleration ratios, and wall seconds per trial."""
    if not results:
        return {"trials": 0, "success_rate": None}
    failures: dict[str, int] = {}
    for r in results:
        if not r.success:
            failures[r.outcome.value] = failures.get(r.outcome.value, 0) + 1
    ms = [r.detect_ms_median for r in results if r.detect_ms_median is not None]
    return {
        "trials": len(results),
        "success_rate": sum(r.success for r in results) / len(results),
        "perception_hz": float(np.median([r.perception_hz for r in results])),
        "latency_s": float(np.median([r.latency_s for r in results])),
        "detect_ms": float(np.median(ms)) if ms else None,
        "max_v_ratio": max(r.max_v_ratio for r in results),
        "max_a_ratio": max(r.max_a_ratio for r in results),
        "wall_s_per_trial": float(np.mean([r.wall_s for r in results])),
        "failures": failures,
    }
