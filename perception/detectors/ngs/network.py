"""The region-aware normalised grasp network (RNGNet, the paper's sec. 3.2 and appendix B), in
plain torch, CPU first.

Input: (N, 6, S, S) normalised patches (RGB in [0, 1], then XYZ* = (P - p_i) / w_ref).

* Stem: RGB and XYZ* each through a 1x1 convolution (3 -> stem/2) with batch norm,
  concatenated, LeakyReLU, then a 5x5 convolution (stride ``stem_stride``) with batch norm and
  LeakyReLU, and optionally a 3x3 max-pool of stride 2 (``stem_pool``).
* Four stages of two residual basic blocks (a half-width ResNet-18: ``widths``), the first
  block of each stage with stride 2. Before each stage a Point-wise Gate: a shared MLP (1x1
  convolutions C/2 -> C -> C, batch norm and LeakyReLU between, a sigmoid at the end) on the
  XYZ* map at that stage's input resolution (nearest downsampling) gives per-pixel,
  per-channel gates in (0, 1) that multiply the stage's input features.
* Global average pooling to one feature f per patch; heads, each an MLP (Linear, LayerNorm,
  ReLU, dropout, Linear) on f:
    - ``theta_logits`` (N, 6): the theta bins; ``theta_offset`` (N, 6): the offset in each
      bin (a fraction of the bin, in [-0.5, 0.5] after clipping);
    - ``width`` (N, 6) and ``depth`` (N, 6): log of the grasp width and depth over w_ref,
      per theta bin;
    - conditioned on the chosen theta bin (its decoded theta and width, no gradient), a
      residual MLP refines f into f', from which ``anchor_logits`` (N, 49): the 7 x 7
      (gamma, beta) rotation heatmap (flat index i_gamma + 7 i_beta), and
      ``center_offset`` (N, 49, 3): the grasp centre's offset from the patch centre per
      anchor, over ``OFFSET_SCALE`` (of w_ref), in [-1, 1] after tanh.

Outputs are a :class:`NGSOutput` of raw tensors; decoding to grasps is
``perception.detectors.ngs.targets.decode``. The (gamma, beta) anchors are buffers of the
module (``gamma_anchors``, ``beta_anchors``), saved with the weights.
"""

import copy
import dataclasses
import math

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from perception.detectors.fusion import fold_batch_norms
from perception.detectors.ngs.rotations import (
    GAMMA_BETA_ANCHORS,
    THETA_BINS,
    THETA_STEP,
    initial_anchors,
)
from perception.errors import InvalidParameterError

ANCHORS = GAMMA_BETA_ANCHORS * GAMMA_BETA_ANCHORS
#: Centre offsets are predicted in units of this share of w_ref (the label radius).
OFFSET_SCALE = 0.1


@dataclasses.dataclass
class NGSNetConfig:
    """Architecture of the network (module docstring).

    Attributes:
      patch_size: S.
      stem: stem channels.
      stem_stride: stride of the stem's 5x5 convolution (2 quarters the compute).
      stem_pool: a 3x3 max-pool of stride 2 after the stem (quarters it again).
      widths: the four stages' channels.
      blocks: residual blocks per stage.
      head: hidden width of the heads.
      dropout: dropout in the heads.
    """

    patch_size: int = 64
    stem: int = 32
    stem_stride: int = 2
    stem_pool: bool = True
    widths: list[int] = dataclasses.field(default_factory=lambda: [32, 64, 128, 256])
    blocks: int = 2
    head: int = 256
    dropout: float = 0.2

    def __post_init__(self) -> None:
        for name in ("patch_size", "stem", "stem_stride", "blocks", "head"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"NGSNetConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if len(self.widths) != 4 or any(not (isinstance(w, int) and w >= 2) for w in self.widths):
            raise InvalidParameterError(
                f"NGSNetConfig.widths must be four channel counts >= 2, got {self.widths!r}"
            )
        if not isinstance(self.stem_pool, bool):
            raise InvalidParameterError(
                f"NGSNetConfig.stem_pool must be true or false, got {self.stem_pool!r}"
            )
        down = 16 * self.stem_stride * (2 if self.stem_pool else 1)
        if self.patch_size % down:
            raise InvalidParameterError(
                f"NGSNetConfig.patch_size ({self.patch_size}) must be a multiple of {down} "
                "(16 x stem_stride, x 2 with stem_pool)"
            )
        if not (0.0 <= self.dropout < 1.0):
            raise InvalidParameterError(
                f"NGSNetConfig.dropout must be in [0, 1), got {self.dropout}"
            )


def _act() -> nn.Module:
    return nn.LeakyReLU(0.01, inplace=True)


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with batch norm and a residual (1x1 projection when the shape
    changes)."""

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.act = _act()
        self.skip = (
            nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
            if (stride != 1 or cin != cout)
            else nn.Identity()
        )

    def fold_batch_norms(self) -> None:
        """Inference only: each batch norm folded into its convolution (eval statistics)."""
        for c, b in (("conv1", "bn1"), ("conv2", "bn2")):
            if isinstance(getattr(self, b), nn.BatchNorm2d):
                setattr(self, c, fuse_conv_bn_eval(getattr(self, c), getattr(self, b)))
                setattr(self, b, nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.act(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.act(y + self.skip(x))


class PointwiseGate(nn.Module):
    """Gates (N, C, h, w) in (0, 1) from the XYZ* map at that resolution: a shared MLP."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        half = max(1, channels // 2)
        self.mlp = nn.Sequential(
            nn.Conv2d(3, half, 1, bias=False),
            nn.BatchNorm2d(half),
            _act(),
            nn.Conv2d(half, channels, 1, bias=False),
            nn.BatchNorm2d(channels),
            _act(),
            nn.Conv2d(channels, channels, 1),
        )

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.mlp(xyz))


def _head(cin: int, hidden: int, cout: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(cin, hidden),
        nn.LayerNorm(hidden),
        nn.ReLU(inplace=True),
        nn.Dropout(dropout),
        nn.Linear(hidden, cout),
    )


@dataclasses.dataclass
class NGSOutput:
    """Raw network outputs for N patches (module docstring for the meaning)."""

    theta_logits: torch.Tensor  # (N, 6)
    theta_offset: torch.Tensor  # (N, 6)
    width: torch.Tensor  # (N, 6) log(width / w_ref)
    depth: torch.Tensor  # (N, 6) log(depth / w_ref)
    anchor_logits: torch.Tensor  # (N, 49)
    center_offset: torch.Tensor  # (N, 49, 3) in [-1, 1], x OFFSET_SCALE * w_ref


class NGSNet(nn.Module):
    """The network (module docstring)."""

    def __init__(self, config: NGSNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or NGSNetConfig()
        self.config = cfg
        half = cfg.stem // 2
        self.rgb_in = nn.Sequential(nn.Conv2d(3, half, 1, bias=False), nn.BatchNorm2d(half))
        self.xyz_in = nn.Sequential(nn.Conv2d(3, half, 1, bias=False), nn.BatchNorm2d(half))
        self.stem = nn.Sequential(
            _act(),
            nn.Conv2d(2 * half, cfg.stem, 5, cfg.stem_stride, 2, bias=False),
            nn.BatchNorm2d(cfg.stem),
            _act(),
            *([nn.MaxPool2d(3, 2, 1)] if cfg.stem_pool else []),
        )
        gates, stages = [], []
        cin = cfg.stem
        for w in cfg.widths:
            gates.append(PointwiseGate(cin))
            blocks = [BasicBlock(cin, w, 2)] + [BasicBlock(w, w, 1) for _ in range(cfg.blocks - 1)]
            stages.append(nn.Sequential(*blocks))
            cin = w
        self.gates = nn.ModuleList(gates)
        self.stages = nn.ModuleList(stages)
        f, h, p = cfg.widths[-1], cfg.head, cfg.dropout
        self.theta_cls = _head(f, h, THETA_BINS, p)
        self.theta_reg = _head(f, h, THETA_BINS, p)
        self.width_reg = _head(f, h, THETA_BINS, p)
        self.depth_reg = _head(f, h, THETA_BINS, p)
        self.info = nn.Sequential(nn.Linear(2, 32), nn.LayerNorm(32), nn.ReLU(inplace=True))
        self.refine = nn.Sequential(
            nn.Linear(f + 32, h),
            nn.LayerNorm(h),
            nn.ReLU(inplace=True),
            nn.Linear(h, f),
            nn.LayerNorm(f),
        )
        self.anchor_cls = _head(f, h, ANCHORS, p)
        self.offset_reg = _head(f, h, 3 * ANCHORS, p)
        # The (gamma, beta) anchors [rad] travel with the weights (Anchor Shifting moves them).
        self.register_buffer("gamma_anchors", torch.from_numpy(initial_anchors()))
        self.register_buffer("beta_anchors", torch.from_numpy(initial_anchors()))
        self.patch_in: nn.Conv2d | None = None  # set by for_inference(): both inputs at once
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="leaky_relu")
            elif isinstance(m, nn.Linear):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)
            elif isinstance(m, (nn.BatchNorm2d, nn.LayerNorm)):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def features(self, patches: torch.Tensor) -> torch.Tensor:
        """(N, widths[-1]) pooled features of (N, 6, S, S) patches."""
        xyz = patches[:, 3:]
        if self.patch_in is not None:
            x = self.stem(self.patch_in(patches))
        else:
            x = self.stem(torch.cat([self.rgb_in(patches[:, :3]), self.xyz_in(xyz)], dim=1))
        for gate, stage in zip(self.gates, self.stages, strict=True):
            g = F.interpolate(xyz, size=x.shape[-2:], mode="nearest")
            x = stage(x * gate(g))
        return x.mean(dim=(2, 3))

    def forward(self, patches: torch.Tensor, theta_bin: torch.Tensor | None = None) -> NGSOutput:
        """Outputs for (N, 6, S, S) patches. ``theta_bin`` (N,) conditions the anchor heads
        on given theta bins (training: the labels'); default the predicted best bin."""
        s = self.config.patch_size
        if patches.ndim != 4 or patches.shape[1:] != (6, s, s):
            raise InvalidParameterError(
                f"NGSNet takes (N, 6, {s}, {s}) patches, got {tuple(patches.shape)}"
            )
        f = self.features(patches)
        theta_logits = self.theta_cls(f)
        theta_offset = self.theta_reg(f)
        width = self.width_reg(f)
        depth = self.depth_reg(f)
        with torch.no_grad():
            k = theta_logits.argmax(dim=1) if theta_bin is None else theta_bin.long()
            off = theta_offset.gather(1, k[:, None]).clamp(-0.5, 0.5)[:, 0]
            theta = THETA_STEP * (k.float() + off + 0.5) - math.pi / 2
            w = width.gather(1, k[:, None])[:, 0]
            info = torch.stack([theta, w], dim=1)
        f2 = F.relu(f + self.refine(torch.cat([f, self.info(info)], dim=1)))
        anchor_logits = self.anchor_cls(f2)
        center = torch.tanh(self.offset_reg(f2)).view(-1, ANCHORS, 3)
        return NGSOutput(theta_logits, theta_offset, width, depth, anchor_logits, center)


def for_inference(net: NGSNet) -> NGSNet:
    """An eval-mode copy of ``net`` for inference: batch norms folded into the convolutions
    (``perception.detectors.fusion``) and the RGB and XYZ* input convolutions merged into one
    block-diagonal 6-channel convolution (no concatenation of the stem's largest maps).
    Outputs equal ``net.eval()``'s up to float rounding. Weights channels-last, as
    ``fusion.folded_copy``'s (oneDNN's fast layout)."""
    out = fold_batch_norms(copy.deepcopy(net))
    rgb, xyz = out.rgb_in[0], out.xyz_in[0]
    half = rgb.out_channels
    merged = nn.Conv2d(6, 2 * half, 1, bias=True)
    with torch.no_grad():
        merged.weight.zero_()
        merged.weight[:half, :3] = rgb.weight
        merged.weight[half:, 3:] = xyz.weight
        merged.bias.copy_(torch.cat([rgb.bias, xyz.bias]))
    out.patch_in = merged.eval()
    return out.to(memory_format=torch.channels_last)


def parameter_count(model: nn.Module) -> int:
    """Trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
