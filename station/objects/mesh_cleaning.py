"""Make user meshes and their convex decompositions fit for simulation.

Two jobs, both on geometry in the object frame O [m]:

* :func:`solid_mesh`: the closed solid a file describes. Texturing tools split vertices at UV
  seams, so a closed mesh read as written looks open; converters leave degenerate and
  duplicate faces and specks of loose geometry. Merging vertices by position and dropping
  those faces gives the mesh whose watertightness, volume and inertia mean something.
* :func:`clean_pieces`: convex pieces Drake can simulate quickly and without failing. CoACD's
  hulls carry near-duplicate vertices, sliver facets and tiny pieces; Drake turns each
  compliant convex piece into tetrahedra (hull triangles fanned to the centroid) and a
  hydroelastic contact with a sliver tetrahedron throws ("Cannot instantiate plane from
  normal ... its magnitude is too small"). The cost of a contact grows with the pieces'
  triangle counts, so each piece keeps at most ``max_vertices`` vertices, and at most
  ``max_pieces`` pieces are kept.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from station.objects.mesh_validation import thickness

# Pieces and their resolution: enough for a mug's wall, bottom and handle.
MAX_PIECES = 8
MAX_PIECE_VERTICES = 16
# A vertex whose removal shrinks its piece by less than this share of the piece's volume
# only adds sliver facets; it goes whatever the vertex budget.
MIN_VERTEX_VOLUME_SHARE = 2e-3
# Vertices of a piece closer than this share of the object's size are merged.
MERGE_SHARE = 0.01
# Pieces thinner than this [m] or smaller than this share of all pieces' volume are dropped.
MIN_PIECE_THICKNESS = 1e-3
MIN_PIECE_VOLUME_SHARE = 2e-3
# Loose components holding less than this share of the solid's volume are specks.
SPECK_VOLUME_SHARE = 1e-3


def solid_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` with vertices merged by position alone (UVs and normals ignored), degenerate,
    duplicate and unused geometry removed and loose specks dropped: the solid it describes.
    The input is not modified."""
    m = trimesh.Trimesh(
        np.asarray(mesh.vertices, dtype=float).copy(), np.asarray(mesh.faces).copy(), process=False
    )
    m.merge_vertices(merge_tex=True, merge_norm=True)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if m.body_count > 1:
        parts = m.split(only_watertight=False)
        volumes = np.array([abs(p.volume) if p.is_watertight else 0.0 for p in parts])
        keep = [
            p
            for p, v in zip(parts, volumes, strict=True)
            if v >= SPECK_VOLUME_SHARE * volumes.sum()
        ]
        if keep and len(keep) < len(parts):
            m = trimesh.util.concatenate(keep)
    return m


def _hull(points: np.ndarray) -> ConvexHull | None:
    try:
        return ConvexHull(points)
    except (QhullError, ValueError):
        return None


def _merge_close(points: np.ndarray, tol: float) -> np.ndarray:
    """One point per cluster of points closer than about ``tol`` [m] (their mean)."""
    keys = np.floor(points / tol).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((inverse.max() + 1, 3))
    np.add.at(sums, inverse, points)
    return sums / np.bincount(inverse)[:, None]


def simplify_hull(
    points: np.ndarray,
    max_vertices: int = MAX_PIECE_VERTICES,
    min_share: float = MIN_VERTEX_VOLUME_SHARE,
) -> np.ndarray | None:
    """Hull vertices of ``points`` (V,3) after dropping the vertices whose removal costs the
    least volume, while more than ``max_vertices`` remain or that cost is below ``min_share``
    of the volume (over budget, a third of the excess goes per round). None if the points
    span no volume."""
    hull = _hull(points)
    if hull is None:
        return None
    pts = points[hull.vertices]
    while len(pts) > 4:
        hull = _hull(pts)
        if hull is None:
            return None
        pts = pts[hull.vertices]
        volume = hull.volume
        losses = np.full(len(pts), np.inf)
        for i in range(len(pts)):
            h = _hull(np.delete(pts, i, axis=0))
            if h is not None:
                losses[i] = volume - h.volume
        order = np.argsort(losses, kind="stable")
        excess = len(pts) - max_vertices
        if excess <= 0 and losses[order[0]] >= min_share * volume:
            break
        drop = order[: max(1, min(excess // 3, len(pts) - 4))]
        pts = np.delete(pts, drop, axis=0)
    return pts


def clean_pieces(
    vertex_sets: list[np.ndarray],
    size: float,
    max_pieces: int = MAX_PIECES,
    max_vertices: int = MAX_PIECE_VERTICES,
) -> list[np.ndarray]:
    """Convex pieces (each an (V,3) vertex array [m]) fit for hydroelastic contact: close
    vertices merged (within ``MERGE_SHARE * size``, ``size`` the object's largest extent
    [m]), each hull simplified to at most ``max_vertices`` vertices without sliver facets,
    thin and tiny pieces dropped, at most ``max_pieces`` kept (the largest). Possibly empty."""
    tol = MERGE_SHARE * size
    cleaned: list[tuple[float, np.ndarray]] = []
    for v in vertex_sets:
        v = np.asarray(v, dtype=float)
        if len(v) < 4 or not np.isfinite(v).all():
            continue
        pts = simplify_hull(_merge_close(v, tol), max_vertices)
        if pts is None or thickness(pts) < MIN_PIECE_THICKNESS:
            continue
        cleaned.append((ConvexHull(pts).volume, pts))
    if not cleaned:
        return []
    volumes = np.array([vol for vol, _ in cleaned])
    keep = np.argsort(-volumes, kind="stable")[:max_pieces]
    keep = [i for i in sorted(keep) if volumes[i] >= MIN_PIECE_VOLUME_SHARE * volumes.sum()]
    return [cleaned[i][1] for i in keep]
