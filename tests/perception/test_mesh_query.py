from __future__ import annotations

import numpy as np
import pytest
import trimesh

from perception.errors import InvalidMeshError
from perception.grasps.mesh_query import MeshQuery


def test_first_hits_on_box(box_mesh):
    q = MeshQuery(box_mesh)  # x in [-0.02, 0.02], y in [-0.03, 0.03], z in [0, 0.08]
    o = np.array([[-0.1, 0.0, 0.04], [0.0, 0.0, 0.04], [0.0, 0.0, 0.2], [-0.1, 0.5, 0.04]])
    d = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 0, -1.0], [1.0, 0, 0]])
    h = q.first_hits(o, d)
    np.testing.assert_array_equal(h.hit, [True, True, True, False])
    np.testing.assert_allclose(h.distance[:3], [0.08, 0.02, 0.12])
    np.testing.assert_allclose(h.normals[0], [-1, 0, 0])  # entering through the -x face
    np.testing.assert_allclose(h.normals[1], [1, 0, 0])  # leaving through the +x face
    np.testing.assert_allclose(h.points[2], [0, 0, 0.08])
    assert h.face[3] == -1 and np.isinf(h.distance[3]) and np.all(np.isnan(h.points[3]))
    # Distance window: a short ray misses, min_distance skips the entry face.
    short = q.first_hits(o[:1], d[:1], max_distance=0.05)
    assert not short.hit[0]
    skip = q.first_hits(o[:1], d[:1], min_distance=0.09)
    np.testing.assert_allclose(skip.distance, [0.12])


def test_ray_through_shared_edge_hits(box_mesh):
    q = MeshQuery(box_mesh)
    # Box faces are split along diagonals; aim exactly at a face centre on the diagonal.
    h = q.first_hits([[0.0, -0.1, 0.04]], [[0.0, 1.0, 0.0]])
    assert h.hit[0] and np.isclose(h.distance[0], 0.07)


def test_contains_matches_analytic(box_mesh, cylinder_mesh):
    rng = np.random.default_rng(0)
    p = rng.uniform([-0.05, -0.05, -0.02], [0.05, 0.05, 0.12], (3000, 3))
    inside_box = (np.abs(p[:, 0]) < 0.02) & (np.abs(p[:, 1]) < 0.03) & (p[:, 2] > 0)
    inside_box &= p[:, 2] < 0.08
    np.testing.assert_array_equal(MeshQuery(box_mesh).contains(p), inside_box)
    r = np.hypot(p[:, 0], p[:, 1])
    q = MeshQuery(cylinder_mesh)
    inside_cyl = (r < 0.025) & (p[:, 2] > 0) & (p[:, 2] < 0.1)
    # The 32-gon is inscribed in the circle: ignore points in the thin ring between them.
    clear = (np.abs(r - 0.025) > 0.001) & (np.abs(p[:, 2] - 0.05) < 0.0495)
    clear |= np.abs(p[:, 2] - 0.05) > 0.0505
    np.testing.assert_array_equal(q.contains(p)[clear], inside_cyl[clear])
    w = q.winding_number(np.array([[0, 0, 0.05], [1, 1, 1]]))
    np.testing.assert_allclose(w, [1.0, 0.0], atol=1e-9)


def test_sample_surface_area_weighted_and_deterministic(box_mesh):
    q = MeshQuery(box_mesh)
    p1, f1, n1 = q.sample_surface(20000, np.random.default_rng(3))
    p2, _, _ = q.sample_surface(20000, np.random.default_rng(3))
    np.testing.assert_array_equal(p1, p2)
    # On the surface: one coordinate at its bound.
    on = (
        np.isclose(np.abs(p1[:, 0]), 0.02)
        | np.isclose(np.abs(p1[:, 1]), 0.03)
        | np.isclose(p1[:, 2], 0.0)
        | np.isclose(p1[:, 2], 0.08)
    )
    assert on.all()
    # Fraction on the two x faces (area 2 * 0.06 * 0.08 of the total).
    total = 2 * (0.04 * 0.06 + 0.04 * 0.08 + 0.06 * 0.08)
    frac = np.mean(np.isclose(np.abs(p1[:, 0]), 0.02))
    assert abs(frac - 2 * 0.06 * 0.08 / total) < 0.015
    # Normals are outward: the sample plus a bit of normal is outside.
    assert not q.contains(p1[:200] + 1e-4 * n1[:200]).any()
    assert q.contains(p1[:200] - 1e-4 * n1[:200]).all()
    assert np.isclose(q.area, box_mesh.area)
    assert f1.min() >= 0


def test_bad_meshes():
    with pytest.raises(InvalidMeshError, match="no faces"):
        MeshQuery(trimesh.Trimesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), int)))
    with pytest.raises(InvalidMeshError, match="Trimesh"):
        MeshQuery("box.obj")


def _first_hit_reference(tri: np.ndarray, o: np.ndarray, d: np.ndarray) -> float:
    """Nearest hit distance of one ray, textbook Moller-Trumbore one triangle at a time."""
    best = np.inf
    for a, b, c in tri:
        e1, e2 = b - a, c - a
        p = np.cross(d, e2)
        det = e1 @ p
        if abs(det) < 1e-15:
            continue
        s = o - a
        u = (s @ p) / det
        q = np.cross(s, e1)
        v = (d @ q) / det
        t = (e2 @ q) / det
        if u >= 0 and v >= 0 and u + v <= 1 and 0 < t < best:
            best = t
    return best


def test_first_hits_match_a_per_triangle_reference():
    rng = np.random.default_rng(5)
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    mesh.apply_translation([0.3, -0.2, 0.1])  # away from the origin: the rewrite's worst case
    q = MeshQuery(mesh)
    o = mesh.centroid + rng.uniform(-0.12, 0.12, (60, 3))
    d = rng.normal(size=(60, 3))
    d[:40] = mesh.centroid + rng.uniform(-0.04, 0.04, (40, 3)) - o[:40]  # most aim at it
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    h = q.first_hits(o, d)
    ref = np.array([_first_hit_reference(q.triangles, oi, di) for oi, di in zip(o, d, strict=True)])
    np.testing.assert_array_equal(h.hit, np.isfinite(ref))
    assert h.hit.sum() > 15 and (~h.hit).sum() > 5, "both hits and misses are exercised"
    np.testing.assert_allclose(h.distance[h.hit], ref[h.hit], rtol=1e-9, atol=1e-12)
