"""The path-parameter grid TOPP-RA and the fallbacks work on: uniform in s, with at least a
few intervals per spline piece."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

#: Default minimum number of TOPP-RA grid intervals over the whole path.
DEFAULT_GRID_INTERVALS = 100
# Every spline piece gets at least this many TOPP-RA grid intervals.
MIN_INTERVALS_PER_PIECE = 4


def path_grid(knots: NDArray[np.float64], n_intervals: int, extra=()) -> NDArray[np.float64]:
    """Gridpoints containing every knot (and ``extra`` points), spacing <= length/n, and at
    least ``MIN_INTERVALS_PER_PIECE`` intervals per spline piece (short pieces between close
    waypoints are where the curvature is largest)."""
    length = knots[-1]
    h = length / n_intervals
    parts = [knots[:1]]
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        k = max(MIN_INTERVALS_PER_PIECE, math.ceil((b - a) / h - 1e-9))
        parts.append(np.linspace(a, b, k + 1)[1:])
    grid = np.concatenate(parts)
    if len(extra):
        grid = np.union1d(grid, np.asarray(extra, dtype=float))
    grid[-1] = length
    # Drop points closer than a tiny fraction of the spacing (from ``extra``).
    keep = np.concatenate([[True], np.diff(grid) > 1e-9 * max(length, 1.0)])
    keep[-1] = True
    grid = grid[keep]
    if grid.size > 2 and grid[-1] - grid[-2] <= 1e-9 * max(length, 1.0):
        grid = np.delete(grid, -2)
    return grid
