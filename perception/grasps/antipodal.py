"""Antipodal grasp labels on a mesh (the GPNet paper's appendix protocol).

1. Sample contacts c1 on the surface, area-weighted.
2. Sample a direction d uniformly (in solid angle) inside the friction cone of half-angle
   atan(mu) about c1's inward normal, and cast a ray from c1 along d; its exit point is c2.
   Contacts lower than ``level_pairs_below`` over the support also try the level direction
   in their cone.
3. Keep the pair when d also lies in the friction cone at c2 (angle between d and c2's
   outward normal <= atan(mu)) and the opening |c2 - c1| + ``width_margin`` fits the
   gripper's ``max_opening``.
4. Closing axis y = d, closing-line centre (c1 + c2) / 2; the approach x takes
   ``num_rotations`` evenly spaced angles about y (random phase per pair), one grasp per
   angle and per depth in ``depths``, with grasp point t = (c1 + c2) / 2 - depth * x (the
   graspnetAPI convention: the jaws close along the line through t + depth * x). With
   ``fit_depths_to_support`` each depth the support plane z = ``plane_z`` does not allow
   (a box would reach below it) is replaced by the deepest one that does, down to
   ``min_depth``: the box corners' heights are affine in the depth, so that depth is exact
   per pair and approach; depths that become equal count once. The approach angles then
   start, instead of at a random phase, at the one pointing most nearly straight down onto
   the support (-z projected perpendicular to the closing axis). Low objects then get
   grasps whose fingertips stay above the support.
5. Drop grasps whose jaws, closed from the opening, do not meet the sampled pair (something
   else is in the way), whose fingers or palm collide with the object
   (``MeshCollisionChecker``) or, optionally, reach below the support plane z = ``plane_z``
   of the mesh's resting frame. The boxes are ``box_model``'s: graspnetAPI's by default;
   ``AntipodalSamplerConfig.for_gripper`` uses the real gripper's fingers and housing swept
   over the approach from the pre-grasp pose, so the labels can be executed by it.
6. Force closure in closed form (``grasp_quality.pair_required_friction``: the friction the
   contact pair needs, below ``quality.friction``), optionally dropping the others; then the
   caller's ``scene_filter`` if given (e.g. the rest of a scene); grasp
   NMS keeps, of near-duplicates, the one needing the least friction (distances between
   grasp points t, or between fingertips where the box model's depth moves them); then the
   survivors are scored by the Ferrari-Canny epsilon of their jaw contacts at ``quality.friction``
   (``grasp_quality.evaluate_grasps``, one Qhull each, so only for grasps that passed every
   filter) and returned best epsilon first.

Everything is in the mesh's frame and SI units. Randomness comes only from the
``numpy.random.Generator`` passed in, so a seed fixes the output.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import trimesh

from perception.errors import InvalidParameterError
from perception.grasps.grasp_set import UNKNOWN_OBJECT_ID, GraspSet
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import (
    GRASPNET_BOX_MODEL,
    GripperBoxModel,
    MeshCollisionChecker,
    gripper_boxes,
    support_plane_collision,
)
from perception.grasps.mesh_query import MeshQuery, as_query
from perception.grasps.nms import nms_indices
from perception.grasps.quality import (
    GraspQualityConfig,
    QualityReason,
    evaluate_grasps,
    find_contacts,
    pair_required_friction,
)


@dataclasses.dataclass(frozen=True)
class AntipodalSamplerConfig:
    """Parameters of antipodal label sampling (SI units).

    Attributes:
      friction: mu of the antipodal condition (cone half-angle atan(mu)).
      num_contact_samples: first contacts c1 drawn per call.
      num_rotations: approach angles sampled about each contact axis.
      depths: grasp depths [m], one grasp per depth for every pair and angle.
      width_margin: opening added to the contact distance [m]; the opening must fit
        ``GripperSpec.max_opening``.
      height: finger height stored in the grasps [m].
      box_model: gripper boxes for collision checks (graspnetAPI's by default; see
        ``for_gripper`` for the real gripper and its approach sweep).
      check_support_plane: drop grasps reaching below z = plane_z.
      plane_z: height of the support plane in the mesh frame [m].
      collision_spacing: surface sample spacing of the mesh collision check [m].
      quality: analytic quality parameters; None = ``GraspQualityConfig(friction=friction)``.
      require_force_closure: drop grasps that are not force closure at ``quality.friction``.
      nms_translation: NMS distance threshold [m] for de-duplication.
      nms_rotation_rad: NMS angle threshold [rad].
      contact_tolerance: how far the closing contacts may be from the sampled pair [m].
      fit_depths_to_support: clip each grasp's depth so its boxes clear z = plane_z (see the
        module docstring); the boxes' ``padding`` is the clearance.
      min_depth: the shallowest fitted depth [m]; pairs and approaches that need less are
        dropped.
      level_pairs_below: each first contact less than this above z = plane_z [m] also
        gets a level closing direction (its inward normal without the z part, when that is
        inside its friction cone): a tilted closing axis lowers one finger's outer edge by
        about (w / 2 + finger width) sin(tilt), so low objects need level ones; 0 = none.
    """

    friction: float = 0.5
    num_contact_samples: int = 400
    num_rotations: int = 8
    depths: tuple[float, ...] = (0.02,)
    width_margin: float = 0.01
    height: float = 0.02
    box_model: GripperBoxModel = GRASPNET_BOX_MODEL
    check_support_plane: bool = True
    plane_z: float = 0.0
    collision_spacing: float = 0.002
    quality: GraspQualityConfig | None = None
    require_force_closure: bool = True
    nms_translation: float = 0.005
    nms_rotation_rad: float = math.radians(15.0)
    contact_tolerance: float = 1e-5
    fit_depths_to_support: bool = False
    min_depth: float = 0.0
    level_pairs_below: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise InvalidParameterError(
                f"AntipodalSamplerConfig.friction must be > 0, got {self.friction}"
            )
        for name in ("num_contact_samples", "num_rotations"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise InvalidParameterError(
                    f"AntipodalSamplerConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if not self.depths or any(not (math.isfinite(d) and d >= 0) for d in self.depths):
            raise InvalidParameterError(
                f"AntipodalSamplerConfig.depths must be non-empty lengths >= 0 [m], got "
                f"{self.depths}"
            )
        for name in (
            "width_margin",
            "height",
            "contact_tolerance",
            "min_depth",
            "level_pairs_below",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InvalidParameterError(
                    f"AntipodalSamplerConfig.{name} must be a length >= 0 [m], got {v}"
                )

        if not isinstance(self.box_model, GripperBoxModel):
            raise InvalidParameterError(
                "AntipodalSamplerConfig.box_model must be a GripperBoxModel (e.g. "
                "GripperBoxModel.graspnet() or GripperBoxModel.from_spec(spec)), got "
                f"{type(self.box_model).__name__}"
            )

    @classmethod
    def for_gripper(
        cls, spec: GripperSpec, approach_clearance: float = 0.0, **overrides: object
    ) -> AntipodalSamplerConfig:
        """Labels the gripper ``spec`` can execute: the collision filters use its fingers and
        housing (``GripperBoxModel.from_spec``) swept over a straight approach from
        ``approach_clearance`` [m] back along -x (the trial's
        ``TrialProtocol.approach_distance``); ``overrides`` set the other fields.
        """
        if "box_model" in overrides:
            raise InvalidParameterError(
                "AntipodalSamplerConfig.for_gripper sets box_model from the spec; pass "
                "AntipodalSamplerConfig(box_model=...) for another model"
            )
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise InvalidParameterError(
                f"AntipodalSamplerConfig has no field {', '.join(unknown)}; valid: "
                f"{', '.join(sorted(names - {'box_model'}))}"
            )
        model = GripperBoxModel.from_spec(spec, approach_clearance=approach_clearance)
        return cls(box_model=model, **overrides)  # type: ignore[arg-type]

    def quality_config(self) -> GraspQualityConfig:
        """The quality parameters in effect."""
        return self.quality if self.quality is not None else GraspQualityConfig(self.friction)


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (b1, b2) with (b1, b2, axis) right-handed; axis is (K, 3) unit."""
    helper = np.eye(3)[np.argmin(np.abs(axis), axis=1)]
    b1 = np.cross(axis, helper)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    return b1, np.cross(axis, b1)


def _add_level_directions(
    c1: np.ndarray,
    inward: np.ndarray,
    d: np.ndarray,
    cfg: AntipodalSamplerConfig,
    cos_cone: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contacts, normals and directions, plus for each contact less than
    ``cfg.level_pairs_below`` above z = ``cfg.plane_z`` a level direction (its inward normal
    with the z part removed) when that lies in its friction cone."""
    low = np.flatnonzero(c1[:, 2] - cfg.plane_z < cfg.level_pairs_below)
    level = inward[low].copy()
    level[:, 2] = 0.0
    norm = np.linalg.norm(level, axis=1)
    ok = norm > 1e-9
    level[ok] /= norm[ok, None]
    ok &= np.einsum("kj,kj->k", level, inward[low]) >= cos_cone
    low = low[ok]
    return (
        np.concatenate([c1, c1[low]]),
        np.concatenate([inward, inward[low]]),
        np.concatenate([d, level[ok]]),
    )


def fit_depths_to_plane(
    rotations: np.ndarray,
    centres: np.ndarray,
    widths: np.ndarray,
    height: float,
    depths: np.ndarray,
    model: GripperBoxModel,
    plane_z: float,
    min_depth: float = 0.0,
    tolerance: float = 1e-6,
) -> np.ndarray:
    """(M, D) depths [m] for M grasp frames on closing lines through ``centres`` (M, 3), each
    of ``depths`` (D,) clipped to the deepest depth whose boxes clear z = ``plane_z``; NaN
    where no depth >= ``min_depth`` does, and for a repeat of an earlier depth of the row.

    A grasp of depth s has t = centre - s * x, so every box corner's height is affine in s:
    h_i(s) = a_i + b_i s. The boxes clear the plane for s in [max(-a_i / b_i, b_i > 0),
    min(a_i / -b_i, b_i < 0)]; a fitted depth is ``tolerance`` inside that bound.
    """
    m = len(rotations)
    heights = np.full(m, float(height))

    def corner_heights(s: float) -> np.ndarray:
        g = GraspSet(
            rotations=rotations,
            translations=centres - s * rotations[:, :, 0],
            widths=widths,
            heights=heights,
            depths=np.full(m, s),
            scores=np.zeros(m),
            object_ids=np.full(m, UNKNOWN_OBJECT_ID, dtype=np.int64),
            frame="mesh",
        )
        return gripper_boxes(g, model).corners()[..., 2].reshape(m, -1) - plane_z

    a = corner_heights(0.0)
    b = corner_heights(1.0) - a
    with np.errstate(divide="ignore", invalid="ignore"):
        upper = np.where(b < 0, a / -b, np.inf).min(axis=1)
        lower = np.where(b > 0, -a / b, -np.inf).max(axis=1)
        stuck = ((b == 0) & (a < 0)).any(axis=1)  # a corner below the plane at every depth
    upper = np.where(stuck, -np.inf, upper - tolerance)
    lower = np.maximum(lower + tolerance, min_depth)
    D = np.minimum(depths[None, :], upper[:, None])
    D = np.where((D >= lower[:, None]) & np.isfinite(D), D, np.nan)
    for j in range(1, D.shape[1]):  # a depth clipped onto an earlier one is the same grasp
        D[np.any(D[:, :j] == D[:, j : j + 1], axis=1), j] = np.nan
    return D


def sample_antipodal_grasps(
    mesh: trimesh.Trimesh | MeshQuery,
    gripper: GripperSpec,
    rng: np.random.Generator,
    config: AntipodalSamplerConfig | None = None,
    *,
    frame: str = "object",
    object_id: int = UNKNOWN_OBJECT_ID,
    scene_filter: Callable[[GraspSet], np.ndarray] | None = None,
) -> GraspSet:
    """Sample, filter and score antipodal grasp labels on a mesh (see the module docstring).

    Args:
      mesh: a closed triangle mesh in its resting frame (support plane z = plane_z) [m].
      gripper: supplies ``max_opening``.
      rng: the only source of randomness.
      config: sampling parameters.
      frame: name stored in the result (the mesh's frame).
      object_id: id stored with every grasp.
      scene_filter: the caller's own test of the force-closure candidates (mesh frame):
        returns an (N,) bool keep mask. It runs before NMS and the epsilon hulls, so a scene
        check (table, other objects) neither wastes hulls nor lets NMS suppress a grasp in
        favour of one the scene then rejects.
    Returns:
      A ``GraspSet`` in the mesh frame, best Ferrari-Canny epsilon first.
    """
    cfg = AntipodalSamplerConfig() if config is None else config
    qcfg = cfg.quality_config()
    q = as_query(mesh)
    cos_cone = 1.0 / math.sqrt(1.0 + cfg.friction**2)  # cos(atan(mu))

    # 1-2: first contacts and directions inside their friction cones.
    m = int(cfg.num_contact_samples)
    c1, _, n1 = q.sample_surface(m, rng)
    inward = -n1
    cos_a = rng.uniform(cos_cone, 1.0, m)
    phi = rng.uniform(0.0, 2.0 * np.pi, m)
    b1, b2 = _perpendicular_basis(inward)
    sin_a = np.sqrt(np.maximum(0.0, 1.0 - cos_a**2))
    d = (
        cos_a[:, None] * inward
        + (sin_a * np.cos(phi))[:, None] * b1
        + (sin_a * np.sin(phi))[:, None] * b2
    )
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if cfg.level_pairs_below > 0:
        c1, inward, d = _add_level_directions(c1, inward, d, cfg, cos_cone)
    hits = q.first_hits(c1, d, min_distance=1e-7)

    # 3: antipodal at both contacts, exiting through c2, opening fits.
    dist = hits.distance
    out_dot = np.einsum("kj,kj->k", np.where(hits.hit[:, None], hits.normals, 0.0), d)
    in_dot = np.einsum("kj,kj->k", d, inward)
    opening = dist + cfg.width_margin
    keep = (
        hits.hit
        & (out_dot >= cos_cone)
        & (in_dot >= cos_cone)
        & (dist > 1e-4)
        & (opening <= gripper.max_opening)
    )
    c1, c2, d, opening = c1[keep], hits.points[keep], d[keep], opening[keep]
    k = len(c1)
    rot_phase = rng.uniform(0.0, 2.0 * np.pi / cfg.num_rotations, k)
    if k == 0:
        return GraspSet.empty(frame)

    # 4: grasp frames, num_rotations approaches about each axis, every depth.
    nr, nd = int(cfg.num_rotations), len(cfg.depths)
    e1, e2 = _perpendicular_basis(d)
    if cfg.fit_depths_to_support:
        # One approach per pair points as straight down onto the support as the closing
        # axis allows (-z projected off d): the one a low pair can be grasped with.
        rot_phase = np.mod(np.arctan2(-e2[:, 2], -e1[:, 2]), 2.0 * np.pi / nr)
    theta = rot_phase[:, None] + 2.0 * np.pi * np.arange(nr)[None] / nr  # (k, nr)
    x = np.cos(theta)[..., None] * e1[:, None] + np.sin(theta)[..., None] * e2[:, None]
    y = np.broadcast_to(d[:, None], x.shape)
    R = np.stack([x, y, np.cross(x, y)], axis=-1).reshape(-1, 3, 3)  # (k * nr, 3, 3)
    if cfg.fit_depths_to_support:
        frame_pair = np.repeat(np.arange(k), nr)
        D = fit_depths_to_plane(
            R,
            (0.5 * (c1 + c2))[frame_pair],
            opening[frame_pair],
            cfg.height,
            np.asarray(cfg.depths, dtype=np.float64),
            cfg.box_model,
            cfg.plane_z,
            cfg.min_depth,
        )
        cell = np.flatnonzero(np.isfinite(D).ravel())  # (frame, depth) cells kept
        pair = frame_pair[cell // nd]
        rotations = R[cell // nd]
        depths = D.ravel()[cell]
    else:
        pair = np.repeat(np.arange(k), nr * nd)
        rotations = np.repeat(R, nd, axis=0)
        depths = np.tile(np.asarray(cfg.depths, dtype=np.float64), k * nr)
    total = len(pair)
    if total == 0:
        return GraspSet.empty(frame)
    grasps = GraspSet(
        rotations=rotations,
        translations=(0.5 * (c1 + c2))[pair] - depths[:, None] * rotations[:, :, 0],
        widths=opening[pair],
        heights=np.full(total, cfg.height),
        depths=depths,
        scores=np.zeros(total),
        object_ids=np.full(total, object_id, dtype=np.int64),
        frame=frame,
    )

    # 5: cheap filters first: the support plane, then the jaws must close on the sampled
    # pair (contacts only; no hulls yet), then collisions with the object.
    ok = np.ones(len(grasps), dtype=bool)
    if cfg.check_support_plane:
        ok &= ~support_plane_collision(grasps, cfg.box_model, cfg.plane_z)
    grasps, pair = grasps[ok], pair[ok]
    contacts = find_contacts(grasps, q)
    on_pair = np.all(
        np.linalg.norm(contacts.points - np.stack([c1[pair], c2[pair]], axis=1), axis=2)
        <= cfg.contact_tolerance,
        axis=1,
    )
    ok = contacts.ok & on_pair
    grasps, pair = grasps[ok], pair[ok]
    contacts = contacts.subset(ok)
    checker = MeshCollisionChecker(q, spacing=cfg.collision_spacing, rng=rng)
    free = ~checker.collides(grasps, cfg.box_model)
    grasps = grasps[free]
    contacts = contacts.subset(free)

    # 6: closed-form force closure, de-duplication keeping the grasp that needs the least
    # friction, then epsilon (the expensive hull) of the survivors only.
    # (The contacts all passed the on-pair test above, so each grasp has both.)
    required = pair_required_friction(
        contacts.points,
        contacts.normals,
        num_cone_edges=qcfg.num_cone_edges,
        tangent_reference=grasps.approaches,
    )
    if cfg.require_force_closure:
        fc = required < qcfg.friction  # evaluate_grasps' closed-form test
        grasps, contacts, required = grasps[fc], contacts.subset(fc), required[fc]
    if scene_filter is not None:
        keep_mask = np.asarray(scene_filter(grasps))
        if keep_mask.shape != (len(grasps),) or keep_mask.dtype != bool:
            raise InvalidParameterError(
                f"scene_filter must return a ({len(grasps)},) bool mask, got "
                f"{keep_mask.shape} {keep_mask.dtype}"
            )
        grasps, contacts = grasps[keep_mask], contacts.subset(keep_mask)
        required = required[keep_mask]
    if len(grasps) == 0:
        return GraspSet.empty(frame)
    # Where the depth moves the fingers, near-duplicates are near in finger placement.
    tips = cfg.box_model.tip_points(grasps) if cfg.box_model.depth_sets_tips else None
    keep = nms_indices(
        grasps.with_scores(-required), cfg.nms_translation, cfg.nms_rotation_rad, points=tips
    )
    grasps, contacts = grasps[keep], contacts.subset(keep)
    quality = evaluate_grasps(grasps, q, qcfg, contacts=contacts)
    ok = np.ones(len(grasps), dtype=bool)
    if cfg.require_force_closure:
        ok = quality.reason == QualityReason.OK  # drops hull/closed-form round-off cases
    grasps = grasps[ok].with_scores(quality.epsilon[ok])
    return grasps[np.argsort(-grasps.scores, kind="stable")]
