"""Drop tests: one object dropped onto the table or into the bin, with energy bookkeeping.

A drop test builds a plant with the scenario's fixtures (its model directives: table, bin,
...) and its plant config, adds one object (procedural or user mesh) at a chosen orientation
with its lowest collision point ``height`` metres above the support surface, releases it at
rest and simulates it. It records, at every plant step:

- the total mechanical energy E = kinetic + m g (z_com - z_support) [J] (potential measured
  from the support surface, so E0 is the energy the drop can dissipate);
- the clearance of the object's lowest collision point above the support surface [m].

Figures (:class:`DropResult`): ``energy_gain`` = max(E - E0) / E0 over the run (> 0.01 means
the contact made energy); ``rebound_ratio`` = the largest clearance after the first touch
divided by the drop height; ``rest_penetration_m`` = depth of the lowest collision point
below the support surface at the end (positive = inside); ``finite`` = no NaN state.

Frames: world W, z up; the table top is z = 0; the bin's floor top is at the bin model's
z = ``BIN_FLOOR_Z`` in W. Support surfaces are horizontal planes (an object that lands off
its support is measured against it all the same). SI units.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

import numpy as np
from pydrake.geometry import Box, Convex, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from station.errors import ScenarioError
from station.objects.geometry import ObjectGeometry, add_object_to_plant
from station.paths import make_parser
from station.scenario import Scenario, load_scenario

ORIENTATIONS = ("flat", "edge", "corner")
"""Drop orientations: ``flat`` (the object's own upright pose), ``edge`` (tilted 45 deg about
x: a box lands on an edge), ``corner`` (tilted 45 deg about x then 35.26 deg about y: a box
lands on a corner)."""

TARGETS = ("table", "bin")
"""Where the object lands: ``table`` (x, y = TABLE_XY, top z = 0) or ``bin`` (the centre of
the bin's floor)."""

TABLE_XY = (0.55, 0.25)
"""A free spot on the default table, clear of the bin and the camera post [m]."""
BIN_MODEL = "bin"
BIN_FLOOR_Z = 0.01
"""Top of the bin's floor in the bin model frame [m] (models/scene/bin.sdf)."""


@dataclasses.dataclass(frozen=True)
class DropResult:
    """What one drop did. Energies [J], lengths [m], times [s]."""

    name: str
    height: float
    orientation: str
    target: str
    initial_energy: float
    energy_gain: float
    rebound_ratio: float
    rest_penetration_m: float
    finite: bool
    duration: float
    final_speed: float

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def drop_rotation(orientation: str) -> RotationMatrix:
    """R_WO of a drop orientation (see :data:`ORIENTATIONS`)."""
    if orientation == "flat":
        return RotationMatrix()
    if orientation == "edge":
        return RotationMatrix(RollPitchYaw(math.pi / 4, 0.0, 0.0))
    if orientation == "corner":
        return RotationMatrix(RollPitchYaw(0.0, math.atan(1 / math.sqrt(2)), 0.0)).multiply(
            RotationMatrix(RollPitchYaw(math.pi / 4, 0.0, 0.0))
        )
    raise ScenarioError(f"drop orientation {orientation!r} is not known; valid: {ORIENTATIONS}")


def collision_vertices(geometry: ObjectGeometry) -> np.ndarray:
    """(N,3) vertices in O of the collision shapes the plant uses (a cylinder's prism, a
    convex piece's hull, a box's corners; a sphere by its 6 extreme points) [m]."""
    out = []
    for piece in geometry.pieces:
        if not piece.collision:
            continue
        shape = piece.drake_collision_shape()
        if isinstance(shape, Convex):
            hull = shape.GetConvexHull()
            v = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        elif isinstance(shape, Box):
            s = np.array([shape.width(), shape.depth(), shape.height()]) / 2
            v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s
        elif isinstance(shape, Sphere):
            v = np.vstack([np.eye(3), -np.eye(3)]) * shape.radius()
        else:
            raise ScenarioError(f"drop tests cannot measure a {type(shape).__name__} piece")
        out.append(v @ piece.X_OP[:3, :3].T + piece.X_OP[:3, 3])
    return np.vstack(out)


def _fixture_directives(scenario: Scenario) -> list:
    return list(scenario.directives)


def _support(plant, context, target: str) -> tuple[np.ndarray, float]:
    """(x, y) of the drop point and z of the support surface in W for ``target``."""
    if target == "table":
        return np.array(TABLE_XY), 0.0
    if target == "bin":
        if not plant.HasModelInstanceNamed(BIN_MODEL):
            raise ScenarioError("a bin drop needs a model instance named 'bin' in the scenario")
        body = plant.GetBodyByName("bin_body", plant.GetModelInstanceByName(BIN_MODEL))
        X = plant.EvalBodyPoseInWorld(context, body)
        p = X.translation() + X.rotation().matrix() @ np.array([0.0, 0.0, BIN_FLOOR_Z])
        return p[:2], float(p[2])
    raise ScenarioError(f"drop target {target!r} is not known; valid: {TARGETS}")


def drop_object(
    geometry: ObjectGeometry,
    height: float,
    orientation: str = "flat",
    target: str = "table",
    scenario: Scenario | None = None,
    plant_config: MultibodyPlantConfig | None = None,
    settle_s: float = 1.0,
) -> DropResult:
    """Drop ``geometry`` from ``height`` [m] (lowest collision point above the support) at
    ``orientation`` onto ``target`` and simulate the fall plus ``settle_s`` seconds.

    ``scenario`` gives the fixtures and, unless ``plant_config`` is given, the plant config
    (default: the shipped default scenario)."""
    if not (math.isfinite(height) and height > 0):
        raise ScenarioError(f"drop height must be a positive number of metres, got {height!r}")
    if orientation not in ORIENTATIONS:
        raise ScenarioError(f"drop orientation {orientation!r} is not known; valid: {ORIENTATIONS}")
    scenario = scenario or load_scenario()
    config = plant_config or scenario.plant_config
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(config, builder)
    parser = make_parser(plant)
    from pydrake.multibody.parsing import ModelDirectives

    ProcessModelDirectives(ModelDirectives(directives=_fixture_directives(scenario)), plant, parser)
    instance = plant.AddModelInstance(geometry.name)
    body = add_object_to_plant(plant, geometry, instance)
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(root)

    xy, z_support = _support(plant, pc, target)
    R = drop_rotation(orientation)
    V_O = collision_vertices(geometry)
    lowest = float((V_O @ R.matrix().T)[:, 2].min())
    # Centre the object's collision bounds over the drop point.
    centre = 0.5 * (V_O.min(axis=0) + V_O.max(axis=0))
    c_W = R.matrix() @ centre
    p = np.array([xy[0] - c_W[0], xy[1] - c_W[1], z_support + height - lowest])
    plant.SetFreeBodyPose(pc, body, RigidTransform(R, p))

    mass, com = geometry.mass, np.asarray(geometry.com, dtype=float)
    g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))

    def energy_and_clearance() -> tuple[float, float]:
        X = plant.EvalBodyPoseInWorld(pc, body)
        Rm, t = X.rotation().matrix(), X.translation()
        z_com = float((Rm @ com + t)[2])
        clearance = float((V_O @ Rm.T)[:, 2].min() + t[2] - z_support)
        return plant.EvalKineticEnergy(pc) + mass * g * (z_com - z_support), clearance

    E0, _ = energy_and_clearance()
    t_fall = math.sqrt(2 * height / g)
    t_end = t_fall + settle_s
    dt = plant.time_step() if plant.time_step() > 0 else 0.001
    worst_gain, touched, rebound, finite = 0.0, False, 0.0, True
    clearance = height
    n = int(math.ceil(t_end / dt))
    for k in range(1, n + 1):
        simulator.AdvanceTo(k * dt)
        x = plant.GetPositionsAndVelocities(pc)
        if not np.all(np.isfinite(x)):
            finite = False
            break
        E, clearance = energy_and_clearance()
        worst_gain = max(worst_gain, (E - E0) / E0)
        if clearance <= 1e-4:
            touched = True
        elif touched:
            rebound = max(rebound, clearance)
    speed = float(np.linalg.norm(plant.GetVelocities(pc)[3:])) if finite else math.inf
    return DropResult(
        name=geometry.name,
        height=height,
        orientation=orientation,
        target=target,
        initial_energy=E0,
        energy_gain=worst_gain if finite else math.inf,
        rebound_ratio=rebound / height if finite else math.inf,
        rest_penetration_m=-clearance if finite else math.inf,
        finite=finite,
        duration=root.get_time(),
        final_speed=speed,
    )


@dataclasses.dataclass(frozen=True)
class DropCase:
    """One cell of a drop matrix: an object, a height [m], an orientation, a target."""

    geometry: ObjectGeometry
    height: float
    orientation: str
    target: str


def drop_matrix(
    geometries: Iterable[ObjectGeometry],
    heights: Sequence[float],
    orientations: Sequence[str] = ORIENTATIONS,
    targets: Sequence[str] = TARGETS,
) -> list[DropCase]:
    """Every combination of object, height, orientation and target."""
    return [
        DropCase(g, h, o, t)
        for g in geometries
        for h in heights
        for o in orientations
        for t in targets
    ]


def summarize(results: Sequence[DropResult]) -> dict:
    """The worst figures of a set of drops: ``drop_max_energy_gain``,
    ``drop_max_rebound_ratio``, ``drop_max_rest_penetration_m`` and ``drop_nonfinite``."""
    return {
        "drop_max_energy_gain": max((r.energy_gain for r in results), default=0.0),
        "drop_max_rebound_ratio": max((r.rebound_ratio for r in results), default=0.0),
        "drop_max_rest_penetration_m": max((r.rest_penetration_m for r in results), default=0.0),
        "drop_nonfinite": sum(not r.finite for r in results),
        "drops": len(results),
    }


def write_test_meshes(folder) -> list:
    """Write the drop matrix's two user meshes into ``folder`` and return their paths: a
    convex-ish ellipsoid (``ellipsoid.stl``, 70 x 50 x 40 mm, imported as its hull) and a
    concave L-shaped bracket (``bracket.obj``, 80 x 60 mm legs 20 mm thick, 40 mm deep,
    imported through the convex decomposition)."""
    from pathlib import Path

    import trimesh

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    e = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    e.apply_scale([0.035, 0.025, 0.02])
    e.apply_translation([0.0, 0.0, 0.02])
    ellipsoid = folder / "ellipsoid.stl"
    e.export(ellipsoid)
    # An L profile in the x-z plane (counter-clockwise seen from -y), extruded along y.
    a, b, t, depth = 0.08, 0.06, 0.02, 0.04
    xz = np.array([(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)], dtype=float)
    n = len(xz)
    verts = np.vstack(
        [
            np.c_[xz[:, 0], np.full(n, -depth / 2), xz[:, 1]],
            np.c_[xz[:, 0], np.full(n, depth / 2), xz[:, 1]],
        ]
    )
    cap = [(3, 4, 5), (3, 5, 0), (3, 0, 1), (3, 1, 2)]  # a fan from the reflex corner
    faces = [c for c in cap] + [(i + n, k + n, j + n) for i, j, k in cap]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j + n, j), (i, i + n, j + n)]
    m = trimesh.Trimesh(verts - [a / 3, 0, 0], np.array(faces), process=True)
    trimesh.repair.fix_normals(m)
    bracket = folder / "bracket.obj"
    m.export(bracket)
    return [ellipsoid, bracket]


BENCH_HEIGHTS = (0.05, 0.15, 0.3, 0.5)
"""Drop heights of the benchmark's matrix [m]."""


def bench_geometries(folder, seed: int = 0) -> list[ObjectGeometry]:
    """One object per library category (from ``seed``) and the two test meshes, written to
    ``folder`` and imported at 600 kg/m^3."""
    from station.objects.library import CATEGORIES, make_object
    from station.objects.mesh_import import mesh_object

    out = [make_object(c, c, np.random.default_rng(seed)) for c in sorted(CATEGORIES)]
    out += [mesh_object(p.stem, p, density=600.0, seed=seed) for p in write_test_meshes(folder)]
    return out


def drop_figures(
    scenario: Scenario | None = None,
    quick: bool = False,
    log=None,
) -> dict:
    """The benchmark's drop figures: :func:`summarize` of the matrix (every object of
    :func:`bench_geometries` x ``BENCH_HEIGHTS`` x orientations x targets; ``quick``: the
    lowest and highest height, flat and corner) plus ``bin_rest_penetration_m``, the largest
    resting penetration of the drops into the bin."""
    import tempfile

    heights = (BENCH_HEIGHTS[0], BENCH_HEIGHTS[-1]) if quick else BENCH_HEIGHTS
    orientations = ("flat", "corner") if quick else ORIENTATIONS
    with tempfile.TemporaryDirectory(prefix="drop_meshes_") as folder:
        cases = drop_matrix(bench_geometries(folder), heights, orientations, TARGETS)
        results = []
        for c in cases:
            r = drop_object(c.geometry, c.height, c.orientation, c.target, scenario)
            results.append(r)
            if log is not None and not (
                r.finite and r.energy_gain <= 0.01 and r.rebound_ratio <= 0.15
            ):
                log(f"drop {r.name} {r.height} m {r.orientation} {r.target}: {r.to_json()}")
    out = summarize(results)
    out["bin_rest_penetration_m"] = max(
        (r.rest_penetration_m for r in results if r.target == "bin"), default=0.0
    )
    return out
