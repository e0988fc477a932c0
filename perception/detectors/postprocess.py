"""Post-processing every detector shares, each step optional and on by default:

1. width clipping: widths into [0, the gripper's ``max_opening``];
2. a model-free collision check: each grasp's gripper boxes (the real gripper's fingers and
   housing, ``GripperBoxModel.from_spec``, swept back over the approach from the pre-grasp
   pose and grown by a margin) against the observed cloud; a grasp collides when at least
   ``min_collision_points`` observed points lie inside a box (more than one tolerates sensor
   noise), or, when the support plane is known, when a box reaches behind it (the plane is
   tested exactly, so its thousands of points need not be);
3. an occlusion check (camera-frame grasps with their depth image): points sampled inside
   each finger at the grasp pose are projected into the image; a sample behind the observed
   surface (deeper than the depth at its pixel by more than ``occlusion_tolerance``) lies in
   space the camera could not see, where a hidden part of an object may be (a single view
   underestimates a round object's width on its far side). Grasps with a finger that has
   more than ``max_occluded_share`` of its samples there are dropped (a single
   view sees an object's front and top; a finger placed behind it is a guess);
4. support weighting (off unless ``support_points`` > 0): a grasp with fewer than
   ``support_points`` observed points strictly between its fingers (the closing region at
   the grasp pose, ``check_point_cloud``'s ``points_in_closing_region``) has its score
   scaled by n / ``support_points``; the survivors are re-ranked. Little observed surface
   between the jaws means an edge, a corner, a thin part or a guess about hidden geometry;
   the count is in cloud points, so it goes with the cloud's voxel size;
5. grasp NMS (``perception.grasps.nms``; distances between fingertips, so grasps on one
   closing line at different depths stay apart);
6. the best ``max_grasps``.

The collision check runs on candidates in score order, in blocks, and stops once enough
collision-free grasps are in hand for NMS to keep ``max_grasps`` (so its cost follows the
output, not the proposal count).
"""

import dataclasses
import math

import numpy as np

from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.grasps.gripper_geometry import (
    GripperBoxModel,
    check_point_cloud,
    gripper_boxes,
    points_collide,
)
from perception.grasps.nms import nms_indices

#: Candidates collision-checked per block.
COLLISION_BLOCK = 256


@dataclasses.dataclass
class PostprocessConfig:
    """The shared post-processing (see the module docstring; SI units).

    Attributes:
      clip_width: clip widths to the gripper's opening.
      collision_check: drop grasps whose gripper boxes hold observed points.
      approach_distance: the boxes are swept back this far along -x (the pre-grasp) [m].
      collision_margin: every box grows by this on each side [m].
      min_collision_points: observed points inside a box that make a collision.
      occlusion_check: drop grasps whose fingers lie mostly in unseen space (needs the
        frame: camera-frame grasps).
      max_occluded_share: the largest share of a finger's samples allowed behind the
        surface.
      occlusion_tolerance: how far behind the observed depth a sample counts as hidden [m].
      support_points: observed points between the fingers for a grasp's full score; fewer
        scale it down in proportion (step 4); 0 = off.
      nms: de-duplicate with grasp NMS.
      nms_translation: NMS distance [m] (between fingertips).
      nms_rotation_deg: NMS angle [deg].
      max_grasps: keep at most this many (best first); 0 = all.
    """

    clip_width: bool = True
    collision_check: bool = True
    approach_distance: float = 0.05
    collision_margin: float = 0.002
    min_collision_points: int = 2
    occlusion_check: bool = True
    max_occluded_share: float = 0.1
    occlusion_tolerance: float = 0.005
    support_points: int = 0
    nms: bool = True
    nms_translation: float = 0.02
    nms_rotation_deg: float = 30.0
    max_grasps: int = 50

    def __post_init__(self) -> None:
        v = self.max_occluded_share
        if not (isinstance(v, (int, float)) and 0 <= v <= 1):
            raise InvalidParameterError(
                f"PostprocessConfig.max_occluded_share must be in [0, 1], got {v!r}"
            )
        v = self.occlusion_tolerance
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InvalidParameterError(
                f"PostprocessConfig.occlusion_tolerance must be a finite length >= 0 [m], got {v!r}"
            )
        for name in ("clip_width", "collision_check", "occlusion_check", "nms"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(
                    f"PostprocessConfig.{name} must be true or false, got {getattr(self, name)!r}"
                )
        for name in ("approach_distance", "collision_margin"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidParameterError(
                    f"PostprocessConfig.{name} must be a finite length >= 0 [m], got {v!r}"
                )
        v = self.nms_translation
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InvalidParameterError(
                f"PostprocessConfig.nms_translation must be a positive length [m], got {v!r}"
            )
        v = self.nms_rotation_deg
        if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= 180):
            raise InvalidParameterError(
                f"PostprocessConfig.nms_rotation_deg must be in (0, 180] degrees, got {v!r}"
            )
        for name, lo in (("min_collision_points", 1), ("max_grasps", 0), ("support_points", 0)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                raise InvalidParameterError(
                    f"PostprocessConfig.{name} must be an integer >= {lo}, got {v!r}"
                )

    def box_model(self, gripper: GripperSpec) -> GripperBoxModel:
        """The gripper's boxes the collision check uses."""
        return GripperBoxModel.from_spec(
            gripper,
            approach_clearance=self.approach_distance,
            padding=self.collision_margin,
        )


@dataclasses.dataclass(frozen=True)
class PostprocessCounts:
    """What each step did: grasps proposed; checked (the best ones, until enough passed);
    of those rejected behind the support plane, for fingers in unseen space, for observed
    points inside a box; passed; left after NMS; returned."""

    proposed: int
    checked: int
    rejected_plane: int
    rejected_occluded: int
    rejected_points: int
    passed: int
    after_nms: int
    returned: int


#: Samples per finger box of the occlusion check along the grasp's x, y and z.
FINGER_SAMPLES = (6, 3, 3)


def occluded_share(
    grasps: GraspSet,
    depth: np.ndarray,
    K: np.ndarray,
    model: GripperBoxModel,
    tolerance: float = 0.005,
) -> np.ndarray:
    """(N,) for each grasp, the larger over its two fingers of the share of the finger's
    samples (a ``FINGER_SAMPLES`` grid inside the finger box at the grasp pose, camera frame)
    that lie more than ``tolerance`` [m] behind the observed depth at their pixel. Samples
    outside the image, at an invalid pixel or in front of the camera plane count as seen."""
    n = len(grasps)
    if n == 0:
        return np.zeros(0)
    boxes, _ = model.with_approach_clearance(0.0).local_boxes(grasps)
    fingers = boxes[:, :2]  # (N, 2, 2, 3) lower, upper
    axes = [(np.arange(k) + 0.5) / k for k in FINGER_SAMPLES]
    u = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)  # (S, 3)
    lo, hi = fingers[:, :, 0], fingers[:, :, 1]  # (N, 2, 3)
    p_G = lo[:, :, None] + u[None, None] * (hi - lo)[:, :, None]  # (N, 2, S, 3)
    p_G = p_G.reshape(n, -1, 3)
    p_C = np.einsum("nij,nsj->nsi", grasps.rotations, p_G) + grasps.translations[:, None]
    z = p_C[..., 2]
    h, w = depth.shape
    front = z > 1e-6
    zs = np.where(front, z, 1.0)
    col = np.rint(K[0, 0] * p_C[..., 0] / zs + K[0, 2]).astype(np.int64)
    row = np.rint(K[1, 1] * p_C[..., 1] / zs + K[1, 2]).astype(np.int64)
    inside = front & (row >= 0) & (row < h) & (col >= 0) & (col < w)
    d = np.zeros_like(z)
    d[inside] = depth[row[inside], col[inside]]
    hidden = inside & np.isfinite(d) & (d > 0) & (z > d + tolerance)
    return hidden.reshape(n, 2, -1).mean(axis=2).max(axis=1)


def plane_collision(
    grasps: GraspSet, model: GripperBoxModel, plane: np.ndarray | None
) -> np.ndarray:
    """(N,) bool: a finger or palm box reaches behind ``plane`` [a, b, c, d] (unit normal
    towards the free side) in the grasps' frame; exact for boxes (a corner behind it)."""
    if plane is None or len(grasps) == 0:
        return np.zeros(len(grasps), dtype=bool)
    corners = gripper_boxes(grasps, model).corners()  # (N, 3, 8, 3)
    return (corners @ plane[:3] + plane[3] < 0.0).any(axis=(1, 2))


def rejections(
    grasps: GraspSet,
    obstacle_points: np.ndarray,
    model: GripperBoxModel,
    config: PostprocessConfig,
    plane: np.ndarray | None = None,
    frame: RgbdFrame | None = None,
) -> tuple[np.ndarray, dict[str, int]]:
    """(N,) bool, True for each grasp the checks of steps 2 and 3 reject (the plane, the
    occlusion when ``frame`` is given and ``config.occlusion_check``, the observed points),
    and how many each check rejected (``plane``, ``occluded``, ``points``). The cheap
    tests run first; a grasp rejected by one is not tested by the next."""
    out = np.zeros(len(grasps), dtype=bool)
    why = {"plane": 0, "occluded": 0, "points": 0}
    if len(grasps) == 0:
        return out, why
    if config.collision_check:
        out |= plane_collision(grasps, model, plane)
        why["plane"] = int(out.sum())
    if config.occlusion_check and frame is not None:
        todo = np.flatnonzero(~out)
        tol = config.occlusion_tolerance
        hidden = occluded_share(grasps[todo], frame.depth, frame.K, model, tol)
        bad = hidden > config.max_occluded_share
        out[todo[bad]] = True
        why["occluded"] = int(np.count_nonzero(bad))
    if config.collision_check:
        todo = np.flatnonzero(~out)
        pts = np.asarray(obstacle_points, dtype=np.float64).reshape(-1, 3)
        hit = points_collide(grasps[todo], pts, model, config.min_collision_points)
        out[todo[hit]] = True
        why["points"] = int(np.count_nonzero(hit))
    return out, why


def postprocess(
    grasps: GraspSet,
    obstacle_points: np.ndarray,
    gripper: GripperSpec,
    config: PostprocessConfig | None = None,
    box_model: GripperBoxModel | None = None,
    plane: np.ndarray | None = None,
    frame: RgbdFrame | None = None,
) -> tuple[GraspSet, PostprocessCounts]:
    """The grasps that pass (best first) and the counts per step.

    Args:
      grasps: proposals in frame F (any order).
      obstacle_points: (P, 3) the observed cloud in F [m] the gripper must not touch: all
        of it, or all but the support plane's points when ``plane`` is given.
      gripper: the gripper the grasps are for.
      box_model: the collision boxes; None = ``config.box_model(gripper)``.
      plane: (4,) the support plane [a, b, c, d] in F (unit normal towards the free side):
        boxes reaching behind it collide (tested exactly, not through its points).
    """
    cfg = config or PostprocessConfig()
    n0 = len(grasps)
    if cfg.clip_width and n0:
        grasps = dataclasses.replace(
            grasps, widths=np.clip(grasps.widths, 0.0, gripper.max_opening)
        )
    grasps = grasps.sorted_by_score()
    model = box_model or cfg.box_model(gripper)
    keep_goal = cfg.max_grasps if cfg.max_grasps > 0 else n0
    checked = 0
    rejected = {"plane": 0, "occluded": 0, "points": 0}
    occlusion = cfg.occlusion_check and frame is not None
    if (cfg.collision_check or occlusion) and n0:
        pts = np.asarray(obstacle_points, dtype=np.float64).reshape(-1, 3)
        plane = None if plane is None else np.asarray(plane, dtype=np.float64)
        free_idx: list[np.ndarray] = []
        for s in range(0, n0, COLLISION_BLOCK):
            block = grasps[s : s + COLLISION_BLOCK]
            out, why = rejections(block, pts, model, cfg, plane, frame if occlusion else None)
            for k in rejected:
                rejected[k] += why[k]
            free_idx.append(np.flatnonzero(~out) + s)
            checked = min(n0, s + COLLISION_BLOCK)
            free = grasps[np.concatenate(free_idx)]
            if cfg.max_grasps and len(_nms(free, model, cfg)) >= keep_goal:
                break
        grasps = grasps[np.concatenate(free_idx)] if free_idx else grasps[:0]
    n_passed = len(grasps)
    if cfg.support_points and len(grasps):
        grasps = support_weighted(grasps, obstacle_points, model, cfg.support_points)
    if cfg.nms and len(grasps):
        grasps = grasps[_nms(grasps, model, cfg)]
    n_nms = len(grasps)
    if cfg.max_grasps:
        grasps = grasps[: cfg.max_grasps]
    counts = PostprocessCounts(
        n0,
        checked,
        rejected["plane"],
        rejected["occluded"],
        rejected["points"],
        n_passed,
        n_nms,
        len(grasps),
    )
    return grasps, counts


def support_weighted(
    grasps: GraspSet, points: np.ndarray, model: GripperBoxModel, support_points: int
) -> GraspSet:
    """``grasps`` (frame F) with each score scaled by min(1, n / ``support_points``), n the
    observed ``points`` (P, 3) in F strictly between its fingers, best first (step 4)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = check_point_cloud(grasps, pts, model).points_in_closing_region
    weight = np.minimum(1.0, n / float(support_points))
    return grasps.with_scores(grasps.scores * weight).sorted_by_score()


def _nms(grasps: GraspSet, model: GripperBoxModel, cfg: PostprocessConfig) -> np.ndarray:
    if not cfg.nms:
        return np.arange(len(grasps))
    return nms_indices(
        grasps,
        cfg.nms_translation,
        math.radians(cfg.nms_rotation_deg),
        points=model.tip_points(grasps),
    )
