"""The procedural object library and user-mesh import."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from station.errors import MeshImportError, ObjectSpecError
from station.objects.geometry import Piece, mass_properties_of_pieces
from station.objects.library import CATEGORIES, make_object
from station.objects.mesh_import import mesh_object

GPNET_CATEGORIES = {
    "bowl",
    "bottle",
    "mug",
    "cylinder",
    "cuboid",
    "tissue_box",
    "soda_can",
    "toy_car",
}


def test_library_has_the_gpnet_categories():
    assert set(CATEGORIES) == GPNET_CATEGORIES


@pytest.mark.parametrize("category", sorted(GPNET_CATEGORIES))
def test_objects_are_deterministic_graspable_and_physical(category):
    a = make_object(category, "a", np.random.default_rng(5))
    b = make_object(category, "a", np.random.default_rng(5))
    c = make_object(category, "a", np.random.default_rng(6))
    assert a.dimensions == b.dimensions
    assert a.dimensions != c.dimensions
    for seed in range(10):
        o = make_object(category, "o", np.random.default_rng(seed))
        lo, hi = o.aabb()
        ext = hi - lo
        # Graspable by an 85 mm gripper across some horizontal extent or a wall/rim.
        assert ext.min() < 0.085 or category == "bowl"
        assert lo[2] == pytest.approx(0.0, abs=1e-9), "object frame is at the bottom"
        assert 0.01 < o.mass < 1.0
        assert np.all(np.linalg.eigvalsh(o.inertia) > 0)
        assert o.surface_mesh().is_watertight


def test_unknown_category_lists_valid():
    with pytest.raises(ObjectSpecError, match="valid: bottle, bowl"):
        make_object("teapot", "x", np.random.default_rng(0))


def test_mass_properties_of_a_box_match_the_closed_form():
    size = (0.1, 0.06, 0.04)
    X = np.eye(4)
    X[:3, 3] = [0.01, -0.02, 0.02]
    m, com, inertia = mass_properties_of_pieces([Piece("box", size, X)], density=500.0)
    assert m == pytest.approx(500.0 * 0.1 * 0.06 * 0.04)
    np.testing.assert_allclose(com, [0.01, -0.02, 0.02], atol=1e-12)
    a, b, c = size
    np.testing.assert_allclose(
        np.diag(inertia),
        m / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]),
        rtol=1e-9,
    )


def test_mass_properties_of_two_disjoint_pieces_add_up():
    X1, X2 = np.eye(4), np.eye(4)
    X1[:3, 3] = [-0.1, 0, 0]
    X2[:3, 3] = [0.1, 0, 0]
    m, com, inertia = mass_properties_of_pieces(
        [Piece("box", (0.02, 0.02, 0.02), X1), Piece("box", (0.02, 0.02, 0.02), X2)], 1000.0
    )
    m1 = 1000.0 * 0.02**3
    assert m == pytest.approx(2 * m1)
    np.testing.assert_allclose(com, 0.0, atol=1e-12)
    # Parallel axis: the y and z inertia grow by 2 * m1 * 0.1^2.
    assert inertia[1, 1] == pytest.approx(2 * (m1 * 0.0008 / 12 + m1 * 0.01))


def _cup_file(tmp_path):
    profile = np.array(
        [[0.0, 0], [0.04, 0], [0.04, 0.09], [0.034, 0.09], [0.034, 0.008], [0.0, 0.008]]
    )
    cup = trimesh.creation.revolve(profile, sections=48)
    path = tmp_path / "cup.obj"
    cup.export(path)
    return path, cup


def test_concave_mesh_is_decomposed_and_keeps_its_volume(tmp_path):
    path, cup = _cup_file(tmp_path)
    obj = mesh_object("cup", path, scale=1.0, density=1000.0)
    assert len(obj.pieces) > 1, "a cup's hull would fill it in"
    assert obj.mass == pytest.approx(1000.0 * cup.volume, rel=1e-6)
    hull_volume = cup.convex_hull.volume
    pieces_volume = sum(trimesh.convex.convex_hull(p.vertices).volume for p in obj.pieces)
    # The pieces hug the wall: much closer to the cup's volume than its hull is.
    assert pieces_volume < 0.6 * hull_volume
    # And they cover the cup: sample points inside the material lie in some piece.
    rng = np.random.default_rng(0)
    n = 400
    # Points in the wall (r in [34, 40] mm, z in [8, 90] mm) and the bottom (z < 8 mm).
    r = np.r_[rng.uniform(0.0345, 0.0395, n), 0.039 * np.sqrt(rng.uniform(0, 1, n))]
    z = np.r_[rng.uniform(0.009, 0.089, n), rng.uniform(0.0005, 0.0075, n)]
    a = rng.uniform(0, 2 * np.pi, 2 * n)
    pts = np.c_[r * np.cos(a), r * np.sin(a), z]
    inside = np.zeros(len(pts), bool)
    for p in obj.pieces:
        eq = ConvexHull(p.vertices).equations
        inside |= np.all(pts @ eq[:, :3].T + eq[:, 3] <= 1e-4, axis=1)
    assert inside.mean() > 0.9
    # And the hollow stays hollow: the cup's inside is mostly free.
    hollow = np.c_[0.02 * np.cos(a[:n]), 0.02 * np.sin(a[:n]), rng.uniform(0.03, 0.08, n)]
    filled = np.zeros(n, bool)
    for p in obj.pieces:
        eq = ConvexHull(p.vertices).equations
        filled |= np.all(hollow @ eq[:, :3].T + eq[:, 3] <= 0, axis=1)
    assert filled.mean() < 0.1


def test_scale_scales_mass_by_the_cube(tmp_path):
    path, _ = _cup_file(tmp_path)
    a = mesh_object("a", path, scale=1.0, collision="convex_hull")
    b = mesh_object("b", path, scale=2.0, collision="convex_hull")
    assert b.mass == pytest.approx(8 * a.mass, rel=1e-6)
    assert len(a.pieces) == 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"path": "missing.obj"}, "does not exist"),
        ({"path": "cup.fbx"}, "valid: .obj, .stl, .ply"),
        ({"scale": 0.0}, "scale must be a positive"),
        ({"scale": -1.0}, "scale must be a positive"),
        ({"density": 0.0}, "density must be a positive"),
        ({"collision": "vhacd"}, "valid: auto, convex_hull, decomposition"),
    ],
)
def test_bad_mesh_inputs(tmp_path, kwargs, match):
    path, _ = _cup_file(tmp_path)
    args = {"path": path, "scale": 1.0, "density": 500.0, "collision": "auto"} | kwargs
    if isinstance(args["path"], str):
        args["path"] = tmp_path / args["path"]
    with pytest.raises(MeshImportError, match=match):
        mesh_object("x", **args)


@pytest.mark.parametrize("category", sorted(CATEGORIES))
def test_bounds_are_cached_and_match_the_meshes(category, monkeypatch):
    o = make_object(category, category, np.random.default_rng(3))
    verts = np.vstack([p.to_trimesh().vertices for p in o.pieces if p.collision])
    every = np.vstack([p.to_trimesh().vertices for p in o.pieces])
    expected_radius = float(np.linalg.norm(every, axis=1).max())
    np.testing.assert_allclose(o.aabb(), [verts.min(axis=0), verts.max(axis=0)])
    assert o.bounding_radius() == pytest.approx(expected_radius)
    calls = []
    original = Piece.to_trimesh
    monkeypatch.setattr(Piece, "to_trimesh", lambda self: calls.append(1) or original(self))
    for _ in range(5):
        o.aabb()
        o.bounding_radius()
    assert calls == [], "bounds rebuilt the piece meshes"
    assert not o.pieces[0].vertices_O.flags.writeable
