"""Object segmentation of a foreground cloud by convex joins (objects never seen before).

Touching objects are one cluster to a distance rule (DBSCAN): the points of two boxes side by
side are closer than any sensible neighbourhood radius. What separates them is the shape of
the join: an object's own surface is locally convex, or curves gently where it is concave (a
bowl's inside), while two objects meet in a concave crease (a box beside a taller one) or in
a step between parallel faces (a box top beside a lower top).

1. Patches: the points are joined to their neighbours within ``radius``; the components of
   the joins whose normals are within ``smooth_deg`` and whose two points are both flat
   (surface variation at most ``max_variation`` within ``curvature_radius``) are smooth
   patches: a box's faces, a cylinder's side, a bowl's inside. Edge and crease points
   join the patch they share the most neighbour pairs with, pass after pass.
2. Joins: for two touching patches a and b, n_a and n_b are the mean unit normals of their
   points within ``join_reach`` of where they touch. Over the touching point pairs (i in a,
   j in b), convexity = mean of (n_a - n_b) . (p_i - p_j) / |p_i - p_j|: about +theta for a
   convex join of normals theta apart, about -theta for a concave one. A join is cut when
   it is concave by more than ``concave_tolerance_deg`` (below -2 sin(tolerance / 2)), or
   when it is a step: normals within ``step_parallel_deg`` of each other and the two
   sides' mean points more than ``step_height`` apart along them.
3. Segments: the components of the patches over the joins kept. Segments under
   ``min_points`` points are noise (-1); labels are numbered by size, largest first. The
   points are processed in a canonical order, so the labels do not depend on theirs.

Patch normals, not each point's, are what make the rule robust: normals estimated over a
neighbourhood blur a crease into a run of small, each acceptable, turns. What it gets wrong
(measured on rendered clutter, see the README): a mug falls apart into rim, inside and
handle (its inside is a step below its rim), and a lying bottle can join the boxes it
touches. Two coplanar faces of different objects touching without a gap stay one
segment: nothing in the geometry tells them apart. Lengths in metres, any frame (the
normals' frame); normals face the camera.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from perception.errors import InvalidParameterError


@dataclasses.dataclass
class SegmentationConfig:
    """How :func:`segment_convex` cuts a cloud (module docstring for the rules).

    Attributes:
      radius: neighbour graph radius [m] (about one and a half voxels).
      smooth_deg: neighbours whose normals are within this are one patch [deg].
      curvature_radius: the neighbourhood of a point's surface variation [m].
      max_variation: points of more surface variation (edges, creases) join a patch only
        as its neighbours, never link two.
      join_reach: a patch is summarised by its points within this of a join [m].
      concave_tolerance_deg: a join this concave still connects [deg].
      step_height: parallel faces further apart than this along their normal are a step
        [m].
      step_parallel_deg: the normals of a step are at most this apart [deg].
      min_points: smaller segments join a neighbour or are noise.
    """

    radius: float = 0.0075
    smooth_deg: float = 15.0
    curvature_radius: float = 0.01
    max_variation: float = 0.03
    join_reach: float = 0.02
    concave_tolerance_deg: float = 10.0
    step_height: float = 0.005
    step_parallel_deg: float = 30.0
    min_points: int = 10

    @classmethod
    def for_voxels(cls, voxel_size: float, min_points: int = 10) -> SegmentationConfig:
        """The defaults for a cloud voxelled at ``voxel_size`` [m]: the neighbour graph
        reaches the next voxels (diagonals included), whatever their size."""
        return cls(radius=max(cls.radius, 1.5 * voxel_size), min_points=min_points)

    def __post_init__(self) -> None:
        for name in ("radius", "curvature_radius", "join_reach", "step_height"):
            r = getattr(self, name)
            if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
                raise InvalidParameterError(
                    f"SegmentationConfig.{name} must be a positive length [m], got {r!r}"
                )
        for name, hi in (
            ("smooth_deg", 180.0),
            ("concave_tolerance_deg", 180.0),
            ("step_parallel_deg", 90.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= hi):
                raise InvalidParameterError(
                    f"SegmentationConfig.{name} must be in [0, {hi:g}] degrees, got {v!r}"
                )
        v = self.max_variation
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1 / 3):
            raise InvalidParameterError(
                f"SegmentationConfig.max_variation must be in [0, 1/3], got {v!r}"
            )
        m = self.min_points
        if not (isinstance(m, int) and not isinstance(m, bool) and m >= 1):
            raise InvalidParameterError(
                f"SegmentationConfig.min_points must be an integer >= 1, got {m!r}"
            )


def _components(n: int, pairs: np.ndarray) -> np.ndarray:
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1]


def surface_variation(points: np.ndarray, radius: float) -> np.ndarray:
    """(N,) the surface variation l0 / (l0 + l1 + l2) of each point's neighbourhood within
    ``radius`` [m] (l0 the smallest eigenvalue of its covariance): 0 on a plane, about 0.01
    on a 3 cm cylinder seen at 1 cm, 0.1 and more on an edge or a crease."""
    n = len(points)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray").reshape(-1, 2)
    i = np.r_[np.arange(n), pairs[:, 0], pairs[:, 1]]
    j = np.r_[np.arange(n), pairs[:, 1], pairs[:, 0]]
    count = np.bincount(i, minlength=n).astype(float)
    q = points[j]
    mean = np.zeros((n, 3))
    np.add.at(mean, i, q)
    mean /= count[:, None]
    outer = np.zeros((n, 3, 3))
    np.add.at(outer, i, q[:, :, None] * q[:, None, :])
    cov = outer / count[:, None, None] - mean[:, :, None] * mean[:, None, :]
    lam = np.linalg.eigvalsh(cov)
    total = lam.sum(axis=1)
    return np.where(total > 0, lam[:, 0] / np.maximum(total, 1e-30), 0.0)


def smooth_patches(
    points: np.ndarray,
    normals: np.ndarray,
    pairs: np.ndarray,
    smooth_deg: float,
    flat: np.ndarray | None = None,
) -> np.ndarray:
    """(N,) int: components of the neighbour ``pairs`` (E, 2) whose normals are within
    ``smooth_deg`` of each other (faces, cylinders, a bowl's inside) and, with ``flat``
    (N,) bool, whose two points are both flat (an edge point joins no patch by itself)."""
    dot = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]])
    keep = dot > math.cos(math.radians(smooth_deg))
    if flat is not None:
        keep &= flat[pairs[:, 0]] & flat[pairs[:, 1]]
    return _components(len(points), pairs[keep])


def _join_small(comp: np.ndarray, pairs: np.ndarray, min_points: int) -> np.ndarray:
    """Patches under ``min_points`` points moved into the big patch they share the most
    ``pairs`` with, pass after pass (a run of edge points joins from the patch inwards);
    those touching no big patch are left."""
    a0, b0 = pairs[:, 0], pairs[:, 1]
    for _ in range(64):
        sizes = np.bincount(comp)
        a, b = comp[a0], comp[b0]
        links = np.r_[np.c_[a, b], np.c_[b, a]]
        links = links[(sizes[links[:, 0]] < min_points) & (sizes[links[:, 1]] >= min_points)]
        if len(links) == 0:
            return comp
        uniq, counts = np.unique(links, axis=0, return_counts=True)
        uniq = uniq[np.lexsort((-counts, uniq[:, 0]))]
        first = np.r_[True, uniq[1:, 0] != uniq[:-1, 0]]
        target = np.arange(len(sizes))
        target[uniq[first, 0]] = uniq[first, 1]
        comp = target[comp]
    return comp


def join_convexity(
    points: np.ndarray, normals: np.ndarray, comp: np.ndarray, pairs: np.ndarray, near: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For each pair of touching patches: ``(patch pairs (J, 2), convexity (J,), offset (J,),
    normals' dot (J,))``.

    Each side of a join is summarised by the mean point c and mean unit normal n of its
    points within ``near`` [m] of the points where the two touch. convexity is the mean over
    the touching point pairs (i in a, j in b) of (n_a - n_b) . (p_i - p_j) / |p_i - p_j|;
    offset [m] = |n . (c_a - c_b)| with n the mean of n_a and n_b (how far apart two
    parallel faces lie along their normal)."""
    a, b = comp[pairs[:, 0]], comp[pairs[:, 1]]
    cross = a != b
    empty = np.zeros(0)
    if not cross.any():
        return np.zeros((0, 2), np.int64), empty, empty, empty
    ia, ib = pairs[cross, 0], pairs[cross, 1]
    lo, hi = np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])
    swap = comp[ia] != lo  # orient each touching pair as (point of lo, point of hi)
    ia, ib = np.where(swap, ib, ia), np.where(swap, ia, ib)
    joins, inverse = np.unique(np.c_[lo, hi], axis=0, return_inverse=True)
    inverse = inverse.ravel()
    tree = cKDTree(points)
    conv, offset, dot = np.zeros(len(joins)), np.zeros(len(joins)), np.zeros(len(joins))
    for k, (pa, pb) in enumerate(joins):
        sel = inverse == k
        touch = np.unique(np.r_[ia[sel], ib[sel]])
        around = np.unique(np.concatenate(tree.query_ball_point(points[touch], near)))
        sa, sb = around[comp[around] == pa], around[comp[around] == pb]
        na, nb = _unit(normals[sa].sum(axis=0)), _unit(normals[sb].sum(axis=0))
        d = points[ia[sel]] - points[ib[sel]]
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        conv[k] = float(np.mean(d @ (na - nb)))
        offset[k] = abs(_unit(na + nb) @ (points[sa].mean(axis=0) - points[sb].mean(axis=0)))
        dot[k] = na @ nb
    return joins, conv, offset, dot


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def segment_convex(
    points: np.ndarray, normals: np.ndarray, config: SegmentationConfig | None = None
) -> np.ndarray:
    """(N,) int segment label per point of ``points`` (N, 3) with unit ``normals`` (N, 3)
    facing the camera; -1 is noise (a patch under ``min_points`` touching no other).
    Deterministic (no randomness)."""
    cfg = config or SegmentationConfig()
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    if len(p) != len(nrm):
        raise InvalidParameterError(
            f"points and normals must have the same length, got {len(p)} and {len(nrm)}"
        )
    n = len(p)
    if n == 0:
        return np.zeros(0, np.int64)
    # work in a canonical point order (by coordinates): ties (an edge point between two
    # patches, segments of one size) are then broken the same way whatever the input order
    order = np.lexsort(np.c_[p, nrm].T[::-1])
    labels = np.empty(n, np.int64)
    labels[order] = _segment_sorted(p[order], nrm[order], cfg)
    return labels


def _segment_sorted(p: np.ndarray, nrm: np.ndarray, cfg: SegmentationConfig) -> np.ndarray:
    n = len(p)
    pairs = cKDTree(p).query_pairs(cfg.radius, output_type="ndarray").astype(np.int64)
    pairs = pairs.reshape(-1, 2)
    flat = surface_variation(p, cfg.curvature_radius) <= cfg.max_variation
    comp = smooth_patches(p, nrm, pairs, cfg.smooth_deg, flat)
    comp = _join_small(comp, pairs, cfg.min_points)
    joins, conv, offset, dot = join_convexity(p, nrm, comp, pairs, cfg.join_reach)
    concave = conv < -2.0 * math.sin(math.radians(cfg.concave_tolerance_deg) / 2)
    is_step = (dot > math.cos(math.radians(cfg.step_parallel_deg))) & (offset > cfg.step_height)
    ok = joins[~(concave | is_step)]
    # relabel comp to 0..K-1, then join across the convex joins
    uniq, comp = np.unique(comp, return_inverse=True)
    remap = np.searchsorted(uniq, ok) if len(ok) else np.zeros((0, 2), np.int64)
    seg = _components(len(uniq), remap.reshape(-1, 2))[comp]
    sizes = np.bincount(seg)
    small = sizes[seg] < cfg.min_points
    labels = np.full(n, -1, np.int64)
    big = np.unique(seg[~small])
    order = big[np.argsort(-sizes[big], kind="stable")]
    rank = np.full(len(sizes), -1, np.int64)
    rank[order] = np.arange(len(order))
    labels[~small] = rank[seg[~small]]
    return labels
