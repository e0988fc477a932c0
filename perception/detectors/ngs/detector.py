"""``ngs``: the region-aware Normalized Grasp Space detector (RNGNet) on one RGBD frame.

Per detection (camera frame C, metres):

1. the frame's cloud (``perception.cloud``, for the centres and the collision check);
2. patch centres: the caller's ``centers`` (used as given); else, given ``mask``,
   ``num_centers`` points spread uniformly over the cloud's foreground inside it
   (farthest-point sampling); else the grasp heatmap model's best ``num_centers`` peaks
   (``centers: heatmap``, the default; ``perception.detectors.ngs.heatmap``),
   back-projected through the depth and kept inside the cloud's workspace, or
   farthest-point samples of the table-free foreground (``centers: fps``, the paper's
   no-heatmap alternative); these own centres then move ``center_depth_offset`` behind the
   surface along their rays, as in training;
3. depth-adaptive patches with w_ref = ``w_ref_factor`` x the gripper's opening
   (``perception.detectors.ngs.patches``): a gripper of another size changes w_ref, and the
   same checkpoint serves it (the scale invariance of the Normalized Grasp Space);
4. the network on all patches at once, decoded to ``per_patch`` grasps per patch
   (``targets.decode``), those below ``min_score`` dropped;
5. the shared post-processing (width clip, collision and occlusion checks, NMS, top k).

The weights come from checkpoints (``checkpoint`` and ``heatmap_checkpoint``; empty: the
shipped ``models/checkpoints/ngs.safetensors`` and ``ghm.safetensors``); without them the
detector cannot be built and says so (``antipodal`` needs none).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from perception.cloud import in_mask, prepare_cloud
from perception.detectors.base import (
    StageTimer,
    StageTimings,
    check_inputs,
    empty_grasps,
)
from perception.detectors.blas import one_blas_thread
from perception.detectors.checkpoints import load_network
from perception.detectors.ngs.config import (
    SHIPPED_HEATMAP,
    NGSDetectorConfig,
    shipped_checkpoint,
)
from perception.detectors.ngs.heatmap import GraspHeatmap, heatmap_peaks
from perception.detectors.ngs.network import NGSNet, NGSNetConfig, for_inference
from perception.detectors.ngs.patches import extract_patches
from perception.detectors.ngs.targets import decode
from perception.detectors.postprocess import PostprocessCounts, postprocess
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec, robotiq_2f85
from perception.grasps.gripper_geometry import GripperBoxModel


def farthest_points(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``k`` points by farthest-point sampling (the first at random)."""
    n = len(points)
    if n == 0:
        return np.zeros(0, np.int64)
    k = min(k, n)
    idx = np.empty(k, np.int64)
    idx[0] = rng.integers(n)
    d = np.linalg.norm(points - points[idx[0]], axis=1)
    for i in range(1, k):
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, np.linalg.norm(points - points[idx[i]], axis=1))
    return idx


class NGSDetector:
    """The ``ngs`` detector (module docstring)."""

    name = "ngs"

    def __init__(
        self,
        config: NGSDetectorConfig | None = None,
        gripper: GripperSpec | None = None,
        box_model: GripperBoxModel | None = None,
    ) -> None:
        self.config = config or NGSDetectorConfig()
        self.gripper = gripper or robotiq_2f85()
        self.box_model = box_model
        path = Path(self.config.checkpoint) if self.config.checkpoint else shipped_checkpoint()
        if not path.is_file():
            raise InvalidParameterError(
                f"no ngs checkpoint at {str(path)!r}: train one (pickstation train ngs ...) and "
                "give it as checkpoint, or use the antipodal detector"
            )
        self.net, card = load_network(path, "ngs", "NGSNet", NGSNetConfig, NGSNet)
        self.card = card
        self.checkpoint = path
        #: what ``detect`` runs: ``net`` folded for inference (same outputs, for_inference)
        self.inference_net = for_inference(self.net)
        offset = self.config.center_depth_offset
        if offset is None:
            data = card.get("training", {}).get("data", {}) if isinstance(card, dict) else {}
            offset = float(data.get("center_depth_offset", 0.0))
        self.center_depth_offset = offset
        self.heatmap: GraspHeatmap | None = None
        if self.config.centers == "heatmap":
            hp = (
                Path(self.config.heatmap_checkpoint)
                if self.config.heatmap_checkpoint
                else shipped_checkpoint(SHIPPED_HEATMAP)
            )
            if not hp.is_file():
                raise InvalidParameterError(
                    f"no grasp heatmap checkpoint at {str(hp)!r}: train one (pickstation train "
                    "ghm ...) and give it as heatmap_checkpoint, or set centers: fps"
                )
            self.heatmap = GraspHeatmap.load(str(hp))
        if self.config.threads:  # once, here: torch's thread count is process-wide
            torch.set_num_threads(self.config.threads)
        with torch.inference_mode():  # oneDNN builds its kernels here, not in the first frame
            s = self.net.config.patch_size
            self.inference_net(torch.zeros(self.config.num_centers, 6, s, s))
            if self.heatmap is not None:
                d = self.heatmap.downsample
                self.heatmap.inference_net(torch.zeros(1, 5, 480 // d, 640 // d))
        import open3d  # noqa: F401 - loaded here (about 1.5 s), not inside the first detection

        self._timings = StageTimings()
        self.last_counts: PostprocessCounts | None = None

    def heatmap_pixels(self, prob: np.ndarray) -> np.ndarray:
        """(M, 2) full-image (row, column) pixels of the heatmap's best peaks, best first
        (at most 4 x ``num_centers``: those without valid depth or outside the workspace
        drop out next)."""
        cfg = self.config
        px, _ = heatmap_peaks(
            prob,
            self.heatmap.downsample,
            4 * cfg.num_centers,
            min_prob=cfg.heatmap_min_prob,
            min_distance_px=cfg.heatmap_min_distance_px,
        )
        return px

    def heatmap_centers(self, frame: RgbdFrame, prob: np.ndarray | None = None) -> np.ndarray:
        """(M, 3) camera-frame surface points at the heatmap's best peaks with valid depth,
        inside the cloud's depth range and workspace, best first (``prob``: the frame's
        heatmap when already predicted)."""
        cfg = self.config
        px = self.heatmap_pixels(self.heatmap.predict(frame) if prob is None else prob)
        h, w = frame.depth.shape
        px = np.clip(px, 0, [h - 1, w - 1])
        z = frame.depth[px[:, 0], px[:, 1]].astype(np.float64)
        ok = np.isfinite(z) & (z >= cfg.cloud.min_depth) & (z <= cfg.cloud.max_depth)
        px, z = px[ok], z[ok]
        K = frame.K
        p = np.stack(
            [(px[:, 1] - K[0, 2]) * z / K[0, 0], (px[:, 0] - K[1, 2]) * z / K[1, 1], z], axis=1
        )
        if cfg.cloud.workspace is not None and len(p):
            box = np.asarray(cfg.cloud.workspace, float)
            X = np.asarray(frame.X_WC, float)
            p_W = p @ X[:3, :3].T + X[:3, 3]
            p = p[np.all((p_W >= box[0::2]) & (p_W <= box[1::2]), axis=1)]
        return p[: cfg.num_centers]

    @property
    def w_ref(self) -> float:
        """The receptive field of this gripper [m]."""
        return self.config.w_ref_factor * self.gripper.max_opening

    @property
    def last_timings(self) -> StageTimings:
        """Stage timings of the latest detection."""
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
        frame, mask, centers_C, rng = inputs.frame, inputs.mask, inputs.centers_C, inputs.rng
        cfg = self.config
        timer = StageTimer()
        with timer.stage("cloud"):
            cloud = prepare_cloud(frame, cfg.cloud, rng=rng)
        own = centers_C is None
        if own and mask is None and self.heatmap is not None:
            with timer.stage("heatmap"):
                centers_C = self.heatmap_centers(frame)
        with timer.stage("centers"):
            if centers_C is None:
                pts = cloud.points
                if mask is not None and len(pts):
                    pts = pts[in_mask(pts, frame.K, mask)]
                centers_C = pts[farthest_points(pts, cfg.num_centers, rng)]
            centers_C = centers_C[centers_C[:, 2] > 0]
            if own and self.center_depth_offset and len(centers_C):
                z = centers_C[:, 2]
                centers_C = centers_C * ((z + self.center_depth_offset) / z)[:, None]
        if len(centers_C) == 0:
            self._timings = timer.timings()
            self.last_counts = None
            return empty_grasps()
        with timer.stage("patches"):
            patches = extract_patches(frame, centers_C, self.w_ref, self.net.config.patch_size)
        with timer.stage("network"):
            with torch.inference_mode():
                out = self.inference_net(patches.data)
        with timer.stage("decode"):
            grasps = decode(
                out,
                patches.centers,
                patches.w_ref,
                self.net.gamma_anchors.numpy(),
                self.net.beta_anchors.numpy(),
                per_patch=cfg.per_patch,
                height=self.gripper.pad_width,
            )
            grasps = grasps[grasps.scores >= cfg.min_score]
        with timer.stage("postprocess"):
            grasps, counts = postprocess(
                grasps,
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
