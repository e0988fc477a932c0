"""PointNet++ point operations as plain torch tensor ops (CPU and CUDA alike, no kernels):
farthest-point sampling, ball query, gathering by index and three-nearest-neighbour
interpolation.

Shapes: B clouds of N points, ``xyz`` (B, N, 3) [m]; indices are int64 into the N points.
"""

from __future__ import annotations

import torch

from perception.errors import InvalidParameterError


def _check_cloud(name: str, xyz: torch.Tensor) -> None:
    if not isinstance(xyz, torch.Tensor) or xyz.ndim != 3 or xyz.shape[-1] != 3:
        shape = tuple(xyz.shape) if isinstance(xyz, torch.Tensor) else type(xyz).__name__
        raise InvalidParameterError(f"{name} must be a (B, N, 3) tensor, got {shape}")


def farthest_point_sample(
    xyz: torch.Tensor, m: int, start: torch.Tensor | None = None
) -> torch.Tensor:
    """(B, m) indices of m points picked one by one, each the farthest (Euclidean) from those
    picked before; the first is ``start`` (B,) (default: index 0). ``m`` may exceed N: the
    picks then repeat (every point is at distance 0 once all are picked)."""
    _check_cloud("xyz", xyz)
    B, N, _ = xyz.shape
    if not (isinstance(m, int) and m >= 1) or N == 0:
        raise InvalidParameterError(f"farthest_point_sample needs m >= 1 and N >= 1, got {m}, {N}")
    idx = torch.zeros(B, m, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    far = (
        torch.zeros(B, dtype=torch.long, device=xyz.device)
        if start is None
        else start.to(device=xyz.device, dtype=torch.long)
    )
    rows = torch.arange(B, device=xyz.device)
    for i in range(m):
        idx[:, i] = far
        d = ((xyz - xyz[rows, far][:, None, :]) ** 2).sum(-1)
        dist = torch.minimum(dist, d)
        far = torch.argmax(dist, dim=1)
    return idx


def ball_query(
    xyz: torch.Tensor, centres: torch.Tensor, radius: float, k: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Up to ``k`` points within ``radius`` [m] of each centre, lowest index first.

    Returns ``idx`` (B, M, k) and ``count`` (B, M): how many points were found (at most k).
    Slots past ``count`` repeat the first point found; a centre with no point within the
    radius gets its nearest point in every slot (and count 0).
    """
    _check_cloud("xyz", xyz)
    _check_cloud("centres", centres)
    if not (radius > 0 and isinstance(k, int) and k >= 1):
        raise InvalidParameterError(f"ball_query needs radius > 0 and k >= 1, got {radius}, {k}")
    B, N, _ = xyz.shape
    d2 = torch.cdist(centres, xyz).square_()  # (B, M, N)
    inside = d2 <= radius * radius
    ar = torch.arange(N, device=xyz.device).expand_as(d2)
    key = torch.where(inside, ar, torch.full_like(ar, N))
    first = torch.sort(key, dim=-1).values[..., :k]  # (B, M, min(k, N)), N = none
    if first.shape[-1] < k:
        first = torch.cat([first, first.new_full((*first.shape[:2], k - first.shape[-1]), N)], -1)
    count = (first < N).sum(-1)
    nearest = d2.argmin(-1)  # (B, M)
    head = torch.where(count > 0, first[..., 0], nearest)
    idx = torch.where(first < N, first, head[..., None].expand_as(first))
    return idx, count


def gather(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``points`` (B, N, C) at ``idx`` (B, ...) -> (B, ..., C)."""
    B = points.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(points, 1, flat[..., None].expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


def three_interpolate(
    xyz: torch.Tensor, known_xyz: torch.Tensor, known_features: torch.Tensor
) -> torch.Tensor:
    """Features at ``xyz`` (B, N, 3) from ``known_features`` (B, M, C) at ``known_xyz``
    (B, M, 3): the inverse-distance weighted mean of the three nearest known points (fewer
    when M < 3); an exact hit takes that point's features."""
    _check_cloud("xyz", xyz)
    _check_cloud("known_xyz", known_xyz)
    k = min(3, known_xyz.shape[1])
    d = torch.cdist(xyz, known_xyz)
    dist, idx = torch.topk(d, k, dim=-1, largest=False)  # (B, N, k)
    w = 1.0 / dist.clamp_min(1e-10)
    w = w / w.sum(-1, keepdim=True)
    return (gather(known_features, idx) * w[..., None]).sum(-2)
