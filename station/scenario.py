"""The typed scenario: everything that defines a pick cell, loaded from YAML.

A scenario file holds one or more named scenarios (top-level keys). Loading takes a file, a
scenario name and inline YAML overrides, in that order, like Drake's hardware_sim; unknown
keys are errors. All quantities are SI (m, rad, s, kg, N).
"""

import dataclasses
from pathlib import Path
from typing import Optional, Union

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig

from perception.grasps.gripper import GRIPPER_PRESETS
from station import validation as check
from station.errors import ScenarioError
from station.mover_config import MOVER_KINDS, MoverConfig
from station.paths import scenarios_file

HOME_Q = [-1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]


@dataclasses.dataclass
class ArmConfig:
    """The UR5e and its joint-level tracking controller (inverse dynamics + PD).

    initial_q: joint angles at t = 0 [rad]; kp [1/s^2], kd [1/s], ki [1/s^3] per joint, as
    accelerations per unit error (the inverse-dynamics controller scales by the mass matrix).
    """

    initial_q: list[float] = dataclasses.field(default_factory=lambda: list(HOME_Q))
    kp: list[float] = dataclasses.field(default_factory=lambda: [400.0] * 6)
    kd: list[float] = dataclasses.field(default_factory=lambda: [40.0] * 6)
    ki: list[float] = dataclasses.field(default_factory=lambda: [0.0] * 6)
    X_WB: Transform = dataclasses.field(default_factory=Transform)


@dataclasses.dataclass
class GripperConfig:
    """The parallel-jaw gripper on ``tool0``.

    preset: a gripper class (``robotiq_2f85``, ``robotiq_2f140``); force_limit per finger [N]
    and speed [m/s] default to the preset's; initial_width [m]; kp [N/m], kd [N s/m] of the
    finger position servo; open_from_fingers: an open command after a squeeze starts from
    where the fingers are (the width set point, which ran on inside the object, first comes
    up to the measured width) instead of from the set point (``GripperCommandInterpolator``;
    off by default: README, Physics choices, Gripper).
    """

    preset: str = "robotiq_2f85"
    force_limit: Optional[float] = None
    speed: Optional[float] = None
    initial_width: Optional[float] = None
    kp: float = 20000.0
    kd: float = 200.0
    open_from_fingers: bool = False


@dataclasses.dataclass
class DepthNoise:
    """Depth noise of a structured-light camera: Gaussian noise growing with depth, dropout.

    sigma = sigma_base + sigma_per_m2 * z^2 [m]; a share ``dropout`` of pixels, and pixels on
    depth edges (jump > edge_jump [m]) with probability ``edge_dropout``, read 0 (invalid).
    """

    enabled: bool = False
    sigma_base: float = 0.0005
    sigma_per_m2: float = 0.002
    dropout: float = 0.005
    edge_jump: float = 0.02
    edge_dropout: float = 0.5


@dataclasses.dataclass
class CameraSpec:
    """One RGBD camera. Defaults: a RealSense-D435-like colour camera at 640x480.

    X_PC is the camera frame C (x right, y down, z forward) in ``X_PC.base_frame``: ``world``
    for a fixed camera or a body frame such as ``tool0`` for a wrist camera. Intrinsics in
    pixels; near/far clip and depth range [m]; fps of the sensor's publish rate.
    """

    name: str = "scene_camera"
    width: int = 640
    height: int = 480
    fx: float = 615.0
    fy: float = 615.0
    cx: float = 319.5
    cy: float = 239.5
    near: float = 0.1
    far: float = 5.0
    depth_min: float = 0.11
    depth_max: float = 3.0
    fps: float = 10.0
    X_PC: Transform = dataclasses.field(default_factory=Transform)
    look_at: Optional[list[float]] = None
    label_image: bool = True
    depth_noise: DepthNoise = dataclasses.field(default_factory=DepthNoise)


@dataclasses.dataclass
class ProceduralObject:
    """Objects of a library category (bowl, bottle, mug, cylinder, cuboid, tissue_box,
    soda_can, toy_car), each with random dimensions from the scenario's seed; placed at X_WO
    (the object frame O at the bottom centre) if given, else by the clutter generator."""

    category: str = "cuboid"
    count: int = 1
    X_WO: Optional[Transform] = None


@dataclasses.dataclass
class MeshObject:
    """A user mesh (OBJ/STL/PLY) with collision made for it; mass from density [kg/m^3]."""

    file: str = ""
    scale: float = 1.0
    density: float = 600.0
    collision: str = "auto"
    name: Optional[str] = None
    X_WO: Optional[Transform] = None


@dataclasses.dataclass
class ModelFileObject:
    """A user SDF/URDF model (path or package:// URL) with one free body."""

    file: str = ""
    name: Optional[str] = None
    X_WO: Optional[Transform] = None


ObjectSpec = Union[ProceduralObject, MeshObject, ModelFileObject]


@dataclasses.dataclass
class ClutterConfig:
    """Drop objects from random poses over ``region`` and let them settle.

    random_objects: how many objects of random categories to add to the scenario's own
    list (drawn from ``categories``, default: every library category) from the seed;

    region: [x_min, x_max, y_min, y_max] of the drop area in W [m]; drop_height: lowest start
    height of an object's bottom above the table [m]; settle_time: the most simulated seconds
    to wait (per drop round); speed_tolerance: an object is at rest below this speed [m/s]
    (angular: /0.05 m).

    workspace_margin: the workspace is ``region`` grown by this in x and y [m] (perception
    crops to it); redrops: a dropped object whose origin comes to rest outside the
    workspace (it bounced or rolled away, or fell off the table) is dropped again over
    ``region``, up to this many rounds (0: never); one still outside after them is reported
    (``SettleReport.strays``). Objects the scenario places, and scenarios with a mover,
    are never re-dropped.
    """

    random_objects: int = 0
    categories: list[str] = dataclasses.field(default_factory=list)
    region: list[float] = dataclasses.field(default_factory=lambda: [0.40, 0.66, -0.15, 0.15])
    drop_height: float = 0.05
    settle_time: float = 6.0
    speed_tolerance: float = 0.005
    workspace_margin: float = 0.10
    redrops: int = 2


@dataclasses.dataclass
class Scenario:
    """A whole pick cell: plant settings, fixtures, robot, gripper, objects, cameras."""

    random_seed: int = 0
    simulation_duration: float = 2.0
    plant_config: MultibodyPlantConfig = dataclasses.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.003,
            contact_model="hydroelastic_with_fallback",
            discrete_contact_approximation="sap",
        )
    )
    directives: list[ModelDirective] = dataclasses.field(default_factory=list)
    arm: ArmConfig = dataclasses.field(default_factory=ArmConfig)
    gripper: GripperConfig = dataclasses.field(default_factory=GripperConfig)
    objects: list[ObjectSpec] = dataclasses.field(default_factory=list)
    clutter: ClutterConfig = dataclasses.field(default_factory=ClutterConfig)
    cameras: list[CameraSpec] = dataclasses.field(default_factory=list)
    visualization_fps: float = 30.0
    mover: MoverConfig = dataclasses.field(default_factory=MoverConfig)


DEFAULT_SCENARIO_NAME = "clutter"


def _pose(name: str, X: Transform | None) -> None:
    """A scenario pose must be fixed (no random distributions) and finite."""
    if X is None:
        return
    if not X.IsDeterministic():  # GetDeterministicValue would abort the process
        raise ScenarioError(
            f"{name} must be a fixed pose (translation [x, y, z] m, rotation !Rpy {{deg: "
            "[r, p, y]}), not a random distribution"
        )
    try:
        M = X.GetDeterministicValue().GetAsMatrix4()
    except (RuntimeError, ValueError) as e:
        raise ScenarioError(
            f"{name} must be a fixed pose (translation [x, y, z] m, rotation !Rpy {{deg: "
            f"[r, p, y]}}): {' '.join(str(e).split())}"
        ) from None
    if not np.all(np.isfinite(M)):
        raise ScenarioError(f"{name} must be a pose of finite numbers, got NaN or inf")


def validate_depth_noise(name: str, d: DepthNoise) -> None:
    """Check a depth-noise model: sigmas >= 0 m, 0 <= dropout < 1, edge_jump > 0 m,
    0 <= edge_dropout <= 1 (raises :class:`ScenarioError`)."""
    check.non_negative(f"{name}.sigma_base", d.sigma_base, "m")
    check.non_negative(f"{name}.sigma_per_m2", d.sigma_per_m2, "1/m")
    check.in_range(f"{name}.dropout", d.dropout, 0.0, 1.0, hi_open=True)
    check.positive(f"{name}.edge_jump", d.edge_jump, "m")
    check.in_range(f"{name}.edge_dropout", d.edge_dropout, 0.0, 1.0)


def _validate_camera(c: CameraSpec) -> None:
    for f in ("width", "height"):
        check.integer(f"cameras[{c.name}].{f}", getattr(c, f), 1, 16384, note="pixels")
    for f in ("fx", "fy", "fps", "near", "far", "depth_min", "depth_max"):
        check.positive(f"cameras[{c.name}].{f}", getattr(c, f))
    check.finite(f"cameras[{c.name}].cx", c.cx, "px")
    check.finite(f"cameras[{c.name}].cy", c.cy, "px")
    if not (c.near < c.far and c.depth_min < c.depth_max):
        raise ScenarioError(f"cameras[{c.name}] needs near < far and depth_min < depth_max")
    if c.look_at is not None:
        check.finite_list(f"cameras[{c.name}].look_at", c.look_at, 3, "[x, y, z]")
    _pose(f"cameras[{c.name}].X_PC", c.X_PC)
    validate_depth_noise(f"cameras[{c.name}].depth_noise", c.depth_noise)


def _validate_objects(s: Scenario) -> int:
    """Check the object list; returns how many library objects are dropped (unplaced)."""
    from station.objects.library import CATEGORIES
    from station.objects.mesh_import import COLLISION_MODES

    unplaced = 0
    for i, o in enumerate(s.objects):
        _pose(f"objects[{i}].X_WO", o.X_WO)
        if isinstance(o, ProceduralObject):
            if o.category not in CATEGORIES:
                raise ScenarioError(
                    f"objects[{i}].category {o.category!r} is not known; valid: "
                    f"{', '.join(sorted(CATEGORIES))}"
                )
            check.integer(f"objects[{i}].count", o.count, 0)
            if o.count != 1 and o.X_WO is not None:
                raise ScenarioError(f"objects[{i}] gives X_WO, so count must be 1")
            unplaced += o.count if o.X_WO is None else 0
        elif isinstance(o, MeshObject):
            if not o.file:
                raise ScenarioError(f"objects[{i}] (!MeshObject) needs a file")
            check.positive(f"objects[{i}].scale", o.scale)
            check.positive(f"objects[{i}].density", o.density, "kg/m^3")
            if o.collision not in COLLISION_MODES:
                raise ScenarioError(
                    f"objects[{i}].collision {o.collision!r} is not known; valid: "
                    f"{', '.join(COLLISION_MODES)}"
                )
        elif isinstance(o, ModelFileObject) and not o.file:
            raise ScenarioError(f"objects[{i}] (!ModelFileObject) needs a file")
    return unplaced


def _validate_clutter(c: ClutterConfig, unplaced: int) -> None:
    from station.objects.library import CATEGORIES
    from station.workspace_fit import check_object_count, check_region

    check.integer("clutter.random_objects", c.random_objects, 0)
    for cat in c.categories:
        if cat not in CATEGORIES:
            raise ScenarioError(
                f"clutter.categories has {cat!r}; valid: {', '.join(sorted(CATEGORIES))}"
            )
    r = c.region
    check.finite_list("clutter.region", r, 4, "[x_min, x_max, y_min, y_max]")
    if not (r[0] < r[1] and r[2] < r[3]):
        raise ScenarioError(f"clutter.region must be [x_min, x_max, y_min, y_max], got {r!r}")
    check_region(r)
    check.in_range("clutter.drop_height", c.drop_height, 0.0, MAX_DROP_HEIGHT, unit="m")
    check.positive("clutter.settle_time", c.settle_time, "s")
    check.positive("clutter.speed_tolerance", c.speed_tolerance, "m/s")
    check.in_range("clutter.workspace_margin", c.workspace_margin, 0.0, 1.0, unit="m")
    check.integer("clutter.redrops", c.redrops, 0)
    check_object_count(unplaced + c.random_objects, r)


#: Highest clutter.drop_height [m]: from 1 m an object hits the table at 4.4 m/s.
MAX_DROP_HEIGHT = 1.0


def validate_scenario(s: Scenario) -> Scenario:
    """Check field values that YAML types alone cannot; raise :class:`ScenarioError`."""
    check.seed("random_seed", s.random_seed)
    check.positive("plant_config.time_step", s.plant_config.time_step, "s")
    if s.plant_config.discrete_contact_approximation not in ("sap", "lagged", "similar"):
        raise ScenarioError(
            "plant_config.discrete_contact_approximation must be one of sap, lagged, similar "
            f"(the gripper uses SAP's implicit PD), got "
            f"{s.plant_config.discrete_contact_approximation!r}"
        )
    pc = s.plant_config
    check.positive("plant_config.penetration_allowance", pc.penetration_allowance, "m")
    check.positive("plant_config.stiction_tolerance", pc.stiction_tolerance, "m/s")
    check.non_negative("plant_config.sap_near_rigid_threshold", pc.sap_near_rigid_threshold)
    for field, valid in (
        ("contact_model", ("point", "hydroelastic", "hydroelastic_with_fallback")),
        ("contact_surface_representation", ("triangle", "polygon")),
    ):
        if getattr(pc, field) not in valid:
            raise ScenarioError(
                f"plant_config.{field} must be one of {', '.join(valid)}, got "
                f"{getattr(pc, field)!r}"
            )
    check.positive("simulation_duration", s.simulation_duration, "s")
    check.positive("visualization_fps", s.visualization_fps, "1/s")
    for field in ("initial_q", "kp", "kd", "ki"):
        check.finite_list(f"arm.{field}", getattr(s.arm, field), 6)
    if any(k <= 0 for k in s.arm.kp) or any(k < 0 for k in s.arm.kd + s.arm.ki):
        raise ScenarioError("arm.kp must be > 0 and arm.kd, arm.ki >= 0 for every joint")
    _pose("arm.X_WB", s.arm.X_WB)
    g = s.gripper
    if g.preset not in GRIPPER_PRESETS:
        raise ScenarioError(
            f"gripper.preset {g.preset!r} is not known; valid: {', '.join(sorted(GRIPPER_PRESETS))}"
        )
    for f, unit in (("force_limit", "N"), ("speed", "m/s")):
        if getattr(g, f) is not None:
            check.positive(f"gripper.{f}", getattr(g, f), unit)
    if g.initial_width is not None:
        check.non_negative("gripper.initial_width", g.initial_width, "m")
    check.positive("gripper.kp", g.kp, "N/m")
    check.non_negative("gripper.kd", g.kd, "N s/m")
    if not isinstance(g.open_from_fingers, bool):
        raise ScenarioError(
            f"gripper.open_from_fingers must be true or false, got {g.open_from_fingers!r}"
        )
    unplaced = _validate_objects(s)
    _validate_clutter(s.clutter, unplaced)
    _validate_mover(s)
    names = set()
    for c in s.cameras:
        if c.name in names:
            raise ScenarioError(f"camera name {c.name!r} is used twice")
        names.add(c.name)
        _validate_camera(c)
    return s


def _validate_mover(s: Scenario) -> None:
    m = s.mover
    if m.kind not in MOVER_KINDS:
        raise ScenarioError(
            f"mover.kind {m.kind!r} is not known; valid: {', '.join(repr(k) for k in MOVER_KINDS)}"
        )
    if not m.kind:
        return
    if not s.objects:
        raise ScenarioError(f"a {m.kind} mover carries the scenario's first object; add one")
    check.non_negative("mover.speed", m.speed, "m/s")
    check.non_negative("mover.start_time", m.start_time, "s")
    check.finite_list("mover.start", m.start, 2 if m.kind == "conveyor" else 3)
    if m.kind == "conveyor":
        check.finite_list("mover.direction", m.direction, 2)
        if float(np.hypot(*m.direction)) < 1e-9:
            raise ScenarioError("mover.direction must be a non-zero [dx, dy]")
        check.positive("mover.belt_width", m.belt_width, "m")
        check.positive("mover.belt_friction", m.belt_friction)
    else:
        check.positive("mover.walk_radius", m.walk_radius, "m")
        check.positive("mover.walk_period", m.walk_period, "s")
        check.positive("mover.grip_frequency", m.grip_frequency, "rad/s")


def _load(**kwargs) -> Scenario:
    from station.config_io import load_typed

    return load_typed(Scenario, "scenario", **kwargs)


def scenario_names(filename: str | Path) -> list[str]:
    """The named scenarios (top-level keys) in a scenario file."""
    import yaml

    class _TagTolerantLoader(yaml.SafeLoader):
        pass

    def _untagged(loader, suffix, node):
        if isinstance(node, yaml.MappingNode):
            return loader.construct_mapping(node)
        if isinstance(node, yaml.SequenceNode):
            return loader.construct_sequence(node)
        return loader.construct_scalar(node)

    _TagTolerantLoader.add_multi_constructor("!", _untagged)
    try:
        with open(filename) as f:
            data = yaml.load(f, Loader=_TagTolerantLoader)
    except yaml.YAMLError as e:
        raise ScenarioError(f"scenario file {str(filename)!r} is not valid YAML: {e}") from None
    return sorted(data) if isinstance(data, dict) else []


def load_scenario(
    filename: str | Path | None = None,
    scenario_name: str | None = None,
    scenario_text: str = "{}",
) -> Scenario:
    """Load a scenario: ``filename`` (default: the shipped scenarios), the named scenario in
    it (default ``clutter``), then the YAML ``scenario_text`` applied as overrides."""
    path = Path(filename) if filename is not None else scenarios_file()
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist")
    name = scenario_name or DEFAULT_SCENARIO_NAME
    names = scenario_names(path)
    if name not in names:
        raise ScenarioError(
            f"scenario {name!r} is not in {path.name}; valid: {', '.join(names) or '(none)'}"
        )
    scenario = _load(filename=str(path), child_name=name, defaults=Scenario())
    if scenario_text and scenario_text.strip() not in ("", "{}"):
        scenario = _load(data=scenario_text, defaults=scenario)
    return validate_scenario(scenario)


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text that :func:`load_scenario_text` reads back identically."""
    return yaml_dump_typed(scenario)


def load_scenario_text(text: str) -> Scenario:
    """A scenario from YAML text alone (all unspecified fields take their defaults)."""
    return validate_scenario(_load(data=text, defaults=Scenario()))


def camera_pose_matrix(camera: CameraSpec) -> np.ndarray:
    """X_PC of a camera as 4x4: from ``look_at`` (camera at X_PC's translation looking at
    the point, image up ~ +z of P) when given, else from X_PC itself."""
    X = camera.X_PC.GetDeterministicValue().GetAsMatrix4()
    if camera.look_at is None:
        return X
    p = X[:3, 3]
    z = np.asarray(camera.look_at, dtype=float) - p
    if np.linalg.norm(z) < 1e-9:
        raise ScenarioError(f"cameras[{camera.name}].look_at equals the camera position")
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # looking straight down or up
        x = np.array([0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    out = np.eye(4)
    out[:3, :3] = np.c_[x, y, z]
    out[:3, 3] = p
    return out
