"""Grasp evaluation: the yardstick every detector is judged by.

Given a scene (object meshes posed in a frame F, ground-truth labels, a support plane or a
scene point cloud) and any ``GraspSet`` in F (ours, or a graspnetAPI ``.npy`` of a detector
we did not write), :func:`evaluate_grasp_set` runs greedy NMS and computes:

Ranking. After NMS (graspnetAPI's 0.03 m / 30 deg by default) the N kept grasps are sorted by
descending score (stable: ties keep their input order); optionally only the best
``max_grasps`` are kept. "The top k%" of N grasps are the first ``m(k) = ceil(k * N / 100)``
of that order (integer arithmetic, so 30% of 10 is 3, and any non-empty set has m >= 1).

Simulation success@k%: the share of the top k% whose simulated trial succeeded,
``mean(success[:m(k)])``. The trial outcomes come from the caller, as booleans aligned with
the input grasps or as a callable run on the kept grasps (perception runs no simulator).

Rule success@k% and coverage@k% (GPNet's rule): prediction p matches label l when
``|c_p - c_l| <= rule_translation`` (25 mm) and ``angle(R_p, R_l) <= rule_rotation`` (30 deg),
where the angle is the geodesic angle modulo the jaw swap, ``min(angle(R_p^T R_l),
angle(R_p^T R_l diag(1, -1, -1)))`` (a parallel-jaw grasp equals itself turned half a turn
about its approach axis), and c is the *closing centre* ``t + depth * x`` (where the jaws
close, DESIGN.md's grasp convention; GPNet's grasp centre, the midpoint of the contacts) by
default, or the grasp point ``t`` with ``CentreConvention.GRASP_POINT``. Rule success@k% is
the share of the top k% predictions that match at least one label; coverage@k% is the share
of labels matched by at least one of the top k% predictions.

Force-closure AP (graspnetAPI's definition): every kept grasp belongs to the object whose
surface is nearest its grasp point t; per object only its best ``ap_max_per_object = 10``
grasps stay in the running (graspnetAPI's cap, which rewards spreading grasps over the
objects); of those, take the top ``K = 50`` by score (n <= K of them). Grasp i is *correct
at mu* when it is collision-free (see below) and force closure at friction mu, i.e. its
graspnetAPI score s_i (the smallest mu' in {0.2, 0.4, ..., 1.2} with force closure,
``grasp_quality.NO_FORCE_CLOSURE`` when none) obeys ``0 < s_i <= mu``. For each mu,
``P_mu(k) = #{correct at mu among the first min(k, n)} / k`` for k = 1..K (the denominator
stays k when fewer than k grasps exist, as in graspnetAPI, so too few grasps cost
precision), ``AP_mu = mean_k P_mu(k)``, and ``AP = mean_mu AP_mu``; AP_0.4 and AP_0.8 are
reported too. A single object can therefore reach at most mean_k min(k, 10) / k = 0.51.
Force closure uses the jaw contacts on the one object the jaws close on: both jaw contacts
must be the first surfaces met in the whole scene and lie on the same object
(``assign_grasps_to_objects``); contacts on two objects, or none, fail (graspnetAPI tests
its assigned object alone and relies on the collision test for the others).

Collision rate: the share of kept grasps whose gripper boxes (``GripperBoxModel``,
graspnetAPI's by default) hit the scene: any object mesh (``MeshCollisionChecker``) or the
support plane z = ``plane_z`` (``support_plane_collision``), or, with
``CollisionSource.POINT_CLOUD``, at least ``min_collision_points`` points of the scene cloud
(``check_point_cloud``). The same collision flags gate AP's "correct". Also given at k%.

All poses share the scene frame F (SI units); nothing here imports the station.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from perception.errors import FrameMismatchError, InvalidParameterError
from perception.grasps.grasp_set import GraspSet, rigid_matrix
from perception.grasps.gripper_geometry import (
    GRASPNET_BOX_MODEL,
    GripperBoxModel,
    MeshCollisionChecker,
    check_point_cloud,
    support_plane_collision,
)
from perception.grasps.mesh_query import MeshQuery
from perception.grasps.nms import nms_indices, symmetric_rotation_distance
from perception.grasps.quality import (
    GRASPNET_FRICTION_GRID,
    NO_FORCE_CLOSURE,
    GraspContacts,
    GraspQualityConfig,
    closing_centres,
    evaluate_grasps,
    find_contacts,
)

SUCCESS_PERCENTS = (10, 30, 50, 100)
"""The k of success@k% and coverage@k%."""

AP_TOP_K = 50
"""graspnetAPI ranks this many grasps per scene for AP."""

AP_MAX_PER_OBJECT = 10
"""graspnetAPI ranks at most this many grasps per object for AP."""

RULE_TRANSLATION = 0.025
"""GPNet's rule: label and prediction centres at most this far apart [m]."""

RULE_ROTATION_RAD = math.radians(30.0)
"""GPNet's rule: at most this rotation apart, modulo the jaw swap [rad]."""

CONTACT_MATCH_TOLERANCE = 1e-6
"""Largest distance between a jaw's contact on one object and on the whole scene [m]."""

NO_OBJECT = -1
"""``assign_grasps_to_objects`` value of a grasp that closes on no single object."""

SimSuccess = np.ndarray | Callable[[GraspSet], np.ndarray]
"""Trial outcomes: (N,) bool aligned with the input grasps, or a callable that takes the kept
(NMS, sorted) grasps and returns their (M,) bool outcomes."""


class CentreConvention(enum.Enum):
    """Which point of a grasp the rule compares."""

    CLOSING_CENTRE = "closing_centre"  # t + depth * x, where the jaws close
    GRASP_POINT = "grasp_point"  # t, graspnetAPI's translation


class CollisionSource(enum.Enum):
    """What the gripper boxes are tested against."""

    AUTO = "auto"  # meshes (+ plane) when the scene has objects, else the point cloud
    MESHES = "meshes"  # object meshes and the support plane
    POINT_CLOUD = "point_cloud"  # the scene's point cloud


def grasp_centres(grasps: GraspSet, convention: CentreConvention) -> np.ndarray:
    """(N, 3) the compared point of each grasp in ``grasps.frame`` [m]."""
    if convention is CentreConvention.CLOSING_CENTRE:
        return closing_centres(grasps)
    if convention is CentreConvention.GRASP_POINT:
        return np.array(grasps.translations)
    raise InvalidParameterError(
        f"unknown centre convention {convention!r}; valid: "
        f"{', '.join(c.name for c in CentreConvention)}"
    )


# --------------------------------------------------------------------------- scene


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """One ground-truth object of an evaluation scene.

    Attributes:
      name: a label for reports.
      mesh: closed triangle mesh in the object frame O [m] (several closed pieces are fine).
      X_FO: 4x4 pose of O in the scene frame F.
      object_id: the id labels and grasps carry for this object.
    """

    name: str
    mesh: trimesh.Trimesh
    X_FO: np.ndarray
    object_id: int = -1

    def __post_init__(self) -> None:
        object.__setattr__(self, "X_FO", rigid_matrix(self.X_FO, f"SceneObject {self.name} X_FO"))
        if not isinstance(self.mesh, trimesh.Trimesh) or len(self.mesh.faces) == 0:
            raise InvalidParameterError(
                f"SceneObject {self.name!r} needs a non-empty trimesh.Trimesh, got "
                f"{type(self.mesh).__name__}"
            )

    def mesh_in_scene(self) -> trimesh.Trimesh:
        """The mesh posed in the scene frame F."""
        m = self.mesh.copy()
        m.apply_transform(self.X_FO)
        return m


@dataclasses.dataclass(frozen=True)
class EvalScene:
    """Ground truth of one scene, all in frame ``frame``.

    Attributes:
      frame: name of F; grasps and labels must be in it.
      objects: the objects (meshes and poses); empty for point-cloud-only scenes.
      labels: ground-truth grasps in F, or None when the scene has none.
      plane_z: height of the support plane z = plane_z in F [m] (F z-up), None = no plane.
      points: (P, 3) scene point cloud in F [m] for ``CollisionSource.POINT_CLOUD``.
    """

    frame: str
    objects: tuple[SceneObject, ...] = ()
    labels: GraspSet | None = None
    plane_z: float | None = 0.0
    points: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        if self.labels is not None and self.labels.frame != self.frame:
            raise FrameMismatchError(
                f"scene labels are in frame {self.labels.frame!r} but the scene is in "
                f"{self.frame!r}; transform them first (GraspSet.transformed)"
            )
        if self.points is not None:
            p = np.asarray(self.points, dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 3:
                raise InvalidParameterError(f"scene points must have shape (P, 3), got {p.shape}")
            object.__setattr__(self, "points", p)
        if self.plane_z is not None and not math.isfinite(self.plane_z):
            raise InvalidParameterError(f"plane_z must be finite or None, got {self.plane_z}")


# --------------------------------------------------------------------------- config


@dataclasses.dataclass(frozen=True)
class GraspEvalConfig:
    """Parameters of the evaluation (SI units, radians).

    Attributes:
      percents: the k of success@k% and coverage@k%, integers in 1..100.
      apply_nms: run greedy NMS first (``nms_translation``, ``nms_rotation_rad``).
      max_grasps: keep only this many best grasps after NMS (None = all).
      rule_translation, rule_rotation_rad: GPNet's matching thresholds (inclusive).
      centre: the point the rule compares.
      ap_top_k: K of graspnetAPI's AP.
      ap_max_per_object: graspnetAPI ranks at most this many grasps per object (each grasp
        belongs to the object with the surface point nearest its grasp point t) before taking
        the scene's top K; None = no cap.
      ap_frictions: the mu of AP, ascending (graspnetAPI's 0.2..1.2).
      box_model: gripper boxes for collisions: graspnetAPI's by default (published
        numbers); a real gripper's is ``GripperBoxModel.from_spec(spec, approach)``, which
        ``station.evaluation`` passes by default (its trials' gripper and approach).
      collision_source: what the boxes are tested against.
      collision_spacing: surface sample spacing of the mesh collision test [m].
      min_collision_points: cloud points in a box that make a collision.
      quality: force-closure parameters (cone edges, contact radius).
    """

    percents: tuple[int, ...] = SUCCESS_PERCENTS
    apply_nms: bool = True
    nms_translation: float = 0.03
    nms_rotation_rad: float = math.radians(30.0)
    max_grasps: int | None = None
    rule_translation: float = RULE_TRANSLATION
    rule_rotation_rad: float = RULE_ROTATION_RAD
    centre: CentreConvention = CentreConvention.CLOSING_CENTRE
    ap_top_k: int = AP_TOP_K
    ap_max_per_object: int | None = AP_MAX_PER_OBJECT
    ap_frictions: tuple[float, ...] = GRASPNET_FRICTION_GRID
    box_model: GripperBoxModel = GRASPNET_BOX_MODEL
    collision_source: CollisionSource = CollisionSource.AUTO
    collision_spacing: float = 0.002
    min_collision_points: int = 1
    quality: GraspQualityConfig = dataclasses.field(default_factory=GraspQualityConfig)

    def __post_init__(self) -> None:
        _check_percents(self.percents)
        if self.max_grasps is not None and not (
            isinstance(self.max_grasps, (int, np.integer)) and self.max_grasps >= 1
        ):
            raise InvalidParameterError(
                f"GraspEvalConfig.max_grasps must be an integer >= 1 or None, got "
                f"{self.max_grasps!r}"
            )
        if not (math.isfinite(self.rule_translation) and self.rule_translation >= 0):
            raise InvalidParameterError(
                f"GraspEvalConfig.rule_translation must be a length >= 0 [m], got "
                f"{self.rule_translation}"
            )
        if not (0 <= self.rule_rotation_rad <= math.pi):
            raise InvalidParameterError(
                f"GraspEvalConfig.rule_rotation_rad must lie in [0, pi], got "
                f"{self.rule_rotation_rad}"
            )
        if not (isinstance(self.ap_top_k, (int, np.integer)) and self.ap_top_k >= 1):
            raise InvalidParameterError(
                f"GraspEvalConfig.ap_top_k must be an integer >= 1, got {self.ap_top_k!r}"
            )
        cap = self.ap_max_per_object
        if cap is not None and not (isinstance(cap, (int, np.integer)) and cap >= 1):
            raise InvalidParameterError(
                f"GraspEvalConfig.ap_max_per_object must be an integer >= 1 or None, got {cap!r}"
            )
        mus = tuple(float(m) for m in self.ap_frictions)
        if (
            not mus
            or any(not (math.isfinite(m) and m > 0) for m in mus)
            or list(mus) != sorted(mus)
        ):
            raise InvalidParameterError(
                f"GraspEvalConfig.ap_frictions must be positive and ascending, got {mus}"
            )
        if not isinstance(self.centre, CentreConvention):
            raise InvalidParameterError(
                f"GraspEvalConfig.centre must be a CentreConvention "
                f"({', '.join(c.name for c in CentreConvention)}), got {self.centre!r}"
            )
        if not isinstance(self.collision_source, CollisionSource):
            raise InvalidParameterError(
                f"GraspEvalConfig.collision_source must be a CollisionSource "
                f"({', '.join(c.name for c in CollisionSource)}), got {self.collision_source!r}"
            )
        if self.min_collision_points < 1:
            raise InvalidParameterError(
                f"GraspEvalConfig.min_collision_points must be >= 1, got "
                f"{self.min_collision_points}"
            )


def _check_percents(percents: Sequence[int]) -> None:
    if not percents or any(
        not isinstance(k, (int, np.integer)) or not 1 <= k <= 100 for k in percents
    ):
        raise InvalidParameterError(f"percents must be integers in 1..100, got {tuple(percents)}")


# --------------------------------------------------------------------------- ranking metrics


def top_count(n: int, percent: int) -> int:
    """m(k) = ceil(k * n / 100): how many of n ranked grasps are "the top k%"."""
    _check_percents([percent])
    return (int(percent) * int(n) + 99) // 100


def score_order(scores: np.ndarray) -> np.ndarray:
    """Indices sorting ``scores`` descending (stable: ties keep their order)."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


def success_at_k(
    success: np.ndarray, scores: np.ndarray, percents: Sequence[int] = SUCCESS_PERCENTS
) -> dict[int, float]:
    """Share of the top k% grasps (by descending score) that succeeded, per k.

    Args:
      success: (N,) bool outcome per grasp.
      scores: (N,) scores, higher is better.
    Returns:
      {k: mean(success[order][:ceil(k N / 100)])}; NaN for every k when N = 0.
    """
    ok = np.asarray(success)
    s = np.asarray(scores, dtype=np.float64)
    if ok.ndim != 1 or s.shape != ok.shape:
        raise InvalidParameterError(
            f"success and scores must both have shape (N,), got {ok.shape} and {s.shape}"
        )
    if ok.dtype != bool:
        raise InvalidParameterError(f"success must be a bool array, got dtype {ok.dtype}")
    _check_percents(percents)
    ranked = ok[score_order(s)]
    return {
        int(k): float(ranked[: top_count(len(s), k)].mean()) if len(s) else math.nan
        for k in percents
    }


def ranked_success_at_k(
    ranked_success: np.ndarray, percents: Sequence[int] = SUCCESS_PERCENTS
) -> dict[int, float]:
    """``success_at_k`` for outcomes already sorted best first."""
    r = np.asarray(ranked_success, dtype=bool)
    return success_at_k(r, -np.arange(len(r), dtype=np.float64), percents)


# --------------------------------------------------------------------------- the rule


@dataclasses.dataclass(frozen=True)
class RuleMatch:
    """Outcome of GPNet's rule for P predictions (in their given order) against L labels.

    Attributes:
      prediction_matched: (P,) bool, the prediction matches at least one label.
      first_match: (L,) int, the smallest prediction index matching each label, P if none
        (with predictions sorted best first this is the label's first covering rank).
    """

    prediction_matched: np.ndarray
    first_match: np.ndarray


def rule_match(
    predictions: GraspSet,
    labels: GraspSet,
    translation_threshold: float = RULE_TRANSLATION,
    rotation_threshold_rad: float = RULE_ROTATION_RAD,
    centre: CentreConvention = CentreConvention.CLOSING_CENTRE,
    block: int = 256,
) -> RuleMatch:
    """GPNet's matching of predictions to labels (see the module docstring; inclusive bounds).

    Centres go into a k-d tree of the labels, so the cost is about the number of centre-close
    pairs, not P x L.
    """
    if predictions.frame != labels.frame:
        raise FrameMismatchError(
            f"predictions are in frame {predictions.frame!r} but the labels in "
            f"{labels.frame!r}; transform one into the other's frame first"
        )
    if not (math.isfinite(translation_threshold) and translation_threshold >= 0):
        raise InvalidParameterError(
            f"translation_threshold must be a length >= 0 [m], got {translation_threshold}"
        )
    if not 0 <= rotation_threshold_rad <= math.pi:
        raise InvalidParameterError(
            f"rotation_threshold_rad must lie in [0, pi], got {rotation_threshold_rad}"
        )
    p, n_lab = len(predictions), len(labels)
    matched = np.zeros(p, dtype=bool)
    first = np.full(n_lab, p, dtype=np.int64)
    if p == 0 or n_lab == 0:
        return RuleMatch(matched, first)
    cp = grasp_centres(predictions, centre)
    cl = grasp_centres(labels, centre)
    tree = cKDTree(cl)
    # Inclusive thresholds; a hair of slack so an exact 30 degrees survives round-off.
    for s in range(0, p, block):
        near = tree.query_ball_point(cp[s : s + block], r=translation_threshold)
        counts = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(near))
        if counts.sum() == 0:
            continue
        pi = np.repeat(np.arange(s, s + len(near)), counts)
        li = np.concatenate([np.asarray(x, dtype=np.int64) for x in near if len(x)])
        ang = symmetric_rotation_distance(predictions.rotations[pi], labels.rotations[li])
        ok = ang <= rotation_threshold_rad + 1e-12
        matched[pi[ok]] = True
        np.minimum.at(first, li[ok], pi[ok])
    return RuleMatch(matched, first)


# --------------------------------------------------------------------------- contacts, AP


def assign_grasps_to_objects(
    grasps: GraspSet, objects: Sequence[SceneObject]
) -> tuple[np.ndarray, list[GraspContacts]]:
    """Which object each grasp's jaws close on, and the per-object contacts.

    A grasp is assigned to object j when its jaws (closed along the line through
    t + depth * x) find contacts on object j alone and those contacts are also the first
    surfaces they meet in the whole scene (within ``CONTACT_MATCH_TOLERANCE``).

    Returns:
      (N,) int index into ``objects``, ``NO_OBJECT`` (-1) where the jaws close on nothing,
      on two objects, or start inside one; and per object its ``GraspContacts`` for all N.
    """
    n = len(grasps)
    owner = np.full(n, NO_OBJECT, dtype=np.int64)
    if n == 0 or not objects:
        return owner, []
    meshes = [o.mesh_in_scene() for o in objects]
    scene = find_contacts(grasps, MeshQuery(trimesh.util.concatenate(meshes)))
    per_object = []
    for j, m in enumerate(meshes):
        c = find_contacts(grasps, MeshQuery(m))
        same = c.ok & scene.ok
        if same.any():
            d = np.linalg.norm(c.points[same] - scene.points[same], axis=2).max(axis=1)
            idx = np.flatnonzero(same)[d <= CONTACT_MATCH_TOLERANCE]
            owner[idx] = j
        per_object.append(c)
    return owner, per_object


def graspnet_scores_in_scene(
    grasps: GraspSet,
    objects: Sequence[SceneObject],
    quality: GraspQualityConfig | None = None,
    frictions: Sequence[float] = GRASPNET_FRICTION_GRID,
) -> tuple[np.ndarray, np.ndarray]:
    """graspnetAPI's score of each grasp on the object it closes on.

    Returns:
      (N,) smallest mu in ``frictions`` with force closure, ``NO_FORCE_CLOSURE`` when none
      or when the grasp closes on no single object; and (N,) the owner index
      (``assign_grasps_to_objects``).
    """
    cfg = dataclasses.replace(
        quality or GraspQualityConfig(), friction_grid=tuple(float(m) for m in frictions)
    )
    owner, contacts = assign_grasps_to_objects(grasps, objects)
    score = np.full(len(grasps), NO_FORCE_CLOSURE)
    for j, obj in enumerate(objects):
        idx = np.flatnonzero(owner == j)
        if len(idx) == 0:
            continue
        q = evaluate_grasps(
            grasps[idx],
            MeshQuery(obj.mesh_in_scene()),
            cfg,
            compute_epsilon=False,
            contacts=contacts[j].subset(idx),
        )
        score[idx] = q.min_friction
    return score, owner


def nearest_objects(
    points: np.ndarray, objects: Sequence[SceneObject], spacing: float = 0.002
) -> np.ndarray:
    """(P,) index of the object whose surface is nearest each point (graspnetAPI's grasp
    assignment), from its vertices plus area samples every ``spacing`` [m] (at most 20000)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not objects:
        return np.full(len(p), NO_OBJECT, dtype=np.int64)
    clouds, owner = [], []
    for j, obj in enumerate(objects):
        q = MeshQuery(obj.mesh_in_scene())
        count = int(min(20_000, math.ceil(q.area / spacing**2)))
        samples, _, _ = q.sample_surface(count, np.random.default_rng(j))
        cloud = np.concatenate([q.vertices, samples])
        clouds.append(cloud)
        owner.append(np.full(len(cloud), j, dtype=np.int64))
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    _, idx = cKDTree(np.concatenate(clouds)).query(p)
    return np.concatenate(owner)[idx]


def ap_candidates(
    ranked_owner: np.ndarray, top_k: int = AP_TOP_K, max_per_object: int | None = None
) -> np.ndarray:
    """Indices (into a best-first ranking) of the grasps graspnetAPI's AP ranks: at most
    ``max_per_object`` per owner, then the first ``top_k``."""
    o = np.asarray(ranked_owner, dtype=np.int64)
    keep = np.ones(len(o), dtype=bool)
    if max_per_object is not None:
        for j in np.unique(o):
            idx = np.flatnonzero(o == j)
            keep[idx[max_per_object:]] = False
    return np.flatnonzero(keep)[:top_k]


def force_closure_ap(
    ranked_graspnet_scores: np.ndarray,
    ranked_collision: np.ndarray,
    frictions: Sequence[float] = GRASPNET_FRICTION_GRID,
    top_k: int = AP_TOP_K,
) -> dict[float, float]:
    """graspnetAPI's AP_mu per friction for grasps already sorted best first.

    Args:
      ranked_graspnet_scores: (N,) smallest force-closure mu per grasp, <= 0 for none.
      ranked_collision: (N,) bool, the grasp collides with the scene.
    Returns:
      {mu: mean over k = 1..top_k of #{correct at mu in the first min(k, N)} / k}, where
      correct at mu means not colliding and 0 < score <= mu (module docstring).
    """
    s = np.asarray(ranked_graspnet_scores, dtype=np.float64)
    col = np.asarray(ranked_collision, dtype=bool)
    if s.ndim != 1 or col.shape != s.shape:
        raise InvalidParameterError(
            f"scores and collision must both have shape (N,), got {s.shape} and {col.shape}"
        )
    s, col = s[:top_k], col[:top_k]
    k = np.arange(1, top_k + 1)
    out = {}
    for mu in frictions:
        correct = (s > 0) & (s <= mu + 1e-12) & ~col
        hits = np.zeros(top_k)
        cum = np.cumsum(correct)
        hits[: len(cum)] = cum
        if len(cum) < top_k:
            hits[len(cum) :] = cum[-1] if len(cum) else 0.0
        out[float(mu)] = float(np.mean(hits / k))
    return out


# --------------------------------------------------------------------------- collisions


def scene_collisions(
    grasps: GraspSet,
    scene: EvalScene,
    config: GraspEvalConfig | None = None,
) -> tuple[np.ndarray, CollisionSource]:
    """(N,) bool collision of each grasp's gripper boxes with the scene, and what was used.

    Meshes: any object's ``MeshCollisionChecker`` or the support plane z = ``scene.plane_z``.
    Point cloud: ``check_point_cloud`` with ``config.min_collision_points``.
    """
    cfg = config or GraspEvalConfig()
    _same_frame(grasps, scene)
    source = cfg.collision_source
    if source is CollisionSource.AUTO:
        source = CollisionSource.MESHES if scene.objects else CollisionSource.POINT_CLOUD
    if source is CollisionSource.POINT_CLOUD:
        if scene.points is None:
            raise InvalidParameterError(
                "collisions against a point cloud need EvalScene.points; give the scene "
                "points or objects (meshes)"
            )
        res = check_point_cloud(
            grasps, scene.points, cfg.box_model, min_collision_points=cfg.min_collision_points
        )
        return res.collision, source
    hit = np.zeros(len(grasps), dtype=bool)
    if scene.plane_z is not None:
        hit |= support_plane_collision(grasps, cfg.box_model, scene.plane_z)
    for obj in scene.objects:
        todo = np.flatnonzero(~hit)
        if len(todo) == 0:
            break
        checker = MeshCollisionChecker(
            obj.mesh_in_scene(), spacing=cfg.collision_spacing, rng=np.random.default_rng(0)
        )
        hit[todo] |= checker.collides(grasps[todo], cfg.box_model)
    return hit, source


def _same_frame(grasps: GraspSet, scene: EvalScene) -> None:
    if grasps.frame != scene.frame:
        raise FrameMismatchError(
            f"grasps are in frame {grasps.frame!r} but the scene in {scene.frame!r}; "
            "transform the grasps first (GraspSet.transformed)"
        )


# --------------------------------------------------------------------------- the report


@dataclasses.dataclass(frozen=True)
class PerGraspResults:
    """Per-grasp outcomes of the kept grasps, best first (for pictures and debugging).

    Attributes:
      grasps: the kept grasps (after NMS and ``max_grasps``), sorted by descending score.
      input_index: (N,) index of each into the input set.
      collision: (N,) bool, or None when not computed.
      rule_matched: (N,) bool, or None without labels.
      sim_success: (N,) bool, or None without trials.
      graspnet_score: (N,) smallest force-closure mu of the grasps AP ranks, NaN for the
        others, or None without meshes.
      owner: (N,) object index the jaws close on (-1 none) for the grasps AP ranks, or None.
      ap_ranked: indices (into ``grasps``) of the grasps AP ranks, best first, or None.
    """

    grasps: GraspSet
    input_index: np.ndarray
    collision: np.ndarray | None = None
    rule_matched: np.ndarray | None = None
    sim_success: np.ndarray | None = None
    graspnet_score: np.ndarray | None = None
    owner: np.ndarray | None = None
    ap_ranked: np.ndarray | None = None


def _nan_to_none(x: float | None) -> float | None:
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else float(x)


def _pct_json(d: Mapping[int, float] | None) -> dict[str, float | None] | None:
    return None if d is None else {str(k): _nan_to_none(v) for k, v in d.items()}


@dataclasses.dataclass(frozen=True)
class GraspEvalReport:
    """Every metric of one grasp set on one scene (definitions: the module docstring).

    Share-valued fields are in [0, 1]; a metric that could not be computed is None and its
    reason is in ``unavailable`` under the metric's name ("sim", "rule", "ap", "collision").

    Attributes:
      frame: the scene frame.
      num_input: grasps given; num_kept: after NMS and ``max_grasps``.
      num_labels: ground-truth labels of the scene (0 without labels).
      centre: the centre convention of the rule.
      collision_source: what collisions were tested against, None when not computed.
      sim_success_at, rule_success_at, coverage_at, collision_rate_at: {k: share} at k%.
      collision_rate: share of all kept grasps that collide (= collision_rate_at[100]).
      ap: mean over mu of ``ap_by_friction``; ap_by_friction: {mu: AP_mu}.
      ap_top_k: K of the AP; ap_max_per_object: its per-object cap (None = none).
      unavailable: {metric: why it was not computed}.
      per_grasp: the per-grasp outcomes (not in ``to_json`` unless asked).
    """

    frame: str
    num_input: int
    num_kept: int
    num_labels: int
    centre: str
    collision_source: str | None
    sim_success_at: dict[int, float] | None
    rule_success_at: dict[int, float] | None
    coverage_at: dict[int, float] | None
    collision_rate: float | None
    collision_rate_at: dict[int, float] | None
    ap: float | None
    ap_by_friction: dict[float, float] | None
    ap_top_k: int
    ap_max_per_object: int | None
    unavailable: dict[str, str]
    per_grasp: PerGraspResults | None = dataclasses.field(default=None, repr=False)

    def ap_at(self, mu: float) -> float | None:
        """AP_mu for a friction of the grid (None when AP was not computed)."""
        if self.ap_by_friction is None:
            return None
        for m, v in self.ap_by_friction.items():
            if abs(m - mu) < 1e-9:
                return v
        raise InvalidParameterError(
            f"AP was computed at mu in {sorted(self.ap_by_friction)}, not {mu}"
        )

    def _ap_if_computed(self, mu: float) -> float | None:
        if self.ap_by_friction is None or not any(abs(m - mu) < 1e-9 for m in self.ap_by_friction):
            return None
        return self.ap_at(mu)

    @property
    def ap_04(self) -> float | None:
        """AP at mu = 0.4 (None when AP was not computed at 0.4)."""
        return self._ap_if_computed(0.4)

    @property
    def ap_08(self) -> float | None:
        """AP at mu = 0.8 (None when AP was not computed at 0.8)."""
        return self._ap_if_computed(0.8)

    def to_json(self, include_per_grasp: bool = False) -> dict[str, Any]:
        """A JSON-ready dict (NaN becomes null; percent and friction keys become strings)."""
        out: dict[str, Any] = {
            "frame": self.frame,
            "num_input": self.num_input,
            "num_kept": self.num_kept,
            "num_labels": self.num_labels,
            "centre": self.centre,
            "collision_source": self.collision_source,
            "sim_success_at": _pct_json(self.sim_success_at),
            "rule_success_at": _pct_json(self.rule_success_at),
            "coverage_at": _pct_json(self.coverage_at),
            "collision_rate": _nan_to_none(self.collision_rate),
            "collision_rate_at": _pct_json(self.collision_rate_at),
            "ap": _nan_to_none(self.ap),
            "ap_0.4": _nan_to_none(self.ap_04),
            "ap_0.8": _nan_to_none(self.ap_08),
            "ap_by_friction": None
            if self.ap_by_friction is None
            else {f"{m:g}": v for m, v in self.ap_by_friction.items()},
            "ap_top_k": self.ap_top_k,
            "ap_max_per_object": self.ap_max_per_object,
            "unavailable": dict(self.unavailable),
        }
        if include_per_grasp and self.per_grasp is not None:
            pg = self.per_grasp

            def lst(a: np.ndarray | None) -> list | None:
                return None if a is None else [_nan_to_none(float(x)) for x in a]

            out["per_grasp"] = {
                "graspnet_rows": pg.grasps.to_graspnet_array().tolist(),
                "input_index": pg.input_index.tolist(),
                "collision": lst(pg.collision),
                "rule_matched": lst(pg.rule_matched),
                "sim_success": lst(pg.sim_success),
                "graspnet_score": lst(pg.graspnet_score),
            }
        json.dumps(out)  # fail here, not in the caller, if something is not serialisable
        return out

    def summary(self) -> str:
        """A few human lines: counts, then one line per metric."""

        def pct(d: Mapping[int, float] | None, name: str) -> str:
            if d is None:
                return f"{name}: n/a ({self.unavailable.get(_KEYS[name], 'not computed')})"
            vals = ", ".join(
                f"@{k}% {'n/a' if math.isnan(v) else f'{100 * v:.1f}%'}" for k, v in d.items()
            )
            return f"{name}: {vals}"

        lines = [
            f"{self.num_kept} grasps after NMS (of {self.num_input}), {self.num_labels} labels, "
            f"frame {self.frame!r}",
            pct(self.sim_success_at, "sim success"),
            pct(self.rule_success_at, "rule success"),
            pct(self.coverage_at, "coverage"),
        ]
        if self.ap is None:
            lines.append(f"force-closure AP: n/a ({self.unavailable.get('ap', 'not computed')})")
        else:
            cap = "" if self.ap_max_per_object is None else f", <= {self.ap_max_per_object}/object"
            parts = [
                f"AP{mu:g} {100 * v:.1f}"
                for mu, v in (self.ap_by_friction or {}).items()
                if min(abs(mu - 0.4), abs(mu - 0.8)) < 1e-9
            ]
            extra = f" ({', '.join(parts)})" if parts else ""
            lines.append(f"force-closure AP (top {self.ap_top_k}{cap}): {100 * self.ap:.1f}{extra}")
        if self.collision_rate is None:
            lines.append(
                f"collision rate: n/a ({self.unavailable.get('collision', 'not computed')})"
            )
        elif math.isnan(self.collision_rate):
            lines.append("collision rate: n/a (no grasps)")
        else:
            lines.append(
                f"collision rate: {100 * self.collision_rate:.1f}% (vs {self.collision_source})"
            )
        return "\n".join(lines)


_KEYS = {"sim success": "sim", "rule success": "rule", "coverage": "rule"}


# --------------------------------------------------------------------------- composition


def _sim_outcomes(
    sim: SimSuccess, grasps: GraspSet, kept: np.ndarray, ranked: GraspSet
) -> np.ndarray:
    if callable(sim):
        out = np.asarray(sim(ranked))
        want = len(ranked)
    else:
        full = np.asarray(sim)
        if full.shape != (len(grasps),):
            raise InvalidParameterError(
                f"sim_success must be (N,) = ({len(grasps)},) bools aligned with the input "
                f"grasps, got shape {full.shape}"
            )
        out, want = full[kept], len(ranked)
    if out.shape != (want,) or out.dtype != bool:
        raise InvalidParameterError(
            f"trial outcomes must be a ({want},) bool array (one per kept grasp), got shape "
            f"{out.shape} and dtype {out.dtype}"
        )
    return out


def evaluate_grasp_set(
    grasps: GraspSet,
    scene: EvalScene,
    config: GraspEvalConfig | None = None,
    *,
    sim_success: SimSuccess | None = None,
    sim_unavailable_reason: str | None = None,
) -> GraspEvalReport:
    """All metrics of ``grasps`` on ``scene`` (definitions: the module docstring).

    Args:
      grasps: any grasp set in ``scene.frame`` (e.g. ``GraspSet.load_npy(path, "world")``).
      scene: ground truth in the same frame.
      config: evaluation parameters.
      sim_success: trial outcomes, (N,) bool aligned with ``grasps`` or a callable taking
        the kept grasps (best first) and returning their outcomes; None = no sim metrics.
      sim_unavailable_reason: why there are no trials (reported when ``sim_success`` is None).
    """
    cfg = config or GraspEvalConfig()
    _same_frame(grasps, scene)
    if cfg.apply_nms:
        kept = nms_indices(grasps, cfg.nms_translation, cfg.nms_rotation_rad)
    else:
        kept = score_order(grasps.scores)
    if cfg.max_grasps is not None:
        kept = kept[: cfg.max_grasps]
    ranked = grasps[kept]
    n = len(ranked)
    unavailable: dict[str, str] = {}
    pg: dict[str, Any] = {}

    sim_at = None
    if sim_success is not None:
        pg["sim_success"] = _sim_outcomes(sim_success, grasps, kept, ranked)
        sim_at = ranked_success_at_k(pg["sim_success"], cfg.percents)
    else:
        unavailable["sim"] = sim_unavailable_reason or "no trial outcomes were given"

    rule_at = coverage_at = None
    num_labels = 0 if scene.labels is None else len(scene.labels)
    if num_labels == 0:
        unavailable["rule"] = "the scene has no ground-truth labels"
    else:
        m = rule_match(
            ranked, scene.labels, cfg.rule_translation, cfg.rule_rotation_rad, cfg.centre
        )
        pg["rule_matched"] = m.prediction_matched
        rule_at = ranked_success_at_k(m.prediction_matched, cfg.percents)
        coverage_at = {
            int(k): float(np.mean(m.first_match < top_count(n, k))) for k in cfg.percents
        }

    collision_rate = collision_at = source = None
    collision = None
    try:
        collision, src = scene_collisions(ranked, scene, cfg)
        source = src.value
        pg["collision"] = collision
        collision_at = ranked_success_at_k(collision, cfg.percents)
        collision_rate = float(collision.mean()) if n else math.nan
    except InvalidParameterError as e:
        unavailable["collision"] = str(e)

    ap = ap_by = None
    if not scene.objects:
        unavailable["ap"] = "force closure needs object meshes; the scene has none"
    elif collision is None:
        unavailable["ap"] = "AP needs the collision test: " + unavailable["collision"]
    else:
        near = nearest_objects(ranked.translations, scene.objects)
        cand = ap_candidates(near, cfg.ap_top_k, cfg.ap_max_per_object)
        s_top, owner = graspnet_scores_in_scene(
            ranked[cand], scene.objects, cfg.quality, cfg.ap_frictions
        )
        ap_by = force_closure_ap(s_top, collision[cand], cfg.ap_frictions, cfg.ap_top_k)
        ap = float(np.mean(list(ap_by.values())))
        pg["graspnet_score"] = np.full(n, np.nan)
        pg["graspnet_score"][cand] = s_top
        pg["owner"] = np.full(n, NO_OBJECT, dtype=np.int64)
        pg["owner"][cand] = owner
        pg["ap_ranked"] = cand

    return GraspEvalReport(
        frame=scene.frame,
        num_input=len(grasps),
        num_kept=n,
        num_labels=num_labels,
        centre=cfg.centre.value,
        collision_source=source,
        sim_success_at=sim_at,
        rule_success_at=rule_at,
        coverage_at=coverage_at,
        collision_rate=collision_rate,
        collision_rate_at=collision_at,
        ap=ap,
        ap_by_friction=ap_by,
        ap_top_k=cfg.ap_top_k,
        ap_max_per_object=cfg.ap_max_per_object,
        unavailable=unavailable,
        per_grasp=PerGraspResults(ranked, kept, **pg),
    )
