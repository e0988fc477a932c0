"""Time scalings used when TOPP-RA cannot be: a conservative trapezoid along the spline and
straight joint-space segments timed rest to rest."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PPoly

from planning.timing.grid import DEFAULT_GRID_INTERVALS, path_grid
from planning.timing.trajectory import JointTrajectory

if TYPE_CHECKING:
    pass


def _spline_derivative_bounds(
    spline: PPoly,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact max |q'(s)| and max |q''(s)| per joint of a cubic spline."""
    knots = spline.x
    c = spline.c  # (4, P, n)
    h = np.diff(knots)[:, None]
    d1 = spline.derivative(1)
    d2 = spline.derivative(2)
    # q'' is piecewise linear: its extremes are at knots.
    d2max = np.max(np.abs(d2(knots)), axis=0)
    # q' is piecewise quadratic 3a x^2 + 2b x + c1: extremes at knots or at x = -b / (3a).
    a, b = c[0], c[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        xv = np.where(np.abs(a) > 0, -b / (3.0 * a), -1.0)
    inside = (xv > 0) & (xv < h)
    xs = np.where(inside, xv, 0.0)
    vert = 3 * a * xs**2 + 2 * b * xs + c[2]
    d1max = np.max(np.abs(d1(knots)), axis=0)
    d1max = np.maximum(d1max, np.max(np.where(inside, np.abs(vert), 0.0), axis=0))
    return d1max, d2max


def trapezoid_profile(
    spline: PPoly, vel: NDArray[np.float64], acc: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Conservative trapezoidal sd(s) that respects the limits everywhere on the path.

    With D1 = max|q'|, D2 = max|q''| per joint: |qd| = |q'| sd <= D1 sd_max <= vel and
    |qdd| = |q'' sd^2 + q' sdd| <= D2 sd_max^2 + D1 sdd_max <= acc. Returns (grid, sd).
    """
    knots = spline.x
    length = knots[-1]
    d1, d2 = _spline_derivative_bounds(spline)
    d1 = np.maximum(d1, 1e-12)
    sd_max = float(np.min(vel / d1))
    pos = d2 > 0
    if np.any(pos):
        sd_max = min(sd_max, float(np.min(np.sqrt(acc[pos] / (2.0 * d2[pos])))))
    sdd_max = float(np.min((acc - d2 * sd_max**2) / d1))
    s_acc = sd_max**2 / (2.0 * sdd_max)
    if 2.0 * s_acc >= length:  # triangular profile
        extra = [0.5 * length]
    else:
        extra = [s_acc, length - s_acc]
    grid = path_grid(knots, DEFAULT_GRID_INTERVALS, extra)
    sd = np.sqrt(
        np.maximum(
            np.minimum.reduce(
                [np.full_like(grid, sd_max**2), 2 * sdd_max * grid, 2 * sdd_max * (length - grid)]
            ),
            0.0,
        )
    )
    return grid, sd


def polyline_trajectory(
    wp: NDArray[np.float64], vel: NDArray[np.float64], acc: NDArray[np.float64]
) -> JointTrajectory:
    """Straight segments between waypoints (M, n), each a time-optimal rest-to-rest trapezoid.

    Along q = q_a + u s (unit u), |qd_j| = |u_j| sd and |qdd_j| = |u_j| |sdd|, so the box
    limits become sd <= min_j vel_j/|u_j| and |sdd| <= min_j acc_j/|u_j|: exact, not
    conservative.
    """
    n = wp.shape[1]
    breaks = [0.0]
    coeffs = []
    for qa, qb in zip(wp[:-1], wp[1:], strict=True):
        d = qb - qa
        length = float(np.linalg.norm(d))
        u = d / length
        au = np.abs(u)
        nz = au > 0
        # (1 - 1e-9): land inside the limits despite rounding.
        v_max = float(np.min(vel[nz] / au[nz])) * (1.0 - 1e-9)
        a_max = float(np.min(acc[nz] / au[nz])) * (1.0 - 1e-9)
        if v_max**2 / a_max >= length:  # triangular: never reaches v_max
            t_a = math.sqrt(length / a_max)
            pieces = [(0.0, 0.0, a_max, t_a), (0.5 * length, a_max * t_a, -a_max, t_a)]
        else:
            t_a = v_max / a_max
            s_a = 0.5 * v_max * t_a
            t_c = (length - 2 * s_a) / v_max
            pieces = [
                (0.0, 0.0, a_max, t_a),
                (s_a, v_max, 0.0, t_c),
                (length - s_a, v_max, -a_max, t_a),
            ]
        for s0, sd0, sdd, dt in pieces:
            c = np.zeros((3, n))
            c[0] = qa + u * s0
            c[1] = u * sd0
            c[2] = 0.5 * u * sdd
            coeffs.append(c)
            breaks.append(breaks[-1] + dt)
        # Land exactly on the waypoint at the end of the segment.
        coeffs[-1][0] = qb - coeffs[-1][1] * pieces[-1][3] - coeffs[-1][2] * pieces[-1][3] ** 2
    return JointTrajectory(np.array(breaks), np.array(coeffs))
