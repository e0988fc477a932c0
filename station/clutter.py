"""Clutter: drop objects from random poses over the workspace and simulate until they rest.

This follows the GPNet data protocol (objects dropped over the table, simulated to rest), in
Drake. Drop poses never overlap: each object starts above every earlier object whose
footprint circle it overlaps. A dropped object that comes to rest outside the workspace
(``ClutterConfig.workspace_margin`` around the drop region: it bounced, rolled or fell
away) is dropped again over the region, above the pile, and the scene settles again
(``ClutterConfig.redrops`` rounds), so a scene's objects lie where the cameras and the
detectors look.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context

from station.errors import SimulationError
from station.scenario import ClutterConfig
from station.sim_failure import simulation_failure
from station.station_builder import Station, make_station

# Faster than this, an object has not been dropped but shot: the simulation is unstable.
EXPLODED_SPEED = 10.0  # m/s
# Objects whose centre ends up farther than this outside the table, or below it, are "lost".
TABLE_X = (-0.45, 1.15)
TABLE_Y = (-0.6, 0.6)


def random_rotation(rng: np.random.Generator) -> RotationMatrix:
    """A rotation drawn uniformly from SO(3) (a normalized Gaussian quaternion)."""
    from pydrake.common.eigen_geometry import Quaternion

    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    return RotationMatrix(Quaternion(q))


def sample_drop_poses(
    radii: list[float], config: ClutterConfig, rng: np.random.Generator
) -> list[RigidTransform]:
    """Poses X_WO to drop objects from (one per bounding radius [m], in order)."""
    x0, x1, y0, y1 = config.region
    placed: list[tuple[np.ndarray, float, float]] = []  # (xy, radius, top z)
    poses = []
    for r in radii:
        xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        z = config.drop_height + r
        for pxy, pr, ptop in placed:
            if np.linalg.norm(xy - pxy) < r + pr:
                z = max(z, ptop + r + 0.01)
        placed.append((xy, r, z + r))
        R = random_rotation(rng)
        # The object frame is at the object's bottom; put the bounding sphere's centre at z.
        poses.append(RigidTransform(R, [xy[0], xy[1], z]))
    return poses


@dataclasses.dataclass
class SettleReport:
    """The outcome of a drop: settled poses X_WO by object name, and how it went.

    settled: every object came to rest within the time limit; time: simulated seconds it
    took (every drop round); max_speed: the largest object speed at the end [m/s]; lost:
    names of objects that left the table; strays: dropped objects at rest outside the
    workspace after the last re-drop round; redropped: how many re-drops it took (one per
    object and round).
    """

    poses: dict[str, RigidTransform]
    settled: bool
    time: float
    max_speed: float
    lost: list[str]
    strays: list[str] = dataclasses.field(default_factory=list)
    redropped: int = 0

    def to_json(self) -> dict:
        return {
            "settled": self.settled,
            "time_s": self.time,
            "max_speed_m_per_s": self.max_speed,
            "lost": self.lost,
            "strays": self.strays,
            "redropped": self.redropped,
            "poses": {
                n: {
                    "translation": X.translation().tolist(),
                    "quaternion_wxyz": X.rotation().ToQuaternion().wxyz().tolist(),
                }
                for n, X in self.poses.items()
            },
        }


#: The bounding radius assumed for an object without collision geometry [m].
DEFAULT_RADIUS = 0.08


def _radius(o) -> float:
    """An object's bounding radius [m] (``DEFAULT_RADIUS`` without geometry)."""
    return o.geometry.bounding_radius() if o.geometry is not None else DEFAULT_RADIUS


def place_clutter(station: Station, root: Context, rng: np.random.Generator) -> list[str]:
    """Set drop poses in ``root`` for every object the scenario did not place. Returns their
    names. The objects' bounding radii decide the spacing."""
    todo = [o for o in station.objects if o.X_WO is None]
    radii = [_radius(o) for o in todo]
    poses = sample_drop_poses(radii, station.scenario.clutter, rng)
    pc = station.plant_context(root)
    for o, X in zip(todo, poses, strict=True):
        # X is the bounding-sphere centre; shift so that O's bounding sphere is there.
        X_WO = X @ RigidTransform(-_sphere_centre(o))
        station.plant.SetFreeBodyPose(pc, o.body, X_WO)
    return [o.name for o in todo]


def _sphere_centre(o) -> np.ndarray:
    if o.geometry is None:
        return np.zeros(3)
    box = o.geometry.aabb()
    return 0.5 * (box[0] + box[1])


def object_speeds(station: Station, root: Context) -> np.ndarray:
    """Speed of each object [m/s]: |v| + 0.05 m * |w| of its body origin."""
    pc = station.plant_context(root)
    out = []
    for o in station.objects:
        V = station.plant.EvalBodySpatialVelocityInWorld(pc, o.body)
        out.append(np.linalg.norm(V.translational()) + 0.05 * np.linalg.norm(V.rotational()))
    return np.asarray(out)


def object_poses(station: Station, root: Context) -> dict[str, RigidTransform]:
    """X_WO of every object by name."""
    pc = station.plant_context(root)
    return {o.name: station.plant.EvalBodyPoseInWorld(pc, o.body) for o in station.objects}


def _within_table_edges(X: RigidTransform) -> bool:
    """Whether a pose's origin is inside the table's outline (x, y), at any height."""
    p = X.translation()
    return TABLE_X[0] < p[0] < TABLE_X[1] and TABLE_Y[0] < p[1] < TABLE_Y[1]


def _over_table(X: RigidTransform) -> bool:
    """Whether a pose's origin is over the table and not below it."""
    return _within_table_edges(X) and X.translation()[2] > -0.05


def _within_edges(station: Station, root: Context) -> np.ndarray:
    """1.0 for each object inside the table's outline, 0.0 for one that went over an edge."""
    return np.array([float(_within_table_edges(X)) for X in object_poses(station, root).values()])


def workspace_box(config: ClutterConfig) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) [m] in W: the drop region grown by the workspace margin."""
    x0, x1, y0, y1 = config.region
    m = config.workspace_margin
    return x0 - m, x1 + m, y0 - m, y1 + m


def strays(station: Station, poses: dict[str, RigidTransform], config: ClutterConfig) -> list:
    """The dropped objects (no scenario pose) whose origin in ``poses`` lies outside the
    workspace (``workspace_box``) or below the table top."""
    x0, x1, y0, y1 = workspace_box(config)
    out = []
    for o in station.objects:
        if o.X_WO is not None:
            continue
        p = poses[o.name].translation()
        if not (x0 <= p[0] <= x1 and y0 <= p[1] <= y1 and p[2] > -0.05):
            out.append(o)
    return out


def redrop(
    station: Station, root: Context, objs: list, config: ClutterConfig, rng: np.random.Generator
) -> None:
    """Drop ``objs`` again over the region (``sample_drop_poses``) from above every object's
    current top, at rest."""
    pc = station.plant_context(root)
    top = config.drop_height
    moving = {id(o) for o in objs}
    for o in station.objects:
        if id(o) not in moving:
            z = station.plant.EvalBodyPoseInWorld(pc, o.body).translation()[2]
            top = max(top, z + 2 * _radius(o))
    radii = [_radius(o) for o in objs]
    poses = sample_drop_poses(radii, dataclasses.replace(config, drop_height=top), rng)
    from pydrake.multibody.math import SpatialVelocity

    for o, X in zip(objs, poses, strict=True):
        station.plant.SetFreeBodyPose(pc, o.body, X @ RigidTransform(-_sphere_centre(o)))
        station.plant.SetFreeBodySpatialVelocity(pc, o.body, SpatialVelocity.Zero())


#: Stream of the default generator of re-drops (beside the scenario's seed).
REDROP_STREAM = 7


def settle(
    station: Station,
    simulator: Simulator,
    config: ClutterConfig | None = None,
    check_period: float = 0.05,
    rest_checks: int = 4,
    progress: Callable[[float, float], None] | None = None,
    rng: np.random.Generator | None = None,
) -> SettleReport:
    """Advance ``simulator`` until every object has been slower than the tolerance for
    ``rest_checks`` checks in a row, or ``config.settle_time`` has passed; then drop the
    strays again (module docstring) and settle again, up to ``config.redrops`` rounds.
    Re-drop poses come from ``rng`` (default: a generator seeded with the scenario's seed
    and ``REDROP_STREAM``). Scenarios with a mover are settled once.

    progress(t, t_max) is called after each check (for progress bars). A failed step or an
    exploding object raises :class:`SimulationError` with a one-line reason naming objects.
    """
    config = config or station.scenario.clutter
    report = _settle_once(station, simulator, config, check_period, rest_checks, progress)
    if station.scenario.mover.kind:
        return report
    root = simulator.get_mutable_context()
    total, redropped = report.time, 0
    out = strays(station, report.poses, config)
    for _ in range(config.redrops):
        if not out:
            break
        if rng is None:
            rng = np.random.default_rng([station.scenario.random_seed, REDROP_STREAM])
        redrop(station, root, out, config, rng)
        redropped += len(out)
        report = _settle_once(station, simulator, config, check_period, rest_checks, progress)
        total += report.time
        out = strays(station, report.poses, config)
    report.time, report.redropped = total, redropped
    report.strays = [o.name for o in out]
    return report


def _settle_once(
    station: Station,
    simulator: Simulator,
    config: ClutterConfig,
    check_period: float,
    rest_checks: int,
    progress: Callable[[float, float], None] | None,
) -> SettleReport:
    """One round of :func:`settle` (no re-drops)."""
    root = simulator.get_mutable_context()
    t_start = root.get_time()
    t_end = t_start + config.settle_time
    calm = 0
    speeds = np.zeros(len(station.objects))
    while root.get_time() < t_end - 1e-9:
        try:
            simulator.AdvanceTo(min(root.get_time() + check_period, t_end))
        except RuntimeError as e:  # Drake's step failed: a reason naming the objects
            raise simulation_failure(station, root, e, root.get_time() - t_start) from e
        # An object that went over the table's edge falls freely (10 m/s after 1 s): it is
        # lost (in the report), not unstable, and not waited for. One that falls through the
        # table stays inside the outline and still counts.
        speeds = object_speeds(station, root) * _within_edges(station, root)
        if len(speeds) and speeds.max() > EXPLODED_SPEED:
            worst = station.objects[int(np.argmax(speeds))].name
            raise SimulationError(
                f"{worst} moves at {speeds.max():.1f} m/s after {root.get_time() - t_start:.2f} s:"
                " the simulation went unstable (objects overlapping at the start, or a time step"
                " too large for the contact stiffness)"
            )
        calm = calm + 1 if (len(speeds) == 0 or speeds.max() < config.speed_tolerance) else 0
        if progress is not None:
            progress(root.get_time() - t_start, config.settle_time)
        if calm >= rest_checks:
            break
    poses = object_poses(station, root)
    lost = [n for n, X in poses.items() if not _over_table(X)]
    return SettleReport(
        poses=poses,
        settled=calm >= rest_checks,
        time=root.get_time() - t_start,
        max_speed=float(speeds.max()) if len(speeds) else 0.0,
        lost=lost,
    )


@dataclasses.dataclass
class SettledScene:
    """A station whose clutter has been dropped and has settled."""

    station: Station
    simulator: Simulator
    report: SettleReport

    @property
    def root(self) -> Context:
        return self.simulator.get_mutable_context()


def drop_and_settle(
    scenario,
    rng: np.random.Generator | None = None,
    *,
    cameras: bool = True,
    meshcat=None,
    base_dir=None,
    before_settle: Callable[[Station, Simulator], None] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> SettledScene:
    """Build the station, hold the arm and gripper, drop the unplaced objects (``rng``,
    default: the scenario's seed) and settle them. ``before_settle`` runs after the
    simulator is initialized (e.g. to start a Meshcat recording)."""
    station = make_station(scenario, meshcat=meshcat, cameras=cameras, base_dir=base_dir)
    simulator = Simulator(station.diagram)
    root = simulator.get_mutable_context()
    station.hold_inputs(root)
    place_clutter(
        station, root, rng if rng is not None else np.random.default_rng(scenario.random_seed)
    )
    simulator.Initialize()
    if before_settle is not None:
        before_settle(station, simulator)
    report = settle(station, simulator, progress=progress)
    return SettledScene(station, simulator, report)
