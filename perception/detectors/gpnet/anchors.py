"""Grasp-centre anchors and the anchor-dependent neighbourhood (GPNet, sections 4.1-4.2).

Anchors are the r x r x r corners of a regular grid filling a cube of side b centred on the
object (the cloud's centre: the object frame's origin for the network). A proposal joins an
observed point p (a contact) with an anchor x~; it is kept only if the anchor is within
``reach`` of p, the largest distance from a contact to the grasp centre a gripper of that
opening can have, grown by half a cell's diagonal (the regressed offset's range): a proposal
further away cannot become a grasp.

The neighbourhood of a proposal (equation 3): the points p' with
``|p' - p| * (|cos(p' - p, p - x~)| + 1) <= epsilon``, a region around p that is longer across
the closing direction than along it, resampled to a fixed count.
"""

from __future__ import annotations

import math

import torch

from perception.errors import InvalidParameterError


def grid_anchors(resolution: int, side: float) -> torch.Tensor:
    """(r^3, 3) anchors [m]: the corners of an r-per-axis grid over [-side/2, side/2]^3,
    x slowest. ``resolution`` 1 gives the centre."""
    if not (isinstance(resolution, int) and resolution >= 1):
        raise InvalidParameterError(
            f"anchor resolution must be an integer >= 1, got {resolution!r}"
        )
    if not (isinstance(side, (int, float)) and math.isfinite(side) and side > 0):
        raise InvalidParameterError(f"anchor cube side must be > 0 m, got {side!r}")
    if resolution == 1:
        axis = torch.zeros(1, dtype=torch.float64)
    else:
        axis = torch.linspace(-side / 2, side / 2, resolution, dtype=torch.float64)
    g = torch.stack(torch.meshgrid(axis, axis, axis, indexing="ij"), dim=-1)
    return g.reshape(-1, 3).float()


def cell_size(resolution: int, side: float) -> float:
    """Spacing of the anchor grid [m] (the side itself for one anchor)."""
    return side / (resolution - 1) if resolution > 1 else side


def anchor_reach(max_half_width: float, resolution: int, side: float) -> float:
    """How far an anchor may be from a contact and still give a grasp [m]: the gripper's
    largest contact-to-centre distance plus half a grid cell's diagonal."""
    return max_half_width + 0.5 * math.sqrt(3.0) * cell_size(resolution, side)


def proposals(
    contacts: torch.Tensor, anchors: torch.Tensor, reach: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The proposals (contact, anchor) with the anchor within ``reach`` [m] of the contact.

    ``contacts`` (P, 3), ``anchors`` (A, 3); returns (M,) contact indices and (M,) anchor
    indices, contact-major."""
    d = torch.cdist(contacts, anchors)
    ci, ai = torch.nonzero(d <= reach, as_tuple=True)
    return ci, ai


def neighbourhood_mask(
    p: torch.Tensor, anchor: torch.Tensor, candidates: torch.Tensor, epsilon: float
) -> torch.Tensor:
    """Equation (3) for each proposal: which candidates belong to its neighbourhood.

    ``p`` (M, 3) contacts, ``anchor`` (M, 3), ``candidates`` (M, K, 3) points near each
    contact; returns (M, K) bool. The contact itself (distance 0) always belongs."""
    u = p - anchor
    u = u / u.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    v = candidates - p[:, None, :]
    d = v.norm(dim=-1)
    cos = (v * u[:, None, :]).sum(-1) / d.clamp_min(1e-12)
    return d * (cos.abs() + 1.0) <= epsilon


def resample_neighbourhood(
    mask: torch.Tensor, count: int, generator: torch.Generator | None = None
) -> torch.Tensor:
    """(M, count) positions into each row's candidates, all inside its neighbourhood:
    up- or down-sampled to ``count`` (without a generator, evenly spaced over the members in
    candidate order; with one, drawn at random). Rows with no member point at slot 0."""
    M, K = mask.shape
    n = mask.sum(-1)  # (M,)
    # the members first, in candidate order
    order = torch.argsort((~mask).to(torch.int8), dim=-1, stable=True)
    if generator is None:
        frac = (torch.arange(count, dtype=torch.float32) + 0.5) / count
        pick = (frac[None, :] * n[:, None]).long()
    else:
        pick = (torch.rand(M, count, generator=generator) * n[:, None]).long()
    pick = pick.clamp_max((n - 1).clamp_min(0)[:, None])
    return torch.gather(order, 1, pick)
