"""The PointNet++ backbone (single-scale grouping, set abstraction down, feature propagation
up): one feature vector per input point.

Input ``xyz`` (B, N, 3) [m], centred on the object; output (B, N, C_out). Each set
abstraction picks centres by farthest-point sampling, groups the points within its radius
(coordinates relative to the centre, divided by the radius, with the previous level's
features), runs a shared MLP and max-pools; each feature propagation interpolates the coarser
level's features onto the finer points and runs a shared MLP on them with the finer level's
own features.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from perception.detectors.gpnet.ops import (
    ball_query,
    farthest_point_sample,
    gather,
    three_interpolate,
)


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear + ReLU layers of these widths (the first is the input width)."""
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


@dataclasses.dataclass(frozen=True)
class SetAbstractionSpec:
    """One level down: ``centres`` picked, ``radius`` [m], ``neighbours`` per centre, MLP widths."""

    centres: int
    radius: float
    neighbours: int
    widths: tuple[int, ...]


#: Levels for object clouds of about 1024 points spanning up to about 0.3 m.
DEFAULT_LEVELS = (
    SetAbstractionSpec(512, 0.02, 32, (32, 32, 64)),
    SetAbstractionSpec(128, 0.04, 32, (64, 64, 128)),
    SetAbstractionSpec(32, 0.08, 32, (128, 128, 256)),
)


class SetAbstraction(nn.Module):
    def __init__(self, spec: SetAbstractionSpec, in_features: int) -> None:
        super().__init__()
        self.spec = spec
        self.mlp = mlp([in_features + 3, *spec.widths])

    def forward(
        self, xyz: torch.Tensor, features: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        s = self.spec
        m = min(s.centres, xyz.shape[1])
        centres = gather(xyz, farthest_point_sample(xyz, m))  # (B, m, 3)
        idx, _ = ball_query(xyz, centres, s.radius, s.neighbours)  # (B, m, k)
        local = (gather(xyz, idx) - centres[:, :, None, :]) / s.radius
        if features is not None:
            local = torch.cat([local, gather(features, idx)], dim=-1)
        return centres, self.mlp(local).max(dim=2).values


class FeaturePropagation(nn.Module):
    def __init__(self, coarse: int, fine: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.mlp = mlp([coarse + fine, *widths])

    def forward(
        self,
        xyz: torch.Tensor,
        features: torch.Tensor | None,
        coarse_xyz: torch.Tensor,
        coarse_features: torch.Tensor,
    ) -> torch.Tensor:
        up = three_interpolate(xyz, coarse_xyz, coarse_features)
        if features is not None:
            up = torch.cat([up, features], dim=-1)
        return self.mlp(up)


class PointNet2Backbone(nn.Module):
    """Per-point features (B, N, ``out_features``) of an object cloud (module docstring)."""

    def __init__(
        self, levels: tuple[SetAbstractionSpec, ...] = DEFAULT_LEVELS, out_features: int = 64
    ) -> None:
        super().__init__()
        self.levels = levels
        downs, width = [], 0
        for spec in levels:
            downs.append(SetAbstraction(spec, width))
            width = spec.widths[-1]
        self.down = nn.ModuleList(downs)
        ups = []
        fine_widths = [spec.widths[-1] for spec in levels[:-1]][::-1] + [3]
        for fine in fine_widths:
            out = out_features if fine == 3 else max(out_features, fine)
            ups.append(FeaturePropagation(width, fine, (out, out)))
            width = out
        self.up = nn.ModuleList(ups)
        self.out_features = out_features

    def forward(self, xyz: torch.Tensor) -> torch.Tensor:
        xyzs, feats = [xyz], [None]
        for sa in self.down:
            c, f = sa(xyzs[-1], feats[-1])
            xyzs.append(c)
            feats.append(f)
        f = feats[-1]
        for k, fp in enumerate(self.up):
            level = len(self.down) - 1 - k  # the finer level this step lands on
            fine = feats[level] if level > 0 else xyz / 0.1  # the input's own coordinates
            f = fp(xyzs[level], fine, xyzs[level + 1], f)
        return f
