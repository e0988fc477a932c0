"""The GPNet network: a PointNet++ backbone, grasp proposals at grid anchors with their
anchor-dependent neighbourhood features, and three headers (antipodal validity, regression of
the centre offset and the pitch, grasp confidence).

Frame: the network's, W's axes with the object cloud's centre at the origin [m]. One cloud
is ``xyz`` (N, 3); a batch is (B, N, 3) with every cloud of the same N.

A proposal (b, i, j) joins point i of cloud b (the contact p) with anchor j (x~). Its feature
is the max-pool, over its ``neighbourhood_points`` resampled neighbours q (equation 3), of
``relu(W_g (q - p) / epsilon + W_f f_q)`` (f the backbone's per-point features; W_f f is
computed once per point), concatenated with f_p and the anchor's coordinates over b / 2.
The validity header gives a logit; the regression header gives the centre offset in grid
cells and (cos phi, sin phi); the confidence header takes the neighbourhood feature of the
*regressed* centre with that centre and (cos, sin) and gives a logit.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from perception.detectors.gpnet.anchors import (
    grid_anchors,
    neighbourhood_mask,
    resample_neighbourhood,
)
from perception.detectors.gpnet.backbone import PointNet2Backbone, mlp
from perception.detectors.gpnet.config import GPNetConfig
from perception.detectors.gpnet.ops import ball_query
from perception.errors import InvalidParameterError

#: Proposals pooled at once (bounds the (chunk, neighbours, hidden) temporary).
CHUNK = 2048


@dataclasses.dataclass
class CloudFeatures:
    """What the network computes once per cloud batch: ``xyz`` (B, N, 3), backbone
    features ``f`` (B, N, C), their projection ``wf`` (B, N, pool_width), and ``near``
    (B, N, K): each point's ball query within epsilon (its neighbourhood candidates). Built
    for given ``contacts``, only those points' rows of ``near`` are filled (the others
    hold index 0): proposals must then use those contacts."""

    xyz: torch.Tensor
    f: torch.Tensor
    wf: torch.Tensor
    near: torch.Tensor


class GPNet(nn.Module):
    """The network (module docstring)."""

    def __init__(self, config: GPNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or GPNetConfig()
        self.config = cfg
        C, P, H = cfg.features, cfg.pool_width, cfg.hidden
        self.backbone = PointNet2Backbone(out_features=C)
        self.project = nn.Linear(C, P)
        self.geometry = nn.Linear(3, P, bias=False)
        width = P + C + (0 if cfg.naive else 3)
        self.validity = nn.Sequential(mlp([width, H, H]), nn.Linear(H, 1))
        self.regression = nn.Sequential(mlp([width, H, H]), nn.Linear(H, 5))
        self.confidence = nn.Sequential(mlp([P + C + 5, H, H]), nn.Linear(H, 1))
        self.register_buffer("anchors", grid_anchors(cfg.resolution, cfg.side), persistent=False)

    # ------------------------------------------------------------------ per cloud
    def cloud_features(
        self, xyz: torch.Tensor, contacts: torch.Tensor | None = None
    ) -> CloudFeatures:
        """Backbone features of (B, N, 3) clouds; with ``contacts`` (B, Q) point indices,
        the neighbourhood candidates of those points only (the detector's: a ball query of
        Q instead of N points)."""
        if xyz.ndim != 3 or xyz.shape[-1] != 3 or xyz.shape[1] < 1:
            raise InvalidParameterError(f"GPNet needs (B, N, 3) clouds, got {tuple(xyz.shape)}")
        f = self.backbone(xyz)
        eps, K = self.config.epsilon, self.config.candidates
        if contacts is None:
            near, _ = ball_query(xyz, xyz, eps, K)
        else:
            at = torch.gather(xyz, 1, contacts[..., None].expand(-1, -1, 3))  # (B, Q, 3)
            q, _ = ball_query(xyz, at, eps, K)
            near = q.new_zeros(xyz.shape[0], xyz.shape[1], q.shape[-1])
            near.scatter_(1, contacts[..., None].expand(-1, -1, q.shape[-1]), q)
        return CloudFeatures(xyz, f, self.project(f), near)

    # ------------------------------------------------------------------ per proposal
    def pooled(
        self,
        cf: CloudFeatures,
        batch: torch.Tensor,
        contact: torch.Tensor,
        centre: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """(M, pool_width) neighbourhood features of M proposals: cloud ``batch`` (M,),
        contact point index ``contact`` (M,), centre (M, 3) (an anchor, or a regressed
        centre)."""
        cfg = self.config
        B, N, _ = cf.xyz.shape
        flat_xyz = cf.xyz.reshape(B * N, 3)
        flat_wf = cf.wf.reshape(B * N, -1)
        out = []
        for s in range(0, len(batch), CHUNK):
            b, c, x = batch[s : s + CHUNK], contact[s : s + CHUNK], centre[s : s + CHUNK]
            # relu(W_g (q - p) / eps + W_f f_q) depends on the contact and q only: once per
            # distinct contact of the chunk, for all its K candidates
            key, inv = torch.unique(b * N + c, return_inverse=True)
            p = flat_xyz[key]  # (u, 3)
            cand = cf.near.reshape(B * N, -1)[key] + (key // N * N)[:, None]  # (u, K) flat
            q = flat_xyz[cand]  # (u, K, 3)
            h = self.geometry((q - p[:, None, :]) / cfg.epsilon).add_(flat_wf[cand]).relu_()
            mask = neighbourhood_mask(p[inv], x, q[inv], cfg.epsilon)
            pick = resample_neighbourhood(mask, cfg.neighbourhood_points, generator)  # (m, n)
            flat_h = h.reshape(-1, h.shape[-1])  # (u * K, P)
            out.append(flat_h[pick + inv[:, None] * h.shape[1]].amax(dim=1))
        if not out:
            return cf.wf.new_zeros(0, cfg.pool_width)
        return torch.cat(out)

    def proposal_heads(
        self,
        cf: CloudFeatures,
        batch: torch.Tensor,
        contact: torch.Tensor,
        anchor: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """For proposals (cloud ``batch`` (M,), point ``contact`` (M,), anchor index
        ``anchor`` (M,)): validity logits (M,), regressed centres (M, 3) [m] and unit
        (cos phi, sin phi) (M, 2)."""
        cfg = self.config
        xa = self.anchors[anchor]
        g = self.pooled(cf, batch, contact, xa, generator)
        parts = [g, cf.f[batch, contact]]
        if not cfg.naive:
            parts.append(xa / (0.5 * cfg.side))
        z = torch.cat(parts, dim=-1)
        validity = self.validity(z)[:, 0]
        r = self.regression(z)
        centre = xa + torch.tanh(r[:, :3]) * cfg.cell  # at most one cell from the anchor
        cs = r[:, 3:5]
        cs = cs / cs.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        return validity, centre, cs

    def confidence_logits(
        self,
        cf: CloudFeatures,
        batch: torch.Tensor,
        contact: torch.Tensor,
        centre: torch.Tensor,
        cs: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """(M,) confidence logits of grasps (contact, centre (M, 3) [m], (cos, sin) (M, 2))."""
        g = self.pooled(cf, batch, contact, centre, generator)
        z = torch.cat([g, cf.f[batch, contact], centre / (0.5 * self.config.side), cs], -1)
        return self.confidence(z)[:, 0]
