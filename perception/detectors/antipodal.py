"""``antipodal``: the analytic baseline. Grasps from the observed (partial, noisy) cloud and
its normals alone: no mesh, no learning. The floor every learned detector must beat and the
fallback when no checkpoint is present.

Per detection (camera frame C, metres):

1. The frame's cloud (``perception.cloud.prepare_cloud``): foreground points with normals
   towards the camera and clusters, plus the collision cloud (table included).
2. Seeds: ``num_seeds`` foreground points drawn uniformly (not noise points of the
   clustering); inside ``mask`` only, or within ``center_radius`` of the given centres.
3. Hands per seed s with normal n: approach x = -n (onto the surface) and x = the camera ray
   through s, each with ``num_rotations`` closing axes y perpendicular to x over [0, pi).
4. For each hand and fingertip reach r in ``tip_depths``: the seed's cluster points in the
   finger slab |z| < pad_width / 2 within the opening |y| < max_opening / 2 give the first
   surface along the approach x_first; the fingertips go to x_first + r. The cluster's
   points in the slab between x_first and the fingertips must fit between the fingers:
   their extent along y plus ``width_margin`` is the width (at most the opening). The jaws
   first touch the extent's two end points; the closing line runs between them (at the
   mean of their x, kept on the pads: between ``MIN_CONTACT_DEPTH`` and the pad length
   from the tips), its centre the middle of the extent, and the grasp depth is the tips'
   distance past it (the station's convention: ``perception.grasps.gripper_geometry``).
5. Score in [0, 1]: the antipodality of the contacts seen, the mean over both jaws of the
   best alignment of a contact normal (points within ``contact_band`` of the extent's ends,
   on the pads) with the jaw's outward axis: 1 for a contact square to the jaw, 0 at the
   friction cone's edge and outside it (a jaw closing on a sloped surface pushes the object
   out of the grasp); a jaw whose side is not seen from this view counts
   ``unseen_side_score``; a jaw touching at its very tip (within ``contact_band``: the
   object widens past the fingers) scales the score by ``TIP_CONTACT_FACTOR``. Times a
   preference for top-down approaches
   ``(1 + top_down_weight * max(0, -x . z_W)) / (1 + top_down_weight)``.
6. The shared post-processing (``perception.detectors.postprocess``): width clipping,
   the gripper's boxes swept over the approach against the whole observed cloud, NMS, top k.

A grasp set with no grasps is a valid answer (an empty or invalid frame gives one).
"""

import dataclasses
import math

import numpy as np
from scipy.spatial import cKDTree

from perception.cloud import CloudConfig, PreparedCloud, in_mask, prepare_cloud
from perception.detectors.base import (
    CAMERA_FRAME,
    StageTimer,
    StageTimings,
    check_inputs,
    empty_grasps,
)
from perception.detectors.blas import one_blas_thread
from perception.detectors.postprocess import PostprocessConfig, PostprocessCounts, postprocess
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import UNKNOWN_OBJECT_ID, GraspSet
from perception.grasps.gripper import GripperSpec, robotiq_2f85
from perception.grasps.gripper_geometry import GripperBoxModel

#: Neighbours considered per seed (nearest first).
MAX_NEIGHBOURS = 384
#: A jaw's side counts as seen when a contact normal's alignment with its outward axis
#: exceeds this (about 15 degrees of tilt from the closing-axis normal plane).
SEEN_ALIGNMENT = 0.25
#: Score factor of a hand whose jaw touches at its fingertip (the object widens past it).
TIP_CONTACT_FACTOR = 0.3
#: Smallest grasp depth [m]: the contacts at least this far in from the fingertips.
MIN_CONTACT_DEPTH = 0.004


@dataclasses.dataclass
class AntipodalDetectorConfig:
    """Parameters of the ``antipodal`` detector (see the module docstring; SI units).

    Attributes:
      cloud: point-cloud preparation.
      postprocess: the shared post-processing.
      num_seeds: seed points per detection.
      num_rotations: closing axes per approach direction.
      tip_depths: how far past the first surface the fingertips reach, tried per hand [m].
      width_margin: added to the observed extent [m] (both sides together).
      min_extent: extents below this (a lone point, an edge) are not grasps [m].
      contact_band: contact points lie within this of the extent's ends [m].
      friction: the friction coefficient the antipodal score is judged with.
      unseen_side_score: a jaw's score when its side is not in view.
      top_down_weight: preference for approaches pointing down in the world (0 = none).
      center_radius: seeds lie within this of a given centre [m].
    """

    cloud: CloudConfig = dataclasses.field(default_factory=CloudConfig)
    postprocess: PostprocessConfig = dataclasses.field(default_factory=PostprocessConfig)
    num_seeds: int = 256
    num_rotations: int = 8
    tip_depths: list[float] = dataclasses.field(default_factory=lambda: [0.02, 0.032, 0.044])
    width_margin: float = 0.016
    min_extent: float = 0.004
    contact_band: float = 0.004
    friction: float = 0.5
    unseen_side_score: float = 0.3
    top_down_weight: float = 1.0
    center_radius: float = 0.03

    def __post_init__(self) -> None:
        for name in ("num_seeds", "num_rotations"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"AntipodalDetectorConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if not self.tip_depths or not all(
            isinstance(d, (int, float)) and math.isfinite(d) and d > 0 for d in self.tip_depths
        ):
            raise InvalidParameterError(
                "AntipodalDetectorConfig.tip_depths must be positive lengths [m], got "
                f"{self.tip_depths!r}"
            )
        for name in ("width_margin", "min_extent", "contact_band", "center_radius", "friction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidParameterError(
                    f"AntipodalDetectorConfig.{name} must be a finite number >= 0, got {v!r}"
                )
        for name in ("unseen_side_score",):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise InvalidParameterError(
                    f"AntipodalDetectorConfig.{name} must be in [0, 1], got {v!r}"
                )
        v = self.top_down_weight
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InvalidParameterError(
                f"AntipodalDetectorConfig.top_down_weight must be a finite number >= 0, got {v!r}"
            )
        if not isinstance(self.cloud, CloudConfig):
            raise InvalidParameterError("AntipodalDetectorConfig.cloud must be a CloudConfig")
        if not isinstance(self.postprocess, PostprocessConfig):
            raise InvalidParameterError(
                "AntipodalDetectorConfig.postprocess must be a PostprocessConfig"
            )


def _perpendicular_basis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit (b1, b2) with (x, b1, b2) right-handed, for unit rows x (..., 3)."""
    helper = np.zeros_like(x)
    helper[..., 2] = 1.0
    near = np.abs(x[..., 2]) > 0.9
    helper[near] = np.array([1.0, 0.0, 0.0])
    b1 = np.cross(helper, x)
    b1 /= np.linalg.norm(b1, axis=-1, keepdims=True)
    return b1, np.cross(x, b1)


def hand_rotations(approaches: np.ndarray, num_rotations: int) -> np.ndarray:
    """(S, A * num_rotations, 3, 3) grasp rotations [x y z] for unit approaches (S, A, 3):
    closing axes y evenly over [0, pi) about each approach, z = x cross y."""
    s, a = approaches.shape[:2]
    x = approaches.reshape(s, a, 1, 3)
    b1, b2 = _perpendicular_basis(x)
    ang = np.arange(num_rotations) * (np.pi / num_rotations)
    y = np.cos(ang)[None, None, :, None] * b1 + np.sin(ang)[None, None, :, None] * b2
    x = np.broadcast_to(x, y.shape)
    z = np.cross(x, y)
    R = np.stack([x, y, z], axis=-1)  # columns
    return R.reshape(s, a * num_rotations, 3, 3)


class AntipodalDetector:
    """The analytic baseline detector (see the module docstring)."""

    name = "antipodal"

    def __init__(
        self,
        config: AntipodalDetectorConfig | None = None,
        gripper: GripperSpec | None = None,
        box_model: GripperBoxModel | None = None,
    ) -> None:
        """``box_model``: the collision boxes of the post-processing (None: the config's, from
        ``gripper``); the station passes its one shared model."""
        self.config = config or AntipodalDetectorConfig()
        if not isinstance(self.config, AntipodalDetectorConfig):
            raise InvalidParameterError(
                f"AntipodalDetector needs an AntipodalDetectorConfig, got "
                f"{type(self.config).__name__}"
            )
        self.gripper = gripper or robotiq_2f85()
        if not isinstance(self.gripper, GripperSpec):
            raise InvalidParameterError(
                f"gripper must be a GripperSpec, got {type(self.gripper).__name__}"
            )
        self.box_model = box_model
        import open3d  # noqa: F401 - loaded here (about 1.5 s), not inside the first detection

        self._timings = StageTimings()
        self.last_counts: PostprocessCounts | None = None
        self.last_cloud: PreparedCloud | None = None

    @property
    def last_timings(self) -> StageTimings:
        """Stage timings of the latest detection: cloud, seeds, hands, postprocess."""
        return self._timings

    @one_blas_thread
    def detect(
        self,
        frame: RgbdFrame,
        *,
        centers: np.ndarray | None = None,
        mask: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> GraspSet:
        """Grasps in the camera frame, best first (see ``perception.detectors.base``)."""
        inputs = check_inputs(frame, centers, mask, rng)
        frame, rng = inputs.frame, inputs.rng
        timer = StageTimer()
        cfg = self.config
        with timer.stage("cloud"):
            cloud = prepare_cloud(frame, cfg.cloud, rng=rng)
        self.last_cloud = cloud
        with timer.stage("seeds"):
            seeds = self._seeds(cloud, frame, inputs.centers_C, inputs.mask, rng)
        with timer.stage("hands"):
            proposals = self._hands(cloud, seeds)
        with timer.stage("postprocess"):
            grasps, counts = postprocess(
                proposals,
                cloud.obstacles,
                self.gripper,
                cfg.postprocess,
                self.box_model,
                plane=cloud.plane,
                frame=frame,
            )
        self.last_counts = counts
        self._timings = timer.timings()
        return grasps

    def _seeds(
        self,
        cloud: PreparedCloud,
        frame: RgbdFrame,
        centers_C: np.ndarray | None,
        mask: np.ndarray | None,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """Indices of the seed points in ``cloud.points``."""
        ok = cloud.clusters >= 0
        if mask is not None and len(cloud):
            ok &= in_mask(cloud.points, frame.K, mask)
        if centers_C is not None:
            near = np.zeros(len(cloud), dtype=bool)
            if len(centers_C) and len(cloud):
                d, _ = cKDTree(centers_C).query(cloud.points, k=1)
                near = d <= self.config.center_radius
            ok &= near
        idx = np.flatnonzero(ok)
        n = min(self.config.num_seeds, len(idx))
        return np.sort(rng.choice(idx, size=n, replace=False)) if n else idx[:0]

    def _hands(self, cloud: PreparedCloud, seeds: np.ndarray) -> GraspSet:
        """Every hand of every seed that fits (module docstring, steps 3-5)."""
        cfg, g = self.config, self.gripper
        if len(seeds) == 0:
            return empty_grasps()
        P, N = cloud.points, cloud.normals
        half_open = 0.5 * g.max_opening
        half_h = 0.5 * g.pad_width
        reach = max(cfg.tip_depths) + 0.02
        radius = math.sqrt(half_open**2 + reach**2 + half_h**2)
        k = min(MAX_NEIGHBOURS, len(P))
        dist, nb = cKDTree(P).query(P[seeds], k=k, distance_upper_bound=radius)
        dist, nb = dist.reshape(len(seeds), k), nb.reshape(len(seeds), k)
        near = np.isfinite(dist)  # (S, M) any neighbour
        nb = np.where(near, nb, 0)
        valid = near & (cloud.clusters[nb] == cloud.clusters[seeds][:, None])  # its object
        p_s = P[seeds]
        ray = p_s / np.linalg.norm(p_s, axis=1, keepdims=True)
        approaches = np.stack([-N[seeds], ray], axis=1)  # (S, 2, 3)
        R = hand_rotations(approaches, cfg.num_rotations)  # (S, F, 3, 3)
        # Neighbours in each hand's axes (float32: millimetre work, half the memory traffic).
        q = (P[nb] - p_s[:, None]).astype(np.float32)  # (S, M, 3)
        R32 = R.astype(np.float32)
        X = q @ R32[..., 0].transpose(0, 2, 1)  # (S, M, F) along the approach
        Y = q @ R32[..., 1].transpose(0, 2, 1)  # along the closing axis
        Z = q @ R32[..., 2].transpose(0, 2, 1)
        n_y = N[nb].astype(np.float32) @ R32[..., 1].transpose(0, 2, 1)  # normals along y
        X, Y, Z, n_y = (a.transpose(0, 2, 1) for a in (X, Y, Z, n_y))  # (S, F, M)
        slab = valid[:, None] & (np.abs(Z) < half_h) & (np.abs(Y) < half_open)
        x_first = np.where(slab, X, np.inf).min(axis=2)  # (S, F); the seed itself is in it
        up_C = cloud.X_WC[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        down = np.clip(-(R[..., 0] @ up_C), 0.0, None)  # (S, F)
        prefer = (1.0 + cfg.top_down_weight * down) / (1.0 + cfg.top_down_weight)
        cos_cone = math.cos(math.atan(cfg.friction))
        out_R, out_t, out_w, out_d, out_s = [], [], [], [], []
        min_d, max_d = MIN_CONTACT_DEPTH, g.pad_length
        for reach in cfg.tip_depths:
            tips = x_first + reach
            inner = slab & (X >= x_first[..., None] - 1e-9) & (X <= tips[..., None])
            y_lo = np.where(inner, Y, np.inf)
            y_hi = np.where(inner, Y, -np.inf)
            i_min, i_max = y_lo.argmin(axis=2)[..., None], y_hi.argmax(axis=2)[..., None]
            y_min = np.take_along_axis(y_lo, i_min, 2)[..., 0]
            y_max = np.take_along_axis(y_hi, i_max, 2)[..., 0]
            # Where the jaws first touch: the extent's ends, and the closing line between.
            x_l = np.take_along_axis(X, i_min, 2)[..., 0]
            x_r = np.take_along_axis(X, i_max, 2)[..., 0]
            closing = np.clip(0.5 * (x_l + x_r), tips - max_d, tips - min_d)
            extent = y_max - y_min
            width = extent + cfg.width_margin
            fits = np.isfinite(extent) & (extent >= cfg.min_extent) & (width <= g.max_opening)
            fits &= ~self._fingers_hit(near, X, Y, Z, tips, y_min, y_max, width)
            on_pads = inner & (X >= (tips - g.pad_length)[..., None])
            left = on_pads & (Y <= (y_min + cfg.contact_band)[..., None])
            right = on_pads & (Y >= (y_max - cfg.contact_band)[..., None])
            score_l = self._side_score(np.where(left, -n_y, -np.inf).max(axis=2), cos_cone)
            score_r = self._side_score(np.where(right, n_y, -np.inf).max(axis=2), cos_cone)
            # A jaw touching at its very tip: the object widens past the fingers.
            at_tip = (np.maximum(x_l, x_r) > tips - cfg.contact_band) & fits
            score = 0.5 * (score_l + score_r) * prefer * np.where(at_tip, TIP_CONTACT_FACTOR, 1.0)
            si, fi = np.nonzero(fits)
            if len(si) == 0:
                continue
            Rk = R[si, fi]
            d = (tips - closing)[si, fi]
            mid = p_s[si] + closing[si, fi][:, None] * Rk[:, :, 0]
            mid += (0.5 * (y_min + y_max)[si, fi])[:, None] * Rk[:, :, 1]
            out_R.append(Rk)
            out_t.append(mid - d[:, None] * Rk[:, :, 0])  # t = closing-line centre - depth x
            out_w.append(width[si, fi])
            out_d.append(d)
            out_s.append(score[si, fi])
        if not out_R:
            return empty_grasps()
        n = sum(len(r) for r in out_R)
        return GraspSet(
            np.concatenate(out_R),
            np.concatenate(out_t),
            np.concatenate(out_w),
            np.full(n, g.pad_width),
            np.concatenate(out_d),
            np.concatenate(out_s),
            np.full(n, UNKNOWN_OBJECT_ID),
            CAMERA_FRAME,
        )

    def _fingers_hit(
        self,
        near: np.ndarray,
        X: np.ndarray,
        Y: np.ndarray,
        Z: np.ndarray,
        tips: np.ndarray,
        y_min: np.ndarray,
        y_max: np.ndarray,
        width: np.ndarray,
    ) -> np.ndarray:
        """(S, F) bool: the finger boxes (swept over the approach, padded) of each hand hold
        at least ``min_collision_points`` of the seed's neighbours. A cheap pre-filter with
        the post-processing's own boxes and numbers: what it drops the exact check would
        drop too; what it keeps that check still tests against the whole cloud."""
        model = self.box_model or self.config.postprocess.box_model(self.gripper)
        pad = model.padding
        half_w = 0.5 * model.opening(width)[..., None]
        fw = model.finger_width
        h = (model.height if model.height is not None else self.gripper.pad_width) / 2 + pad
        length = model.finger_length if model.finger_length is not None else 2 * tips.max()
        x_lo = (tips - length - model.approach_clearance - pad)[..., None]
        x_hi = (tips + pad)[..., None]
        dy = np.abs(Y - (0.5 * (y_min + y_max))[..., None])
        inside = near[:, None] & (np.abs(Z) < h) & (X > x_lo) & (X < x_hi)
        inside &= (dy > half_w - pad) & (dy < half_w + fw + pad)
        return np.count_nonzero(inside, axis=2) >= self.config.postprocess.min_collision_points

    def _side_score(self, best_alignment: np.ndarray, cos_cone: float) -> np.ndarray:
        """A jaw's score from its best contact-normal alignment a (the cosine of the angle
        between a contact normal and the jaw's outward axis; -inf: no contact seen): 1 at
        a = 1 (a contact square to the jaw), falling linearly to 0 at the friction cone's
        edge (a = cos(atan(friction))), 0 outside it; a side not seen (no contact normal
        tilted more than ``SEEN_ALIGNMENT`` towards the jaw: only the top edge is in view)
        scores ``unseen_side_score``."""
        a = best_alignment
        seen = a > SEEN_ALIGNMENT
        graded = np.clip((a - cos_cone) / (1.0 - cos_cone), 0.0, 1.0)
        return np.where(seen, graded, self.config.unseen_side_score)
