"""The Grasp Heatmap Model (GHM): where in an RGBD frame grasps are, as a per-pixel heatmap,
and the patch centres it proposes (the RNGNet paper's first stage).

* Input (``ghm_input``): the frame at 1/``downsample`` resolution, 5 channels: RGB in [0, 1],
  depth minus the frame's median valid depth over ``DEPTH_SCALE`` (0 where invalid) and the
  valid mask. Depth enters relative to the frame, so the camera's distance does not shift it.
* Network (``GHMNet``): a small U-Net (stride-2 encoder of ``widths``, bilinear decoder with
  skips) giving one logit per input pixel.
* Targets (``heatmap_target``): the pixels of the label grasp points the camera sees
  (``perception.training.ngs_data.visible_label_pixels``), each a Gaussian of
  ``sigma_px`` (input pixels), the maximum where they overlap; trained with the
  penalty-reduced focal loss of keypoint heatmaps (``heatmap_loss``).
* Centres (``heatmap_peaks``): the best pixels above ``min_prob`` after non-maximum
  suppression within ``min_distance_px`` (full-image pixels), best first, at most k,
  returned as full-resolution pixels.
"""

import dataclasses

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from perception.detectors.fusion import folded_copy
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame

#: Depth is fed as (depth - median) / DEPTH_SCALE [m].
DEPTH_SCALE = 0.1
IN_CHANNELS = 5


@dataclasses.dataclass
class GHMNetConfig:
    """The GHM's architecture.

    Attributes:
      widths: channels at each resolution, full (input) resolution first; each later one
        halves the resolution.
      downsample: the frame is resized by 1 / this before the network (and the heatmap
        comes out at that resolution).
    """

    widths: list[int] = dataclasses.field(default_factory=lambda: [16, 32, 64, 96])
    downsample: int = 4

    def __post_init__(self) -> None:
        w = self.widths
        if not (
            isinstance(w, (list, tuple))
            and 2 <= len(w) <= 6
            and all(isinstance(x, int) and not isinstance(x, bool) and x >= 1 for x in w)
        ):
            raise InvalidParameterError(
                f"GHMNetConfig.widths must be 2 to 6 positive integers, got {w!r}"
            )
        d = self.downsample
        if not (isinstance(d, int) and not isinstance(d, bool) and d in (1, 2, 4, 8)):
            raise InvalidParameterError(f"GHMNetConfig.downsample must be 1, 2, 4 or 8, got {d!r}")


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, 1, 1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class GHMNet(nn.Module):
    """(B, 5, h, w) -> (B, 1, h, w) grasp-location logits (module docstring)."""

    def __init__(self, config: GHMNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or GHMNetConfig()
        w = self.config.widths
        self.down = nn.ModuleList(
            [_block(IN_CHANNELS, w[0])] + [_block(w[i - 1], w[i], 2) for i in range(1, len(w))]
        )
        self.up = nn.ModuleList([_block(w[i + 1] + w[i], w[i]) for i in range(len(w) - 1)])
        self.head = nn.Conv2d(w[0], 1, 1)
        nn.init.constant_(self.head.bias, -4.0)  # a sparse heatmap from the first step

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for layer in self.down:
            x = layer(x)
            skips.append(x)
        x = skips.pop()
        for i in range(len(self.up) - 1, -1, -1):
            s = skips.pop()
            x = F.interpolate(x, size=s.shape[-2:], mode="bilinear", align_corners=False)
            x = self.up[i](torch.cat([x, s], dim=1))
        return self.head(x)


def ghm_input(frame: RgbdFrame, downsample: int) -> torch.Tensor:
    """(5, H / downsample, W / downsample) float32 network input of one frame."""
    h, w = frame.depth.shape
    size = (max(1, w // downsample), max(1, h // downsample))
    rgb = np.asarray(frame.rgb, np.float32) / 255.0
    depth = np.where(frame.valid_depth(), frame.depth, 0.0).astype(np.float32)
    if downsample > 1:
        rgb = cv2_resize(rgb, size, area=True)
        depth = cv2_resize(depth, size, area=False)
    valid = depth > 0
    rel = np.zeros_like(depth)
    if valid.any():
        rel[valid] = (depth[valid] - np.median(depth[valid])) / DEPTH_SCALE
    x = np.concatenate([rgb.transpose(2, 0, 1), rel[None], valid[None].astype(np.float32)])
    return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))


def cv2_resize(img: np.ndarray, size: tuple[int, int], *, area: bool) -> np.ndarray:
    """``img`` resized to ``size`` (width, height): area averaging, or nearest (for depth,
    so no depth is invented between a foreground and a background pixel)."""
    import cv2

    return cv2.resize(img, size, interpolation=cv2.INTER_AREA if area else cv2.INTER_NEAREST)


def heatmap_target(
    pixels: np.ndarray, shape: tuple[int, int], downsample: int, sigma_px: float
) -> np.ndarray:
    """(h, w) float32 target at the input resolution (``shape`` is the full frame's (H, W)):
    a Gaussian of ``sigma_px`` (input pixels) around each full-resolution (row, column) pixel
    in ``pixels`` (M, 2), 1 at its centre pixel, the maximum where they overlap."""
    h, w = max(1, shape[0] // downsample), max(1, shape[1] // downsample)
    out = np.zeros((h, w), np.float32)
    if len(pixels) == 0:
        return out
    p = np.unique(np.clip(np.asarray(pixels) // downsample, 0, [h - 1, w - 1]), axis=0)
    r = int(np.ceil(3 * sigma_px))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    g = np.exp(-(dx**2 + dy**2) / (2 * sigma_px**2)).astype(np.float32)
    for row, col in p:
        r0, r1 = max(0, row - r), min(h, row + r + 1)
        c0, c1 = max(0, col - r), min(w, col + r + 1)
        patch = g[r0 - row + r : r1 - row + r, c0 - col + r : c1 - col + r]
        np.maximum(out[r0:r1, c0:c1], patch, out=out[r0:r1, c0:c1])
    out[p[:, 0], p[:, 1]] = 1.0
    return out


def heatmap_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Penalty-reduced pixel focal loss (alpha 2, beta 4) over (B, 1, h, w) logits and
    targets, divided by the number of target peaks (pixels equal to 1)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target >= 1.0
    pos_loss = -torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = -torch.log(1 - p) * p**2 * (1 - target) ** 4 * (~pos)
    return (pos_loss.sum() + neg_loss.sum()) / pos.sum().clamp(min=1)


def heatmap_peaks(
    prob: np.ndarray,
    downsample: int,
    k: int,
    *,
    min_prob: float = 0.05,
    min_distance_px: float = 12.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution (row, column) pixels (M, 2) of the heatmap's best pixels and their
    probabilities (M,), best first: a pixel of at least ``min_prob`` is taken unless a
    better one taken before lies within ``min_distance_px`` (full-image pixels), until k
    are taken (non-maximum suppression: a broad region of likely grasps gives several
    centres, a narrow one its peak)."""
    prob = np.asarray(prob, np.float32)
    h, w = prob.shape
    rows, cols = np.nonzero(prob >= min_prob)
    vals = prob[rows, cols]
    order = np.argsort(-vals, kind="stable")
    r_s = max(0.0, min_distance_px / downsample)
    reach = int(np.ceil(r_s))
    dy, dx = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    disk = (dy**2 + dx**2) < r_s**2
    suppressed = np.zeros((h + 2 * reach, w + 2 * reach), dtype=bool)
    keep: list[int] = []
    for i in order:
        if len(keep) >= k:
            break
        r, c = rows[i], cols[i]
        if suppressed[r + reach, c + reach]:
            continue
        keep.append(int(i))
        suppressed[r : r + 2 * reach + 1, c : c + 2 * reach + 1] |= disk
    idx = np.asarray(keep, dtype=np.int64)
    px = np.stack([rows[idx], cols[idx]], axis=1) * downsample + downsample // 2
    return px.astype(np.int64).reshape(-1, 2), vals[idx]


class GraspHeatmap:
    """A loaded GHM: ``predict(frame)`` -> (h, w) grasp-location probabilities."""

    def __init__(self, net: GHMNet, card: dict) -> None:
        self.net = net.eval()
        self.card = card
        #: what ``predict`` runs: ``net`` with its batch norms folded (same outputs)
        self.inference_net = folded_copy(self.net)

    @classmethod
    def load(cls, path: str) -> "GraspHeatmap":
        """From a ``ghm`` checkpoint (safetensors + card); one-line errors otherwise."""
        from perception.detectors.checkpoints import load_network

        net, card = load_network(path, "ghm", "GHMNet", GHMNetConfig, GHMNet)
        return cls(net, card)

    @property
    def downsample(self) -> int:
        return self.net.config.downsample

    def predict(self, frame: RgbdFrame) -> np.ndarray:
        """(H / downsample, W / downsample) probabilities in [0, 1]."""
        x = ghm_input(frame, self.downsample)[None]
        with torch.inference_mode():
            return torch.sigmoid(self.inference_net(x))[0, 0].numpy()
