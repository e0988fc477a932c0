"""Analytic quality of parallel-jaw grasps on a known mesh.

Contacts: the jaws close along the line through c = t + depth * x (grasp frame G: x
approach, y closing), where graspnetAPI's evaluator puts the centre of its dex-net grasp.
Each jaw starts at c -/+ (w/2) y and moves towards the other; its contact is the first
surface point that ray meets. The contact normals used below point *into* the object.

Contact model: soft finger. At a contact with inward normal n, friction coefficient mu and
unit normal force, the friction cone is linearised as an L-edge pyramid with edges
f_j = n + mu (cos th_j u + sin th_j v), th_j = 2 pi j / L, and the torsion about n is bounded
by gamma = (2/3) mu r (a disc of radius ``contact_radius`` under uniform pressure), giving two
more primitive wrenches (n, +-gamma n). Torques are about the object's centre and divided by
a characteristic length (the object's bounding radius by default), so wrenches are
dimensionless and the metric is independent of units and object size.

Metrics:
  * force closure: the origin lies strictly inside the convex hull of all primitive wrenches;
  * Ferrari-Canny epsilon: the distance from the origin to the boundary of that hull (the L1
    metric: total normal force <= 1), 0 when not force closure. Hull by scipy's Qhull;
  * graspnetAPI's score: the smallest friction coefficient in {0.2, 0.4, ..., 1.2} under
    which the grasp is force closure, ``NO_FORCE_CLOSURE`` (-1.0, graspnetAPI's value for a
    failed grasp) when none is. Lower is better.

For two contacts the force-closure test has a closed form (Nguyen: two soft-finger contacts
are force closure iff the line joining them lies strictly inside both friction cones, here the
pyramids), which makes the graspnetAPI score cheap; tests check it against the hull.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from perception.errors import InvalidParameterError
from perception.grasps.grasp_set import GraspSet
from perception.grasps.mesh_query import MeshQuery, as_query

NO_FORCE_CLOSURE = -1.0
"""graspnetAPI score of a grasp that is not force closure at any tested friction."""

EPSILON_TOLERANCE = 1e-9
"""Ferrari-Canny values at or below this are reported as 0 (not force closure)."""

GRASPNET_FRICTION_GRID = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
"""Friction coefficients graspnetAPI's evaluator tries."""


class ContactStatus(enum.IntEnum):
    """Outcome of closing the jaws on a mesh."""

    OK = 0
    NO_CONTACT = 1  # a jaw travels the full opening without touching the surface
    JAW_INSIDE_OBJECT = 2  # a jaw starts inside the object (the opening is too small)


class QualityReason(enum.IntEnum):
    """Why a grasp got the quality it got."""

    OK = 0  # force closure at the configured friction; epsilon > 0
    NO_CONTACT = 1
    JAW_INSIDE_OBJECT = 2
    NOT_FORCE_CLOSURE = 3  # contacts found but not force closure at the configured friction


@dataclasses.dataclass(frozen=True)
class GraspContacts:
    """Jaw contacts of N grasps, in the mesh (= grasp set) frame.

    Attributes:
      status: (N,) int8 ``ContactStatus`` values.
      points: (N, 2, 3) contacts of the jaw at -y (index 0) and at +y (index 1); NaN unless OK.
      normals: (N, 2, 3) inward unit surface normals at the contacts; NaN unless OK.
    """

    status: np.ndarray
    points: np.ndarray
    normals: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool, both jaws found a contact."""
        return self.status == ContactStatus.OK

    def subset(self, index: np.ndarray) -> GraspContacts:
        """The contacts of the grasps selected by a boolean mask or index array."""
        return GraspContacts(self.status[index], self.points[index], self.normals[index])


def closing_centres(grasps: GraspSet) -> np.ndarray:
    """(N, 3) centres of the closing lines, t + depth * x, in ``grasps.frame`` [m]."""
    return grasps.translations + grasps.depths[:, None] * grasps.approaches


def find_contacts(grasps: GraspSet, mesh: trimesh.Trimesh | MeshQuery) -> GraspContacts:
    """Close each grasp's jaws along its closing line (through t + depth x); the contacts.

    Grasps and mesh must be in the same frame. Vectorised over grasps (one ray per jaw).
    """
    q = as_query(mesh)
    n = len(grasps)
    y = grasps.closing_axes
    half = 0.5 * grasps.widths
    centre = closing_centres(grasps)
    starts = np.concatenate([centre - half[:, None] * y, centre + half[:, None] * y])
    dirs = np.concatenate([y, -y])
    # Unbounded rays: a first hit through a back face means the jaw starts inside.
    hits = q.first_hits(starts, dirs)
    entering = np.einsum("rk,rk->r", hits.normals, dirs) < 0
    in_reach = hits.distance <= np.concatenate([grasps.widths] * 2)
    hit = (hits.hit & entering & in_reach).reshape(2, n)
    inside = (hits.hit & ~entering).reshape(2, n)
    status = np.full(n, ContactStatus.OK, dtype=np.int8)
    status[~hit.all(axis=0)] = ContactStatus.NO_CONTACT
    status[inside.any(axis=0)] = ContactStatus.JAW_INSIDE_OBJECT
    ok = status == ContactStatus.OK
    points = np.where(ok[:, None, None], hits.points.reshape(2, n, 3).transpose(1, 0, 2), np.nan)
    normals = np.where(ok[:, None, None], -hits.normals.reshape(2, n, 3).transpose(1, 0, 2), np.nan)
    return GraspContacts(status, points, normals)


def _tangent_basis(
    normals: np.ndarray, reference: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (u, v) with u along ``reference`` projected on the tangent plane.

    Without a reference (or where it is parallel to n), u comes from the world axis least
    aligned with n; that choice does not rotate with the object.
    """
    n = normals
    ref = np.zeros_like(n) if reference is None else np.asarray(reference, dtype=np.float64)
    u = ref - np.einsum("kj,kj->k", ref, n)[:, None] * n
    norm = np.linalg.norm(u, axis=1)
    bad = norm < 1e-6
    if bad.any():
        axis = np.eye(3)[np.argmin(np.abs(n[bad]), axis=1)]
        u[bad] = axis - np.einsum("kj,kj->k", axis, n[bad])[:, None] * n[bad]
        norm[bad] = np.linalg.norm(u[bad], axis=1)
    u = u / norm[:, None]
    return u, np.cross(n, u)


def _check_friction(friction: float, num_cone_edges: int) -> None:
    if not (math.isfinite(friction) and friction > 0):
        raise InvalidParameterError(
            f"friction coefficient must be a positive number, got {friction}"
        )
    if not (isinstance(num_cone_edges, (int, np.integer)) and num_cone_edges >= 3):
        raise InvalidParameterError(
            f"num_cone_edges must be an integer >= 3, got {num_cone_edges!r}"
        )


def contact_wrenches(
    points: np.ndarray,
    inward_normals: np.ndarray,
    friction: float,
    *,
    centre: np.ndarray,
    characteristic_length: float,
    num_cone_edges: int = 8,
    contact_radius: float = 0.005,
    tangent_reference: np.ndarray | None = None,
) -> np.ndarray:
    """Primitive wrenches of K soft-finger contacts, (K * (L + 2), 6) rows [f, tau / length].

    Args:
      points: (K, 3) contact points [m]; inward_normals: (K, 3) unit normals into the object.
      friction: Coulomb coefficient mu.
      centre: (3,) torque reference point (object centre) [m].
      characteristic_length: torque scale [m], > 0.
      num_cone_edges: L, edges of the friction pyramid.
      contact_radius: soft-contact patch radius [m]; torsion bound (2/3) mu r. 0 = hard finger.
      tangent_reference: (K, 3) directions fixing the pyramid's orientation (e.g. the grasp's
        approach axis; pass one that moves with the object for rigid-motion invariance).
    """
    _check_friction(friction, num_cone_edges)
    if not (math.isfinite(characteristic_length) and characteristic_length > 0):
        raise InvalidParameterError(
            f"characteristic_length must be a positive length [m], got {characteristic_length}"
        )
    if not (math.isfinite(contact_radius) and contact_radius >= 0):
        raise InvalidParameterError(f"contact_radius must be >= 0 [m], got {contact_radius}")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(inward_normals, dtype=np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    u, v = _tangent_basis(n, tangent_reference)
    th = 2.0 * np.pi * np.arange(num_cone_edges) / num_cone_edges
    forces = n[:, None] + friction * (
        np.cos(th)[None, :, None] * u[:, None] + np.sin(th)[None, :, None] * v[:, None]
    )  # (K, L, 3)
    r = p - np.asarray(centre, dtype=np.float64)
    torques = np.cross(r[:, None], forces)
    blocks = [np.concatenate([forces, torques / characteristic_length], axis=2)]
    if contact_radius > 0:
        gamma = (2.0 / 3.0) * friction * contact_radius
        base = np.cross(r, n)
        for sign in (1.0, -1.0):
            tau = (base + sign * gamma * n) / characteristic_length
            blocks.append(np.concatenate([n, tau], axis=1)[:, None])
    return np.concatenate(blocks, axis=1).reshape(-1, 6)


def ferrari_canny_from_wrenches(wrenches: np.ndarray) -> float:
    """Distance from the origin to the boundary of conv(wrenches); 0 if not inside.

    Qhull runs with joggled input (``QJ``): on the highly structured wrench sets of contact
    pyramids it is about twice as fast as exact merging and never fails on degenerate
    input; the error is ~1e-10, and values below ``EPSILON_TOLERANCE`` are reported as 0.
    """
    w = np.asarray(wrenches, dtype=np.float64)
    if len(w) <= w.shape[1]:
        return 0.0  # fewer than dim + 1 points span no full-dimensional hull
    try:
        hull = ConvexHull(w, qhull_options="QJ")
    except (QhullError, ValueError):
        return 0.0
    # equations: unit outward normal a and offset b with a.x + b <= 0 inside; the origin's
    # distance to a facet's plane is -b.
    eps = float(np.min(-hull.equations[:, -1]))
    return eps if eps > EPSILON_TOLERANCE else 0.0


def ferrari_canny_epsilon(
    points: np.ndarray,
    inward_normals: np.ndarray,
    friction: float,
    *,
    centre: np.ndarray,
    characteristic_length: float,
    num_cone_edges: int = 8,
    contact_radius: float = 0.005,
    tangent_reference: np.ndarray | None = None,
) -> float:
    """Ferrari-Canny epsilon (L1) of K contacts, 0 if not force closure (see contact_wrenches)."""
    return ferrari_canny_from_wrenches(
        contact_wrenches(
            points,
            inward_normals,
            friction,
            centre=centre,
            characteristic_length=characteristic_length,
            num_cone_edges=num_cone_edges,
            contact_radius=contact_radius,
            tangent_reference=tangent_reference,
        )
    )


def is_force_closure(
    points: np.ndarray,
    inward_normals: np.ndarray,
    friction: float,
    *,
    centre: np.ndarray,
    characteristic_length: float,
    num_cone_edges: int = 8,
    contact_radius: float = 0.005,
    tangent_reference: np.ndarray | None = None,
) -> bool:
    """Force closure of K soft-finger contacts: the origin is inside the wrench hull."""
    eps = ferrari_canny_epsilon(
        points,
        inward_normals,
        friction,
        centre=centre,
        characteristic_length=characteristic_length,
        num_cone_edges=num_cone_edges,
        contact_radius=contact_radius,
        tangent_reference=tangent_reference,
    )
    return eps > 0.0


def pair_required_friction(
    points: np.ndarray,
    inward_normals: np.ndarray,
    *,
    num_cone_edges: int = 8,
    tangent_reference: np.ndarray | None = None,
) -> np.ndarray:
    """(N,) friction coefficient a contact pair needs for force closure (closed form).

    Two soft-finger contacts (contact radius > 0) are force closure iff the line joining them
    lies strictly inside both L-edge friction pyramids, i.e. iff mu exceeds the value
    returned. inf where a contact line points out of a cone or the contacts coincide.

    Args:
      points: (N, 2, 3) contact pairs; inward_normals: (N, 2, 3) unit normals into the object.
      tangent_reference: (N, 3) or (N, 2, 3) pyramid orientation (see ``contact_wrenches``).
    """
    _check_friction(1.0, num_cone_edges)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2, 3)
    nrm = np.asarray(inward_normals, dtype=np.float64).reshape(-1, 2, 3)
    nrm = nrm / np.linalg.norm(nrm, axis=2, keepdims=True)
    m = len(p)
    if m == 0:
        return np.zeros(0)
    d = p[:, 1] - p[:, 0]
    length = np.linalg.norm(d, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = d / length[:, None]
    dirs = np.stack([a, -a], axis=1).reshape(-1, 3)  # from each contact towards the other
    ref = None
    if tangent_reference is not None:
        ref = np.asarray(tangent_reference, dtype=np.float64)
        ref = np.broadcast_to(ref.reshape(m, -1, 3), (m, 2, 3)).reshape(-1, 3)
    n_flat = nrm.reshape(-1, 3)
    u, v = _tangent_basis(n_flat, ref)
    an = np.einsum("kj,kj->k", dirs, n_flat)
    au = np.einsum("kj,kj->k", dirs, u)
    av = np.einsum("kj,kj->k", dirs, v)
    # The pyramid's cross-section at unit normal height is the regular L-gon with vertices
    # mu (cos th_j, sin th_j); its facet normals lie at th_j + pi / L, apothem mu cos(pi / L).
    half = np.pi / num_cone_edges
    facet = 2.0 * np.pi * np.arange(num_cone_edges) / num_cone_edges + half
    with np.errstate(invalid="ignore", divide="ignore"):
        support = np.max(
            au[:, None] * np.cos(facet)[None] + av[:, None] * np.sin(facet)[None], axis=1
        )
        need = np.maximum(support, 0.0) / (an * math.cos(half))
    need = np.where((an > 1e-12) & np.isfinite(need), need, np.inf).reshape(m, 2).max(axis=1)
    return np.where(length > 1e-12, need, np.inf)


def graspnet_score_from_required_friction(
    required: np.ndarray, grid: tuple[float, ...] = GRASPNET_FRICTION_GRID
) -> np.ndarray:
    """(N,) smallest grid coefficient strictly above ``required``; ``NO_FORCE_CLOSURE`` if none."""
    g = np.asarray(sorted(grid), dtype=np.float64)
    req = np.asarray(required, dtype=np.float64)
    idx = np.searchsorted(g, req, side="right")  # first grid value > required
    out = np.full(req.shape, NO_FORCE_CLOSURE)
    found = idx < len(g)
    out[found] = g[idx[found]]
    return out


@dataclasses.dataclass(frozen=True)
class GraspQualityConfig:
    """Parameters of the analytic quality.

    Attributes:
      friction: coefficient mu at which epsilon and the force-closure reason are computed.
      num_cone_edges: L, facets of the linearised friction cone.
      contact_radius: soft-finger patch radius [m] (torsion bound (2/3) mu r), > 0.
      friction_grid: coefficients for graspnetAPI's score, ascending.
      characteristic_length: torque scale [m]; None = the mesh's bounding radius about its
        centre of mass.
    """

    friction: float = 0.5
    num_cone_edges: int = 8
    contact_radius: float = 0.005
    friction_grid: tuple[float, ...] = GRASPNET_FRICTION_GRID
    characteristic_length: float | None = None

    def __post_init__(self) -> None:
        _check_friction(self.friction, self.num_cone_edges)
        if not (math.isfinite(self.contact_radius) and self.contact_radius > 0):
            raise InvalidParameterError(
                "GraspQualityConfig.contact_radius must be > 0 [m] (soft finger: two contacts "
                f"cannot resist torsion about their axis otherwise), got {self.contact_radius}"
            )
        grid = tuple(float(x) for x in self.friction_grid)
        if not grid or any(not (math.isfinite(x) and x > 0) for x in grid):
            raise InvalidParameterError(
                f"GraspQualityConfig.friction_grid must be positive coefficients, got {grid}"
            )
        if list(grid) != sorted(grid):
            raise InvalidParameterError(
                f"GraspQualityConfig.friction_grid must be ascending, got {grid}"
            )
        cl = self.characteristic_length
        if cl is not None and not (math.isfinite(cl) and cl > 0):
            raise InvalidParameterError(
                f"GraspQualityConfig.characteristic_length must be > 0 [m] or None, got {cl}"
            )


@dataclasses.dataclass(frozen=True)
class GraspQuality:
    """Analytic quality of N grasps.

    Attributes:
      reason: (N,) int8 ``QualityReason`` values.
      epsilon: (N,) Ferrari-Canny epsilon at ``config.friction`` (dimensionless), 0 unless OK.
      min_friction: (N,) graspnetAPI score: smallest grid friction giving force closure,
        ``NO_FORCE_CLOSURE`` (-1) when none or when contacts failed.
      contacts: the jaw contacts the metrics used.
    """

    reason: np.ndarray
    epsilon: np.ndarray
    min_friction: np.ndarray
    contacts: GraspContacts


def evaluate_grasps(
    grasps: GraspSet,
    mesh: trimesh.Trimesh | MeshQuery,
    config: GraspQualityConfig | None = None,
    *,
    compute_epsilon: bool = True,
    contacts: GraspContacts | None = None,
) -> GraspQuality:
    """Contacts, force closure, Ferrari-Canny epsilon and graspnetAPI's score of N grasps.

    The grasps and the mesh share one frame. Torques are about the mesh's centre of mass;
    pyramids are oriented by each grasp's approach axis, so results are invariant to moving
    the object and the grasps together. ``compute_epsilon=False`` skips the hulls (epsilon is
    then 0 for every grasp; reasons and scores are still computed in closed form).
    ``contacts``: reuse ``find_contacts(grasps, mesh)`` computed earlier.
    """
    cfg = GraspQualityConfig() if config is None else config
    q = as_query(mesh)
    if contacts is None:
        contacts = find_contacts(grasps, q)
    elif len(contacts.status) != len(grasps):
        raise InvalidParameterError(
            f"contacts are for {len(contacts.status)} grasps, expected {len(grasps)}"
        )
    n = len(grasps)
    reason = contacts.status.astype(np.int8).copy()  # ContactStatus values map onto reasons
    ok = contacts.ok
    required = np.full(n, np.inf)
    approach = grasps.approaches
    if ok.any():
        required[ok] = pair_required_friction(
            contacts.points[ok],
            contacts.normals[ok],
            num_cone_edges=cfg.num_cone_edges,
            tangent_reference=approach[ok],
        )
    min_friction = graspnet_score_from_required_friction(required, cfg.friction_grid)
    fc = ok & (required < cfg.friction)
    reason[ok & ~fc] = QualityReason.NOT_FORCE_CLOSURE
    epsilon = np.zeros(n)
    if compute_epsilon and fc.any():
        centre = q.centroid
        length = cfg.characteristic_length or q.bounding_radius(centre)
        idx = np.flatnonzero(fc)
        wrenches = contact_wrenches(
            contacts.points[idx].reshape(-1, 3),
            contacts.normals[idx].reshape(-1, 3),
            cfg.friction,
            centre=centre,
            characteristic_length=length,
            num_cone_edges=cfg.num_cone_edges,
            contact_radius=cfg.contact_radius,
            tangent_reference=np.repeat(approach[idx], 2, axis=0),
        ).reshape(len(idx), -1, 6)  # contact-major rows: both contacts of one grasp
        for i, w in zip(idx, wrenches, strict=True):
            epsilon[i] = ferrari_canny_from_wrenches(w)
        # Hull and closed form disagree only within round-off of the cone boundary.
        reason[fc & (epsilon <= 0.0)] = QualityReason.NOT_FORCE_CLOSURE
    return GraspQuality(reason, epsilon, min_friction, contacts)
