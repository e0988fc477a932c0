"""The normalised patch dataset of the NGS detector, made on the fly from engine scenes
(``pickstation datagen`` output read by ``perception.SceneDataset``), as the RNGNet paper's
appendix B describes:

1. each stored view's instance mask is dilated (a Gaussian blur of the mask, kept where it
   exceeds ``DILATION_LEVEL``: about ``mask_dilation_px`` pixels around each object) so the
   centres also cover the ground right beside objects, where grasps start;
2. ``patches_per_view`` centre pixels are drawn uniformly on the dilated mask where depth is
   valid (``background_share`` of them anywhere valid instead: patches without grasps;
   ``label_share`` of them at the pixels of label grasp points the camera sees, moved by up
   to ``label_jitter_px``: the patches a grasp heatmap proposes at test time, where the
   labels are; uniform draws alone give a label to about one patch in five);
3. the centre moves along its camera ray ``center_depth_offset`` [m] behind the surface
   (grasp points lie inside objects: the label grasp points the camera sees lie a median 12
   mm behind the surface at their pixel in our data; the detector moves its centres the
   same way), then, as domain randomisation of the centre depth, by a uniform +-
   ``center_depth_jitter`` [m];
4. patch-scale randomisation: w_ref = 2 x the gripper's opening x s with s log-uniform in
   [``scale_range[0]``, ``scale_range[1]``] (the paper's [w_ref / 2, 2 w_ref]);
5. depth-noise augmentation: N(0, sigma^2) with sigma uniform in [0, ``max_depth_noise``]
   [m] added to the view's valid depth;
6. the view's labels (the scene's, in its camera frame), less those the detector's
   post-processing would drop in this view when ``drop_occluded_labels`` (a finger with more
   than ``max_occluded_share`` of it hidden behind the observed surface,
   ``perception.detectors.postprocess.occluded_share``: the network learns only grasps it
   may output), normalised to each patch and turned into targets
   (``perception.detectors.ngs.targets``).

One item is one view: its patches and targets. Every draw comes from
``numpy.random.default_rng([seed, epoch, item])``, so an epoch is the same on every run (and
differs between epochs).
"""

import dataclasses
import math

import cv2
import numpy as np
import torch
from scipy.spatial import cKDTree

from perception.cloud import project_points
from perception.dataset import SceneDataset
from perception.detectors.ngs.patches import NormalizedGrasps, extract_patches, xyz_map
from perception.detectors.ngs.rotations import matrix_to_euler
from perception.detectors.ngs.targets import LABEL_RADIUS, PatchTargets, patch_targets
from perception.detectors.postprocess import occluded_share
from perception.errors import InvalidParameterError
from perception.grasps.gripper import GripperSpec, robotiq_2f85
from perception.grasps.gripper_geometry import GripperBoxModel

#: The blurred mask counts as object above this level.
DILATION_LEVEL = 0.05


@dataclasses.dataclass
class NGSDataConfig:
    """How views become training patches (module docstring; SI units).

    Attributes:
      patch_size: S.
      patches_per_view: centres per view and item.
      w_ref_factor: w_ref = this x the gripper's max_opening (the paper: 2).
      scale_range: [min, max] of the w_ref scale s (log-uniform).
      mask_dilation_px: how far around objects centres may lie [px].
      background_share: share of centres drawn anywhere with valid depth.
      label_share: share of centres drawn at visible label grasp points' pixels.
      label_jitter_px: those pixels move by up to this in each direction [px].
      center_depth_offset: the centre's move behind the surface along its ray [m].
      center_depth_jitter: +- range of the centre's random move along its ray [m].
      max_depth_noise: largest sigma of the added depth noise [m].
      drop_occluded_labels: drop the labels a view cannot vouch for (step 6).
      max_occluded_share: the post-processing's limit for that (its default).
      val_share: share of the scenes (the last ones) kept for validation.
      scenes: use the dataset's first this many scenes (0 = all); they must all exist.
    """

    patch_size: int = 64
    patches_per_view: int = 64
    w_ref_factor: float = 2.0
    scale_range: list[float] = dataclasses.field(default_factory=lambda: [0.5, 2.0])
    mask_dilation_px: int = 12
    background_share: float = 0.1
    label_share: float = 0.0
    label_jitter_px: int = 4
    center_depth_offset: float = 0.0
    center_depth_jitter: float = 0.01
    max_depth_noise: float = 0.003
    drop_occluded_labels: bool = True
    max_occluded_share: float = 0.1
    val_share: float = 0.1
    scenes: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.scenes, int) and self.scenes >= 0):
            raise InvalidParameterError(
                f"NGSDataConfig.scenes must be an integer >= 0, got {self.scenes!r}"
            )
        for name in ("patch_size", "patches_per_view", "mask_dilation_px", "label_jitter_px"):
            v = getattr(self, name)
            lo = 0 if name == "label_jitter_px" else 1
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                raise InvalidParameterError(
                    f"NGSDataConfig.{name} must be an integer >= {lo}, got {v!r}"
                )
        r = self.scale_range
        if not (len(r) == 2 and 0 < r[0] <= r[1] and all(math.isfinite(x) for x in r)):
            raise InvalidParameterError(
                f"NGSDataConfig.scale_range must be [min, max] with 0 < min <= max, got {r!r}"
            )
        for name in ("w_ref_factor",):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidParameterError(f"NGSDataConfig.{name} must be positive, got {v!r}")
        if not isinstance(self.drop_occluded_labels, bool):
            raise InvalidParameterError(
                "NGSDataConfig.drop_occluded_labels must be true or false, got "
                f"{self.drop_occluded_labels!r}"
            )
        if not (
            isinstance(self.max_occluded_share, (int, float)) and 0 <= self.max_occluded_share <= 1
        ):
            raise InvalidParameterError(
                "NGSDataConfig.max_occluded_share must be in [0, 1], got "
                f"{self.max_occluded_share!r}"
            )
        for name in ("background_share", "label_share", "val_share"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v < 1):
                raise InvalidParameterError(f"NGSDataConfig.{name} must be in [0, 1), got {v!r}")
        if self.background_share + self.label_share >= 1:
            raise InvalidParameterError(
                "NGSDataConfig.background_share + label_share must be below 1, got "
                f"{self.background_share} + {self.label_share}"
            )
        for name in ("center_depth_offset", "center_depth_jitter", "max_depth_noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidParameterError(
                    f"NGSDataConfig.{name} must be a length >= 0 [m], got {v!r}"
                )


@dataclasses.dataclass
class PatchBatch:
    """Patches of one or more views with their targets.

    Attributes:
      patches: (N, 6, S, S) float32.
      targets: the patches' :class:`PatchTargets`.
      gammas, betas: (L,) canonical gamma and beta [rad] of the labels the patches hold
        (Anchor Shifting collects them).
    """

    patches: torch.Tensor
    targets: PatchTargets
    gammas: np.ndarray
    betas: np.ndarray


def visible_label_pixels(
    labels_C, depth: np.ndarray, K: np.ndarray, *, max_depth_behind: float = 0.06
) -> np.ndarray:
    """(M, 2) int (row, column) pixels of the label grasp points (camera frame) the camera
    could see: approach away from the camera (a positive z component), inside the image, at
    a valid depth no more than ``max_depth_behind`` [m] in front of the point (a grasp point
    lies inside its object; deeper behind another object it is hidden)."""
    t = np.asarray(labels_C.translations, float).reshape(-1, 3)
    if len(t) == 0:
        return np.zeros((0, 2), np.int64)
    R = np.asarray(labels_C.rotations, float).reshape(-1, 3, 3)
    keep = (R[:, 2, 0] > 0) & (t[:, 2] > 1e-6)
    t = t[keep]
    px = project_points(t, K)
    row, col = px[:, 0], px[:, 1]
    h, w = depth.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    row, col, z = row[inside], col[inside], t[inside, 2]
    d = depth[row, col]
    seen = np.isfinite(d) & (d > 0) & (d <= z + 1e-3) & (d >= z - max_depth_behind)
    return np.stack([row[seen], col[seen]], axis=1)


def dilated_mask(labels: np.ndarray, radius_px: int) -> np.ndarray:
    """(H, W) bool: object pixels (label >= 0) and about ``radius_px`` around them."""
    m = (np.asarray(labels) >= 0).astype(np.float32)
    k = 2 * int(radius_px) + 1
    blurred = cv2.GaussianBlur(m, (k, k), sigmaX=radius_px / 2.0)
    return blurred > DILATION_LEVEL


class NGSViewDataset(torch.utils.data.Dataset):
    """Items are (scene, view) pairs of a scene dataset (module docstring)."""

    def __init__(
        self,
        root: str,
        config: NGSDataConfig | None = None,
        *,
        split: str = "train",
        gripper: GripperSpec | None = None,
        seed: int = 0,
    ) -> None:
        if split not in ("train", "val", "all"):
            raise InvalidParameterError(f"split must be train, val or all, got {split!r}")
        self.config = config or NGSDataConfig()
        self.gripper = gripper or robotiq_2f85()
        self.box_model = GripperBoxModel.from_spec(self.gripper)
        self.data = SceneDataset(root)
        n = len(self.data)
        if self.config.scenes:
            if n < self.config.scenes:
                raise InvalidParameterError(
                    f"{root} holds {n} finished scenes, fewer than data.scenes = "
                    f"{self.config.scenes}; run datagen to finish it"
                )
            indices = [self.data.scene(i).index for i in range(self.config.scenes)]
            if indices != list(range(self.config.scenes)):
                raise InvalidParameterError(
                    f"{root}'s first {self.config.scenes} finished scenes are not scenes 0 to "
                    f"{self.config.scenes - 1}; run datagen to finish it"
                )
            n = self.config.scenes
        n_val = int(round(self.config.val_share * n)) if split != "all" else 0
        scenes = range(n - n_val) if split == "train" else range(n - n_val, n)
        if split == "all":
            scenes = range(n)
        self.items = [(i, v) for i in scenes for v in range(len(self.data.scene(i).views))]
        if not self.items:
            raise InvalidParameterError(
                f"no {split} views in {root} ({n} scenes, val_share {self.config.val_share})"
            )
        self.seed = int(seed)
        self.epoch = 0
        from perception.detectors.ngs.rotations import initial_anchors

        self.gammas = initial_anchors()
        self.betas = initial_anchors()

    def __len__(self) -> int:
        return len(self.items)

    def set_epoch(self, epoch: int, gammas: np.ndarray, betas: np.ndarray) -> None:
        """The epoch (it seeds the draws) and the anchors the targets use."""
        self.epoch = int(epoch)
        self.gammas, self.betas = np.asarray(gammas, float), np.asarray(betas, float)

    def __getitem__(self, k: int) -> PatchBatch:
        cfg = self.config
        i, v = self.items[k]
        rng = np.random.default_rng([self.seed, self.epoch, k])
        frame = self.data.frame(i, v)
        labels = self.data.labels_in_camera(i, v)
        if cfg.drop_occluded_labels and len(labels):
            hidden = occluded_share(labels, frame.depth, frame.K, self.box_model)
            labels = labels[hidden <= cfg.max_occluded_share]
        depth = frame.depth.astype(np.float64)
        ok = frame.valid_depth()
        sigma = rng.uniform(0.0, cfg.max_depth_noise)
        if sigma > 0:
            depth[ok] = np.maximum(depth[ok] + rng.normal(0.0, sigma, int(ok.sum())), 1e-3)
        frame = frame.replace(depth=depth.astype(np.float32))
        near = dilated_mask(frame.labels, cfg.mask_dilation_px) & ok
        n = cfg.patches_per_view
        n_bg, n_lab, _ = rng.multinomial(
            n, [cfg.background_share, cfg.label_share, 1 - cfg.background_share - cfg.label_share]
        )
        pix_obj = np.argwhere(near)
        pix_all = np.argwhere(ok)
        if len(pix_all) == 0:
            raise InvalidParameterError(f"scene {i} view {v} has no valid depth")
        pick = [pix_all[rng.integers(len(pix_all), size=n_bg)]]
        if n_lab:
            pix_lab = visible_label_pixels(labels, frame.depth, frame.K)
            if len(pix_lab):
                j = cfg.label_jitter_px
                lab = pix_lab[rng.integers(len(pix_lab), size=n_lab)]
                lab = lab + rng.integers(-j, j + 1, size=lab.shape)
                h, w = ok.shape
                lab = np.clip(lab, 0, [h - 1, w - 1])
                lab = lab[ok[lab[:, 0], lab[:, 1]]]
                pick.append(lab)
        src = pix_obj if len(pix_obj) else pix_all
        pick.append(src[rng.integers(len(src), size=n - sum(len(x) for x in pick))])
        px = np.concatenate(pick)
        K = frame.K
        z = frame.depth[px[:, 0], px[:, 1]].astype(np.float64)
        centres = np.stack(
            [(px[:, 1] - K[0, 2]) * z / K[0, 0], (px[:, 0] - K[1, 2]) * z / K[1, 1], z], axis=1
        )
        jitter = rng.uniform(-cfg.center_depth_jitter, cfg.center_depth_jitter, n)
        centres *= ((z + cfg.center_depth_offset + jitter) / z)[:, None]  # along the ray
        lo, hi = np.log(cfg.scale_range[0]), np.log(cfg.scale_range[1])
        w_ref = cfg.w_ref_factor * self.gripper.max_opening * np.exp(rng.uniform(lo, hi, n))
        patches = extract_patches(
            frame,
            centres,
            w_ref,
            cfg.patch_size,
            xyz=xyz_map(frame.depth, K),
            pixels=px.astype(np.float64),
        )
        norm = []
        g_all, b_all = [], []
        R_all, t_all = labels.rotations, labels.translations
        w_all, d_all = labels.widths, labels.depths
        tree = cKDTree(t_all) if len(labels) else None
        for j in range(n):
            idx = np.asarray(
                tree.query_ball_point(centres[j], LABEL_RADIUS * w_ref[j]) if tree else [],
                dtype=np.int64,
            )
            norm.append(
                NormalizedGrasps(
                    R_all[idx],
                    (t_all[idx] - centres[j]) / w_ref[j],
                    w_all[idx] / w_ref[j],
                    d_all[idx] / w_ref[j],
                )
            )
            if len(idx):
                _, g, b = matrix_to_euler(R_all[idx])
                g_all.append(g)
                b_all.append(b)
        targets = patch_targets(norm, self.gammas, self.betas)
        cat = np.concatenate
        return PatchBatch(
            patches.data,
            targets,
            cat(g_all) if g_all else np.zeros(0),
            cat(b_all) if b_all else np.zeros(0),
        )


def collate(batches: list[PatchBatch]) -> PatchBatch:
    """Views' patch batches as one."""
    t = [b.targets for b in batches]
    fields = {
        f.name: torch.cat([getattr(x, f.name) for x in t]) for f in dataclasses.fields(PatchTargets)
    }
    return PatchBatch(
        torch.cat([b.patches for b in batches]),
        PatchTargets(**fields),
        np.concatenate([b.gammas for b in batches]),
        np.concatenate([b.betas for b in batches]),
    )
