"""User meshes as third parties bring them: concave, textured, defective, flat or broken."""

import numpy as np
import pytest
import trimesh
from pydrake.systems.analysis import Simulator
from scipy.spatial import ConvexHull

from station import load_scenario, make_station, place_clutter, settle
from station.datagen import generate_dataset, load_datagen_config
from station.errors import MeshImportError, SimulationError
from station.objects.mesh_cleaning import (
    MAX_PIECE_VERTICES,
    MAX_PIECES,
    MIN_PIECE_THICKNESS,
    clean_pieces,
    solid_mesh,
)
from station.objects.mesh_import import mesh_object
from station.objects.mesh_validation import thickness
from station.objects.sample_meshes import SAMPLES, mug, with_defects, write_textured_obj


def _export(mesh, path):
    mesh.export(path)
    return path


def _min_altitude(points):
    """Smallest triangle altitude of the hull of ``points`` [m] (slivers have ~0)."""
    h = trimesh.convex.convex_hull(points)
    tri = h.triangles
    e = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
    area2 = np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1)
    return float((area2 / np.linalg.norm(e, axis=2).max(axis=1)).min())


@pytest.mark.parametrize("name", ["mug", "bowl", "torus", "l_bracket"])
def test_concave_samples_get_few_clean_pieces_and_solid_mass(tmp_path, name):
    mesh = SAMPLES[name]()
    obj = mesh_object(name, _export(mesh, tmp_path / f"{name}.obj"), density=1000.0)
    assert obj.dimensions["watertight"] == 1.0
    assert 1 < len(obj.pieces) <= MAX_PIECES
    assert obj.mass == pytest.approx(1000.0 * mesh.volume, rel=1e-6)
    for p in obj.pieces:
        assert len(p.vertices) <= MAX_PIECE_VERTICES
        assert thickness(p.vertices) >= MIN_PIECE_THICKNESS
        assert _min_altitude(p.vertices) > 1e-4
    # The pieces hug the object: far less than its hull.
    pieces_volume = sum(ConvexHull(p.vertices).volume for p in obj.pieces)
    assert pieces_volume < 0.8 * mesh.convex_hull.volume


def test_clean_pieces_merge_near_duplicates_drop_slivers_and_specks():
    rng = np.random.default_rng(0)
    cube = np.array([[x, y, z] for x in (0, 0.03) for y in (0, 0.03) for z in (0, 0.03)], float)
    # Near-duplicates of every corner and points almost on an edge: sliver material.
    noisy = np.vstack([cube, cube + rng.normal(0, 1e-6, cube.shape), [[0.015, 1e-7, 0.0]]])
    speck = 0.05 + rng.random((6, 3)) * 1e-4
    sheet = np.c_[rng.random((10, 2)) * 0.03, np.full(10, 0.06) + rng.random(10) * 1e-5]
    pieces = clean_pieces([noisy, speck, sheet], size=0.06)
    assert len(pieces) == 1
    assert len(pieces[0]) == 8
    assert ConvexHull(pieces[0]).volume == pytest.approx(0.03**3, rel=1e-3)


def test_defective_mesh_is_taken_for_its_solid(tmp_path):
    good = mug()
    path = _export(with_defects(good), tmp_path / "mug_defects.obj")
    raw = trimesh.load(path, force="mesh", process=True)
    assert not raw.is_watertight  # duplicate and sliver faces: open as written
    assert solid_mesh(raw).is_watertight
    obj = mesh_object("m", path, density=1000.0)
    assert obj.dimensions["watertight"] == 1.0
    assert obj.mass == pytest.approx(1000.0 * good.volume, rel=1e-3)
    assert 1 < len(obj.pieces) <= MAX_PIECES
    for p in obj.pieces:
        assert _min_altitude(p.vertices) > 1e-4


def test_textured_obj_with_split_seams_is_closed(tmp_path):
    solid = SAMPLES["l_bracket"]()
    path = write_textured_obj(solid, tmp_path / "bracket_textured.obj")
    as_read = trimesh.load(path, force="mesh", process=True)
    assert len(as_read.vertices) > len(solid.vertices)  # split at the seams
    assert not as_read.is_watertight
    obj = mesh_object("bracket", path, density=1000.0)
    assert obj.dimensions["watertight"] == 1.0
    # The solid's mass, not its hull's, and the concave shape kept in pieces.
    assert obj.mass == pytest.approx(1000.0 * solid.volume, rel=1e-6)
    assert obj.mass < 0.6 * 1000.0 * solid.convex_hull.volume
    assert len(obj.pieces) > 1


def _flat_disc(path):
    disc = trimesh.creation.annulus(r_min=0.0, r_max=0.05, height=0.01)
    disc.vertices[:, 2] = 0.0
    return _export(disc, path)


def _nan_box(path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    text = box.export(file_type="obj")
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("v "))
    lines[i] = "v nan 0.0 0.025"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(
    "make, match",
    [
        (_flat_disc, r"is flat: .* valid: a solid at least 0.1 mm thick"),
        (_nan_box, r"NaN or infinite coordinates .* valid: finite coordinates only"),
    ],
    ids=["flat", "nan"],
)
@pytest.mark.parametrize("collision", ["auto", "convex_hull", "decomposition"])
def test_bad_meshes_get_one_clear_error(tmp_path, make, match, collision):
    path = make(tmp_path / "bad.obj")
    with pytest.raises(MeshImportError, match=match):
        mesh_object("bad", path, collision=collision)


def test_datagen_refuses_a_bad_mesh_up_front(tmp_path):
    path = _flat_disc(tmp_path / "flat.obj")
    config = load_datagen_config(
        text=f"""
num_scenes: 3
objects_per_scene: 1
keep_scenario_objects: true
scenario_text: "{{objects: [!MeshObject {{file: {path}}}]}}"
image_size: [160, 120]
"""
    )
    with pytest.raises(MeshImportError, match="is flat"):
        generate_dataset(config, tmp_path / "ds", workers=1, progress=False)
    assert not any((tmp_path / "ds").glob("scene_*"))


class _FailingSimulator:
    """A simulator whose step fails the way Drake's hydroelastic contact did."""

    def __init__(self, simulator):
        self._sim = simulator

    def get_mutable_context(self):
        return self._sim.get_mutable_context()

    def AdvanceTo(self, t):
        self._sim.AdvanceTo(min(t, 0.01))
        raise RuntimeError(
            "Cannot instantiate plane from normal n_F = [-4.1e-12 0 0]; its magnitude is "
            "too small: 4.1e-12\nmore detail"
        )


def test_a_failed_step_is_a_one_line_simulation_error_naming_an_object(tmp_path):
    path = _export(mug(), tmp_path / "mug.obj")
    scenario = load_scenario(
        scenario_text=f"{{objects: [!MeshObject {{file: {path}, name: mymug,"
        " X_WO: {translation: [0.5, 0, 0.0]}}], cameras: []}"
    )
    station = make_station(scenario, cameras=False)
    sim = Simulator(station.diagram)
    root = sim.get_mutable_context()
    station.hold_inputs(root)
    place_clutter(station, root, np.random.default_rng(0))
    sim.Initialize()
    with pytest.raises(SimulationError) as info:
        settle(station, _FailingSimulator(sim))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("mymug:") and "mymug in contact" in message
    assert "Cannot instantiate plane from normal" in message
