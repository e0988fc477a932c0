"""The one factory of the pick pipeline's diagram: station, executor and supervisor wired
together, with every part replaceable (the grasp source or detector, the selector, the
transit planner, the time parameterization)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder

from perception.detectors import Detector
from planning import TimeParameterizer, TrajectoryExecutor, TransitPlanner
from station.camera_frames import camera_spec
from station.cameras import intrinsics_matrix
from station.detection import detection_workspace, scenario_detector
from station.errors import StationError
from station.pipeline.capture import connect_camera, object_render_labels, robot_render_labels
from station.pipeline.config import PipelineConfig
from station.pipeline.planner import PipelinePlanner
from station.pipeline.selection import GraspSelector, ScoreSelector
from station.pipeline.sources import DetectorSource, FallbackSource, GraspSource
from station.pipeline.supervisor import PickSupervisor
from station.scenario import Scenario
from station.station_builder import Station, initial_width, make_station


@dataclasses.dataclass
class PickDiagram:
    """The built pipeline: the diagram and handles into it."""

    diagram: Diagram
    station: Station
    executor: TrajectoryExecutor
    supervisor: PickSupervisor
    planner: PipelinePlanner
    source: GraspSource
    selector: GraspSelector
    config: PipelineConfig
    camera: str


def make_pick_diagram(
    scenario: Scenario,
    config: PipelineConfig | None = None,
    *,
    source: GraspSource | None = None,
    detector: Detector | None = None,
    selector: GraspSelector | None = None,
    transit: TransitPlanner | None = None,
    parameterizer: TimeParameterizer | None = None,
    meshcat: Meshcat | None = None,
    base_dir: Path | None = None,
) -> PickDiagram:
    """Build the pick pipeline for ``scenario``.

    Grasps come from ``source``, else from ``detector``, else from the registered detector
    ``config.detector`` built for the scenario's gripper (``station.detection``), with
    ``config.fallback_detector`` behind it (``FallbackSource``). ``selector``
    defaults to :class:`ScoreSelector`; ``transit`` and ``parameterizer`` replace RRT-Connect
    and TOPP-RA (``station.pipeline.planner``).
    """
    cfg = config or PipelineConfig()
    if not scenario.cameras:
        raise StationError("the pick pipeline needs a camera; add one under 'cameras'")
    if source is None:
        if detector is not None:
            source = DetectorSource(detector)
        else:
            source = DetectorSource(
                scenario_detector(scenario, cfg.detector, config_text=cfg.detector_config or None)
            )
            if cfg.fallback_detector and cfg.fallback_detector != cfg.detector:
                fallback = DetectorSource(scenario_detector(scenario, cfg.fallback_detector))
                source = FallbackSource(source, fallback)
    selector = selector or ScoreSelector(cfg.max_objects_tried, cfg.max_grasps_per_object)
    station = make_station(scenario, meshcat=meshcat, cameras=True, base_dir=base_dir)
    spec = camera_spec(station, cfg.camera or None)
    if not spec.label_image:
        raise StationError(
            f"camera {spec.name!r} has no label image; the pipeline's robot self-filter needs "
            "one (label_image: true)"
        )
    planner = PipelinePlanner(scenario, cfg, transit=transit, parameterizer=parameterizer)
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    ex = builder.AddSystem(
        TrajectoryExecutor(
            6,
            planner.q_home,
            initial_width=initial_width(station),
            max_width=station.gripper_spec.max_opening,
        )
    )
    ex.set_name("executor")
    sup = builder.AddSystem(
        PickSupervisor(
            planner,
            source,
            selector,
            cfg,
            K=intrinsics_matrix(spec),
            camera=spec.name,
            object_names=station.object_names(),
            object_body_indices=[int(o.body.index()) for o in station.objects],
            robot_labels=robot_render_labels(station),
            object_labels=object_render_labels(station),
            workspace=detection_workspace(scenario),
        )
    )
    sup.set_name("supervisor")
    c = builder.Connect
    c(ex.GetOutputPort("arm_desired_state"), st.GetInputPort("arm.desired_state"))
    c(ex.GetOutputPort("arm_desired_acceleration"), st.GetInputPort("arm.desired_acceleration"))
    c(ex.GetOutputPort("gripper_command"), st.GetInputPort("gripper.command"))
    c(st.GetOutputPort("arm.measured_state"), ex.GetInputPort("arm_measured_state"))
    c(st.GetOutputPort("arm.measured_state"), sup.GetInputPort("arm_measured_state"))
    c(ex.GetOutputPort("arm_desired_state"), sup.GetInputPort("arm_desired_state"))
    c(ex.GetOutputPort("done"), sup.GetInputPort("executor_done"))
    c(ex.GetOutputPort("progress"), sup.GetInputPort("executor_progress"))
    c(st.GetOutputPort("gripper.measured_width"), sup.GetInputPort("gripper_width"))
    c(st.GetOutputPort("gripper.measured_force"), sup.GetInputPort("gripper_force"))
    name = spec.name
    connect_camera(builder, st, sup, name)
    c(st.GetOutputPort("body_poses"), sup.GetInputPort("body_poses"))
    c(sup.GetOutputPort("executor_command"), ex.GetInputPort("command"))
    diagram = builder.Build()
    return PickDiagram(diagram, station, ex, sup, planner, source, selector, cfg, name)
