"""The pick supervisor: a Drake ``LeafSystem`` with discrete (abstract) state that runs
clutter clearance, attempt by attempt, by sending plans to the trajectory executor.

Each ``control_period`` it looks at its inputs and, by phase:

* ``CAPTURE`` (the arm at home, the executor idle): end the episode when the table is clear
  or the attempts are spent; else render the camera (only now: images are pulled from the
  camera ports when a frame is captured), filter the robot out, get grasps from the source,
  leave out those on objects given up (``max_failures_per_object`` closes on them missed or
  slipped), prefer those away from earlier failures (else the fallback's), select, plan,
  and append the plan (open, transit, approach, close, lift) to the executor. No grasp
  ends the episode; no plan ends the attempt.
* ``PICKING``: when the executor is done, check the hold (gripper width and force). Held:
  plan to the bin, open, home (``TRANSPORT``). Not held: open and home (``RETURN``); the
  attempt slipped in the lift if the gripper read a hold as the lift began, else it missed.
* ``TRANSPORT`` / ``RETURN``: when done, record the outcome (with the objects the attempt
  knocked off the table) and capture again.
* In any motion, a tracking error over ``max_tracking_error`` or a motion running
  ``motion_timeout`` past its plan means the arm hit something: cancel (``STOPPING``: the
  executor blends to rest), then go home (retreating up first if the arm is in collision),
  and record a collision.

Outcomes are judged from the simulation's body poses (``body_poses``, ground truth for the
record only; no decision of the pipeline's uses it except ending the episode when the table
is clear; ``station.pipeline.judge``): the lifted object is the one that rose with the lift;
it succeeded when it lies in the bin after the transport.

Ports: inputs ``arm_measured_state`` (12), ``arm_desired_state`` (12, the executor's),
``executor_done`` (1), ``executor_progress`` (2, the executor's), ``gripper_width`` (1)
[m], ``gripper_force`` (1) [N],
``color_image``, ``depth_image``, ``label_image``, ``X_WC`` (the camera's, abstract) and
``body_poses`` (abstract); outputs ``executor_command`` (abstract ``ExecutorCommand``) and
``phase`` (1: the :class:`Phase` index).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem, State

from planning import CommandKind, ExecutorCommand, GripperCommand
from planning.system_lifetime import weak_callback
from station.pipeline.attempt_grasps import attempt_grasps, fallback_pick
from station.pipeline.capture import declare_camera_inputs, filtered, frame_from_inputs
from station.pipeline.config import PipelineConfig
from station.pipeline.failure_memory import (
    FAILED_HISTORY,
    FAILED_MEMORY,
    grasp_place,
    remembered,
)
from station.pipeline.hold import gripper_holds
from station.pipeline.judge import Judge, Whereabouts, knocked_off, transport_outcome
from station.pipeline.planner import PipelinePlanner
from station.pipeline.records import AttemptRecord, Outcome
from station.pipeline.selection import (
    GraspSelector,
    perceive,
    scene_cloud_config,
)
from station.pipeline.sources import GraspSource, used_source

#: The close ends when the squeeze has read as built on this many control periods in a row.
SQUEEZE_PERIODS = 2
#: ... built: the force high and the opening changing slower than this [m/s] (the force
#: reading is the fingers' actuator effort, high too while they lag behind the set point).
SQUEEZE_STILL = 0.01


class Phase(enum.Enum):
    IDLE = 0
    CAPTURE = 1
    PICKING = 2
    TRANSPORT = 3
    RETURN = 4
    DONE = 5
    STOPPING = 6


@dataclasses.dataclass(frozen=True)
class SupervisorState:
    """The supervisor's state (immutable: replaced, never mutated)."""

    phase: Phase = Phase.IDLE
    attempt: int = 0
    seq: int = -1
    command: ExecutorCommand = ExecutorCommand()
    deadline: float = math.inf
    max_error: float = 0.0
    current: AttemptRecord | None = None
    start_z: tuple[float, ...] = ()
    on_table_at_capture: tuple[str, ...] = ()
    motion_wall: float = 0.0
    item_names: tuple[str, ...] = ()
    item_offset: int = 0
    carried_G: np.ndarray | None = None
    records: tuple[AttemptRecord, ...] = ()
    ended: str = ""
    initial_on_table: tuple[str, ...] = ()
    failed_at: tuple[tuple[float, float, float], ...] = ()  # where planning failed (W)
    lost_at: tuple[tuple[float, float, float], ...] = ()  # where a close missed or slipped (W)
    closed_on: tuple[float, float] | None = None  # gripper (width m, force N) as the lift began
    over_bin: tuple[float, float] | None = None  # ... as the opening over the bin began
    after_close: tuple = ()  # the pick's items after its close (the lift), until it is sent
    squeezed: int = 0  # control periods in a row the close has read a built squeeze
    close_width: float | None = None  # the opening at the close's last control period [m]

    def __deepcopy__(self, memo: dict) -> SupervisorState:
        return self  # immutable


class PickSupervisor(LeafSystem):
    """Runs clutter clearance (module docstring)."""

    def __init__(
        self,
        planner: PipelinePlanner,
        source: GraspSource,
        selector: GraspSelector,
        config: PipelineConfig,
        *,
        K: np.ndarray,
        camera: str,
        object_names: list[str],
        object_body_indices: list[int],
        robot_labels: set[int],
        object_labels: list[set[int]],
        workspace: list[float] | None = None,
    ) -> None:
        super().__init__()
        self.planner = planner
        self.source = source
        self.selector = selector
        self.config = config
        self.K = np.asarray(K, float)
        self.camera = camera
        self.object_names = list(object_names)
        self.object_bodies = list(object_body_indices)
        self.judge = Judge(tuple(self.object_names), np.asarray(planner.drop_W, float))
        self.robot_labels = set(robot_labels)
        self.object_labels = [set(x) for x in object_labels]
        self.cloud_config = scene_cloud_config(workspace)
        self._state = self.DeclareAbstractState(AbstractValue.Make(SupervisorState()))
        self.DeclareVectorInputPort("arm_measured_state", 12)
        self.DeclareVectorInputPort("arm_desired_state", 12)
        self.DeclareVectorInputPort("executor_done", 1)
        self.DeclareVectorInputPort("executor_progress", 2)
        self.DeclareVectorInputPort("gripper_width", 1)
        self.DeclareVectorInputPort("gripper_force", 1)
        declare_camera_inputs(self)
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "executor_command",
            lambda: AbstractValue.Make(ExecutorCommand()),
            weak_callback(self._calc_command),
            prerequisites_of_calc=ticket,
        )
        self.DeclareVectorOutputPort(
            "phase", 1, weak_callback(self._calc_phase), prerequisites_of_calc=ticket
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            config.control_period, 0.0, weak_callback(self._update)
        )

    # ----------------------------------------------------------------- public helpers
    def state(self, context: Context) -> SupervisorState:
        return context.get_abstract_state(self._state).get_value()

    def start(self, context: Context) -> None:
        """Begin the episode now (call with the supervisor's own context, after the clutter
        has settled): the objects on the table now are the ones to clear."""
        on_table = tuple(self.on_table(context))
        context.SetAbstractState(
            self._state, SupervisorState(phase=Phase.CAPTURE, initial_on_table=on_table)
        )

    def finished(self, context: Context) -> bool:
        return self.state(context).phase is Phase.DONE

    def stop(self, context: Context, reason: str) -> None:
        """End the episode from outside (a time limit, a simulation error): the attempt in
        progress is recorded with ``reason``."""
        s = self.state(context)
        records = s.records
        if s.current is not None:
            cur = dataclasses.replace(s.current, outcome=Outcome.SIMULATION_ERROR, message=reason)
            records = records + (cur,)
        context.SetAbstractState(
            self._state,
            dataclasses.replace(s, phase=Phase.DONE, current=None, records=records, ended=reason),
        )

    # ----------------------------------------------------------------- ports
    def _calc_command(self, context: Context, out: AbstractValue) -> None:
        out.set_value(self.state(context).command)

    def _calc_phase(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector([float(self.state(context).phase.value)])

    def _vec(self, context: Context, name: str) -> np.ndarray:
        return np.asarray(self.GetInputPort(name).Eval(context), float)

    def _gripper(self, context: Context) -> tuple[float, float]:
        """The gripper's reading now: (width m, force N)."""
        return float(self._vec(context, "gripper_width")[0]), float(
            self._vec(context, "gripper_force")[0]
        )

    def _holds(self, reading: tuple[float, float] | None) -> bool:
        """Whether a gripper reading (width m, force N) holds something."""
        return reading is not None and gripper_holds(
            reading[0], reading[1], self.config.hold_min_width, self.config.hold_min_force
        )

    def _item(self, context: Context, s: SupervisorState) -> tuple[int, str | None]:
        """The executor's item in the last command: (its index there, its name or None)."""
        k = int(self._vec(context, "executor_progress")[0]) - s.item_offset
        return k, s.item_names[k] if 0 <= k < len(s.item_names) else None

    def _poses(self, context: Context) -> list[np.ndarray]:
        poses = self.GetInputPort("body_poses").Eval(context)
        return [poses[i].translation() for i in self.object_bodies]

    # ----------------------------------------------------------------- ground truth
    def _where(self, context: Context) -> Whereabouts:
        return self.judge.whereabouts(self._poses(context))

    def in_bin(self, context: Context) -> list[str]:
        """Names of the objects in the bin now."""
        return self._where(context).in_bin

    def on_table(self, context: Context) -> list[str]:
        """Names of the objects on the table now."""
        return self._where(context).on_table

    # ----------------------------------------------------------------- commands
    def _send(
        self,
        context: Context,
        s: SupervisorState,
        kind: CommandKind,
        items: list,
        t: float,
        phase: Phase,
        names: tuple[str, ...] = (),
    ):
        seq = s.seq + 1
        progress = self._vec(context, "executor_progress")
        offset = int(progress[0]) if kind is CommandKind.APPEND else 0
        duration = sum(getattr(i, "duration", 0.0) for i in items) + sum(
            i.dwell for i in items if isinstance(i, GripperCommand)
        )
        return dataclasses.replace(
            s,
            phase=phase,
            seq=seq,
            command=ExecutorCommand(kind, tuple(items), seq),
            deadline=t + duration + self.config.control_period * 4 + self.config.motion_timeout,
            max_error=0.0,
            motion_wall=time.perf_counter(),
            item_names=names,
            item_offset=offset,
        )

    @staticmethod
    def _executed(cur: AttemptRecord, s: SupervisorState) -> AttemptRecord:
        """``cur`` with the wall time since the last command was sent added to its
        ``execute`` stage [ms]."""
        ms = dict(cur.stage_ms)
        ms["execute"] = ms.get("execute", 0.0) + 1e3 * (time.perf_counter() - s.motion_wall)
        return dataclasses.replace(cur, stage_ms=ms)

    def _finish(self, s: SupervisorState, outcome: Outcome, message: str, t: float, **kw):
        cur = s.current or AttemptRecord(s.attempt, outcome)
        if s.phase in (Phase.PICKING, Phase.TRANSPORT, Phase.RETURN):
            cur = self._executed(cur, s)
        rec = dataclasses.replace(cur, outcome=outcome, message=message, **kw)
        rec = dataclasses.replace(rec, sim_time=t - rec.sim_time)
        return dataclasses.replace(s, current=None, records=s.records + (rec,))

    # ----------------------------------------------------------------- the update
    def _update(self, context: Context, state: State) -> EventStatus:
        s = self.state(context)
        if s.phase in (Phase.IDLE, Phase.DONE):
            return EventStatus.DidNothing()
        t = context.get_time()
        if s.phase is Phase.CAPTURE:
            new = self._capture(context, s, t)
        else:
            new = self._monitor(context, s, t)
        if new is not s:
            state.get_mutable_abstract_state(self._state).set_value(new)
            return EventStatus.Succeeded()
        return EventStatus.DidNothing()

    def _monitor(self, context: Context, s: SupervisorState, t: float) -> SupervisorState:
        meas = self._vec(context, "arm_measured_state")[:6]
        des = self._vec(context, "arm_desired_state")[:6]
        err = max(s.max_error, float(np.abs(meas - des).max()))
        done = self._vec(context, "executor_done")[0] > 0.5
        if s.phase not in (Phase.RETURN, Phase.STOPPING) or s.current is not None:
            if err > self.config.max_tracking_error or t > s.deadline:
                why = (
                    f"tracking error {err:.3f} rad"
                    if err > self.config.max_tracking_error
                    else "the motion did not finish in time"
                )
                k, name = self._item(context, s)
                where = name if name is not None else f"item {k}"
                msg = f"{s.phase.name.lower()} ({where}): {why}"
                cur = s.current or AttemptRecord(s.attempt, Outcome.COLLISION)
                cur = dataclasses.replace(cur, max_tracking_error=err)
                s = self._finish(dataclasses.replace(s, current=cur), Outcome.COLLISION, msg, t)
                # stop where the arm is (the executor blends to rest), then go home
                return self._send(context, s, CommandKind.CANCEL, [], t, Phase.STOPPING)
        if s.phase is Phase.STOPPING:
            v = np.abs(self._vec(context, "arm_desired_state")[6:]).max()
            if not done or v > 1e-9:  # the cancel's blend still runs
                return s
            return self._go_home(context, s, t, recover=True)
        if not done:
            # the gripper's reading as the lift begins, and as the opening over the bin does
            if s.phase is Phase.PICKING and s.closed_on is None:
                item = self._item(context, s)[1]
                if item == "close" and s.after_close:
                    return self._watch_close(context, s, t, err)
                if item == "lift":
                    return dataclasses.replace(s, max_error=err, closed_on=self._gripper(context))
            if s.phase is Phase.TRANSPORT and s.over_bin is None:
                if self._item(context, s)[1] == "open over the bin":
                    return dataclasses.replace(s, max_error=err, over_bin=self._gripper(context))
            return dataclasses.replace(s, max_error=err) if err != s.max_error else s
        if s.phase is Phase.PICKING:
            return self._after_lift(context, s, t)
        if s.phase is Phase.TRANSPORT:
            return self._after_transport(context, s, t)
        # RETURN done: the next attempt (objects knocked off are counted now, at rest)
        target = s.current.lifted if s.current is not None else None
        knocked = self._knocked(s, target, self._where(context))
        if s.current is not None:
            s = self._finish(s, s.current.outcome, s.current.message, t, knocked_off=knocked)
        elif knocked and s.records and s.records[-1].attempt == s.attempt - 1:
            # the attempt ended early (a collision): its record gets what it knocked off
            last = dataclasses.replace(s.records[-1], knocked_off=knocked)
            s = dataclasses.replace(s, records=(*s.records[:-1], last))
        return dataclasses.replace(s, phase=Phase.CAPTURE)

    def _watch_close(
        self, context: Context, s: SupervisorState, t: float, err: float
    ) -> SupervisorState:
        """During the close: once the squeeze has built (at least ``PipelineConfig.
        squeeze_share`` of the force limit with the opening still: ``SQUEEZE_STILL``) or the
        fingers have met, on ``SQUEEZE_PERIODS`` control periods in a row, the rest of the
        pick (the lift) replaces what is left of the close."""
        width, force = self._gripper(context)
        cfg = self.config
        still = s.close_width is not None and (
            abs(width - s.close_width) <= SQUEEZE_STILL * cfg.control_period
        )
        built = still and force >= cfg.squeeze_share * self.planner.force_limit
        met = width <= cfg.hold_min_width
        n = s.squeezed + 1 if (built or met) else 0
        if n < SQUEEZE_PERIODS:
            return dataclasses.replace(s, max_error=err, squeezed=n, close_width=width)
        cur = s.current or AttemptRecord(s.attempt, Outcome.SUCCESS)
        s = dataclasses.replace(s, current=self._executed(cur, s))
        names = s.item_names[s.item_names.index("close") + 1 :]
        new = self._send(
            context, s, CommandKind.REPLACE, list(s.after_close), t, Phase.PICKING, names
        )
        return dataclasses.replace(new, max_error=err, after_close=(), squeezed=0, close_width=None)

    def _commanded_q(self, context: Context) -> np.ndarray:
        """Where the executor holds the arm (plans start there, not at the measured q)."""
        return self._vec(context, "arm_desired_state")[:6]

    def _go_home(self, context: Context, s: SupervisorState, t: float, recover: bool = False):
        q = self._commanded_q(context)
        items, why = self.planner.home(q, self.config.seed + 7919 * s.attempt, recover=recover)
        if not items:
            return dataclasses.replace(s, phase=Phase.DONE, ended=f"cannot return home: {why}")
        return self._send(context, s, CommandKind.APPEND, items, t, Phase.RETURN, ("open", "home"))

    def _capture(self, context: Context, s: SupervisorState, t: float) -> SupervisorState:
        cfg = self.config
        if self._vec(context, "executor_done")[0] < 0.5:
            return s
        positions = self._poses(context)
        on_table = self.judge.whereabouts(positions).on_table
        if not any(n in s.initial_on_table for n in on_table):
            return dataclasses.replace(s, phase=Phase.DONE, ended="table cleared")
        if s.attempt >= cfg.max_attempts:
            return dataclasses.replace(s, phase=Phase.DONE, ended="attempt limit reached")
        k = s.attempt
        rec = AttemptRecord(k, Outcome.SUCCESS, sim_time=t)
        ms: dict[str, float] = {}
        t0 = time.perf_counter()
        frame = frame_from_inputs(self, context, self.K, self.camera)
        cap = filtered(frame, self.robot_labels, self.object_labels)
        ms["capture"] = 1e3 * (time.perf_counter() - t0)
        t0 = time.perf_counter()
        rng = np.random.default_rng([cfg.seed, k])
        limit = cfg.max_failures_per_object
        found = attempt_grasps(
            self.source, cap.frame, k, rng, s.lost_at, s.failed_at, limit, self.cloud_config
        )
        grasps_W, scene, perceive_s, given_up = (
            found.grasps_W, found.scene, found.perceive_s, found.given_up
        )  # fmt: skip
        rec = dataclasses.replace(rec, grasps_from=used_source(self.source))
        ms["detect"] = 1e3 * (time.perf_counter() - t0 - perceive_s)
        s = dataclasses.replace(
            s,
            attempt=k + 1,
            start_z=tuple(float(p[2]) for p in positions),
            on_table_at_capture=tuple(on_table),
        )
        if len(grasps_W) == 0:
            s = dataclasses.replace(s, current=dataclasses.replace(rec, stage_ms=ms))
            if given_up:
                why = (
                    f"every grasp of {used_source(self.source)} lies on an object where "
                    f"{limit} attempts missed or slipped"
                )
                s = self._finish(s, Outcome.NO_GRASP, why, t)
                return dataclasses.replace(s, phase=Phase.DONE, ended="no grasp left to try")
            s = self._finish(s, Outcome.NO_GRASP, f"{self.source.name} found no grasp", t)
            return dataclasses.replace(s, phase=Phase.DONE, ended="no grasp found")
        t0 = time.perf_counter()
        if scene is None:
            scene = perceive(cap.frame, self.cloud_config)
        objects = self.selector.select(grasps_W, scene, self.planner.gripper)
        ms["select"] = 1e3 * (time.perf_counter() - t0 + perceive_s)
        if not objects:
            s = dataclasses.replace(s, current=dataclasses.replace(rec, stage_ms=ms))
            s = self._finish(
                s, Outcome.NO_GRASP, f"the selector kept none of {len(grasps_W)} grasps", t
            )
            return dataclasses.replace(s, phase=Phase.DONE, ended="no grasp found")
        q = self._commanded_q(context)
        param0 = getattr(self.planner, "parameterize_ms", 0.0)
        planned = self.planner.pick(q, objects, scene, cfg.seed + 7919 * k)
        plan_ms = planned.plan_ms
        fallback = getattr(self.source, "fallback", None)
        if (
            planned.plan is None
            and fallback is not None
            and used_source(self.source) != fallback.name
        ):
            # none of the primary's grasps has a plan: the fallback's, in the same frame
            alt, fallback_ms = fallback_pick(
                self.source, self.selector, self.planner, cap.frame, k, rng, scene,
                s.lost_at, s.failed_at, limit, q, cfg.seed + 7919 * k + 1,
            )  # fmt: skip
            ms["detect"] += fallback_ms
            if alt is not None:
                plan_ms += alt[0].plan_ms
                if alt[0].plan is not None:
                    planned, grasps_W = alt
                    rec = dataclasses.replace(rec, grasps_from=used_source(self.source))
                else:
                    why = f"{planned.message}; fallback {fallback.name}: {alt[0].message}"
                    planned = dataclasses.replace(planned, message=why)
        ms["parameterize"] = getattr(self.planner, "parameterize_ms", 0.0) - param0
        ms["plan"] = plan_ms - ms["parameterize"]
        if planned.plan is None:
            failed = tuple(tuple(float(x) for x in o.centre_W) for o in objects)
            s = dataclasses.replace(
                s,
                current=dataclasses.replace(rec, stage_ms=ms),
                failed_at=remembered(s.failed_at, failed, FAILED_MEMORY),
            )
            return self._finish(s, planned.failure or Outcome.NO_PATH, planned.message, t)
        target = planned.target
        g = grasps_W[int(target.indices[planned.plan.grasp_index])]
        rec = dataclasses.replace(rec, stage_ms=ms, grasp_W=g.to_graspnet_array()[0].tolist())
        carried = None
        if planned.grasped is not None:
            carried = planned.grasped.in_grasp_frame(target.X_WT[planned.plan.grasp_index])
        items = list(planned.plan.items)
        names = ("open", "transit", "approach", "close", "lift")
        after = tuple(items[names.index("close") + 1 :]) if cfg.squeeze_share > 0 else ()
        s = dataclasses.replace(
            s, current=rec, carried_G=carried, closed_on=None, over_bin=None,
            after_close=after, squeezed=0, close_width=None,
        )  # fmt: skip
        return self._send(context, s, CommandKind.APPEND, items, t, Phase.PICKING, names)

    def _knocked(self, s: SupervisorState, target: str | None, where: Whereabouts) -> list[str]:
        """The objects on the table at this attempt's capture, other than ``target``, that
        are now neither on the table nor in the bin (ground truth, for the record)."""
        return knocked_off(s.on_table_at_capture, target, where.on_table, where.in_bin)

    def _after_lift(self, context: Context, s: SupervisorState, t: float) -> SupervisorState:
        cfg = self.config
        width, force = self._gripper(context)
        held = self._holds((width, force))
        lifted = self.judge.lifted(self._poses(context), s.start_z, self.config.lift_height)
        grip = None if s.closed_on is None else [float(x) for x in s.closed_on]
        cur = dataclasses.replace(
            s.current, lifted=lifted, max_tracking_error=s.max_error, grip_at_lift=grip
        )
        s = dataclasses.replace(s, current=self._executed(cur, s))
        if not held:
            closed = s.closed_on
            had = self._holds(closed)
            outcome = Outcome.SLIPPED_LIFT if had or lifted else Outcome.MISSED
            why = f"after the lift the gripper reads {1e3 * width:.1f} mm, {force:.1f} N"
            if had:
                why = (
                    f"held after closing ({1e3 * closed[0]:.1f} mm, {closed[1]:.1f} N), lost "
                    f"in the lift: {why}"
                )
            place = grasp_place(s.current.grasp_W if s.current is not None else None)
            s = dataclasses.replace(
                s,
                failed_at=remembered(s.failed_at, place, FAILED_MEMORY),
                lost_at=remembered(s.lost_at, place, FAILED_HISTORY),
                current=dataclasses.replace(s.current, outcome=outcome, message=why),
            )
            return self._go_home(context, s, t)
        q = self._commanded_q(context)
        items, why = self.planner.transport(
            q, cfg.seed + 7919 * s.attempt + 1, s.carried_G, held_width=width
        )
        if not items:
            s = dataclasses.replace(
                s, current=dataclasses.replace(s.current, outcome=Outcome.NO_PATH, message=why)
            )
            return self._go_home(context, s, t)
        names = ("to the bin", "open over the bin", "home")
        return self._send(context, s, CommandKind.APPEND, items, t, Phase.TRANSPORT, names)

    def _after_transport(self, context: Context, s: SupervisorState, t: float) -> SupervisorState:
        target = s.current.lifted if s.current is not None else None
        where = self._where(context)
        held = None if s.over_bin is None else self._holds(s.over_bin)
        outcome, why = transport_outcome(target, where, held)
        s = self._finish(s, outcome, why, t, knocked_off=self._knocked(s, target, where))
        return dataclasses.replace(s, phase=Phase.CAPTURE)
