"""A timed joint trajectory q(t): piecewise polynomials in time, sampled or converted to Drake."""

from __future__ import annotations

import bisect
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.timing.errors import TimingInputError

if TYPE_CHECKING:
    from pydrake.trajectories import PiecewisePolynomial


# Duration of the Drake trajectory that stands for a zero-duration (stationary) trajectory.
DRAKE_MIN_DURATION = 1e-6


class JointTrajectory:
    """A piecewise-polynomial joint trajectory q(t), t in [0, duration] s, q in rad.

    Segment k covers ``breaks[k] <= t <= breaks[k+1]`` and is
    ``q(t) = sum_m coeffs[k, m, :] * (t - breaks[k])**m``. Outside [0, duration] the
    trajectory holds its end positions with zero velocity and acceleration.

    Args:
        breaks: (K+1,) non-decreasing segment boundaries, s; breaks[0] must be 0.
        coeffs: (K, D+1, n) ascending-power coefficients per segment and joint.

    Instances are immutable (their arrays are read-only) and safe to share.
    """

    def __init__(self, breaks: ArrayLike, coeffs: ArrayLike) -> None:
        b = np.array(breaks, dtype=float)
        c = np.array(coeffs, dtype=float)
        if b.ndim != 1 or b.size < 2:
            raise TimingInputError(f"breaks must have shape (K+1,) with K >= 1, got {b.shape}")
        if c.ndim != 3 or c.shape[0] != b.size - 1:
            raise TimingInputError(
                f"coeffs must have shape (K, D+1, n) = ({b.size - 1}, D+1, n), got {c.shape}"
            )
        if b[0] != 0.0 or np.any(np.diff(b) < 0) or not np.all(np.isfinite(b)):
            raise TimingInputError("breaks must be finite, start at 0 and be non-decreasing")
        if not np.all(np.isfinite(c)):
            raise TimingInputError("coeffs must be finite")
        self._breaks = b
        self._c = [c]
        for _ in range(2):  # first and second derivative coefficients
            prev = self._c[-1]
            if prev.shape[1] > 1:
                m = np.arange(1, prev.shape[1], dtype=float)[None, :, None]
                self._c.append(prev[:, 1:, :] * m)
            else:
                self._c.append(np.zeros_like(prev))
        for arr in (self._breaks, *self._c):
            arr.flags.writeable = False
        self._breaks_list = b.tolist()  # for the scalar look-up in state_at
        self._end = self._eval(self.duration, 0)
        self._end.flags.writeable = False

    @classmethod
    def stationary(cls, q: ArrayLike, duration: float = 0.0) -> JointTrajectory:
        """A trajectory holding q (n,) rad at zero velocity for ``duration`` s (>= 0)."""
        qq = np.asarray(q, dtype=float).reshape(1, 1, -1)
        if not (duration >= 0.0 and math.isfinite(duration)):
            raise TimingInputError(f"duration must be finite and >= 0, got {duration}")
        return cls([0.0, float(duration)], qq)

    def __deepcopy__(self, memo: dict) -> JointTrajectory:
        return self  # immutable

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return float(self._breaks[-1])

    @property
    def num_joints(self) -> int:
        """Number of joints n."""
        return int(self._c[0].shape[2])

    @property
    def breaks(self) -> NDArray[np.float64]:
        """(K+1,) segment boundaries, s (read-only)."""
        return self._breaks

    @property
    def coefficients(self) -> NDArray[np.float64]:
        """(K, D+1, n) ascending-power position coefficients (read-only)."""
        return self._c[0]

    @property
    def start_position(self) -> NDArray[np.float64]:
        """q(0), (n,) rad."""
        return self.value(0.0)

    @property
    def end_position(self) -> NDArray[np.float64]:
        """q(duration), (n,) rad (read-only)."""
        return self._end

    def _eval(self, t: ArrayLike, order: int) -> NDArray[np.float64]:
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        if tt.ndim != 1:
            raise TimingInputError(f"t must be a scalar or shape (N,), got {tt.shape}")
        if not np.all(np.isfinite(tt)):
            raise TimingInputError("t must be finite")
        c = self._c[order]
        T = self.duration
        tc = np.clip(tt, 0.0, T)
        k = np.clip(np.searchsorted(self._breaks, tc, side="right") - 1, 0, c.shape[0] - 1)
        tau = (tc - self._breaks[k])[:, None]
        ck = c[k]  # (N, D+1, n)
        out = ck[:, -1, :].copy()
        for m in range(c.shape[1] - 2, -1, -1):
            out = out * tau + ck[:, m, :]
        if order > 0:
            out[(tt < 0.0) | (tt > T)] = 0.0
        return out[0] if scalar else out

    def value(self, t: ArrayLike) -> NDArray[np.float64]:
        """Positions, rad: (n,) for scalar t (s), (N, n) for t of shape (N,)."""
        return self._eval(t, 0)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Velocities qd, rad/s, shaped like :meth:`value`."""
        return self._eval(t, 1)

    def acceleration(self, t: ArrayLike) -> NDArray[np.float64]:
        """Accelerations qdd, rad/s^2, shaped like :meth:`value` (right-continuous)."""
        return self._eval(t, 2)

    def state_at(
        self, t: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(q, qd, qdd), each (n,), at one time t [s]: :meth:`sample` for a scalar, without
        its array set-up (the executor calls this at every simulator step)."""
        t = float(t)
        if not math.isfinite(t):
            raise TimingInputError("t must be finite")
        b = self._breaks_list
        T = b[-1]
        tc = min(max(t, 0.0), T)
        k = min(max(bisect.bisect_right(b, tc) - 1, 0), len(b) - 2)
        tau = tc - b[k]
        out = []
        for order in range(3):
            ck = self._c[order][k]  # (D+1, n)
            y = ck[-1].copy()
            for m in range(ck.shape[0] - 2, -1, -1):
                y *= tau
                y += ck[m]
            out.append(y)
        if t < 0.0 or t > T:
            out[1][:] = 0.0
            out[2][:] = 0.0
        return out[0], out[1], out[2]

    def sample(
        self, t: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(q, qd, qdd) at t; each (n,) for scalar t or (N, n) for t of shape (N,)."""
        return self._eval(t, 0), self._eval(t, 1), self._eval(t, 2)

    def time_scaled(self, factor: float) -> JointTrajectory:
        """The same path traversed ``factor`` (>= 1 slows down) times slower: q'(t) = q(t/f)."""
        if not (factor > 0.0 and math.isfinite(factor)):
            raise TimingInputError(f"factor must be finite and > 0, got {factor}")
        c = self._c[0]
        scale = factor ** -np.arange(c.shape[1], dtype=float)
        return JointTrajectory(self._breaks * factor, c * scale[None, :, None])

    def to_piecewise_polynomial(self) -> PiecewisePolynomial:
        """Convert to a Drake ``PiecewisePolynomial`` (n x 1 values) with the same segments.

        A zero-duration trajectory becomes a constant over [0, 1e-6] s, since Drake needs
        strictly increasing breaks. Zero-length segments are dropped for the same reason.
        """
        from pydrake.polynomial import Polynomial
        from pydrake.trajectories import PiecewisePolynomial

        if self.duration <= 0.0:
            q = self.value(0.0).reshape(-1, 1)
            return PiecewisePolynomial.ZeroOrderHold([0.0, DRAKE_MIN_DURATION], np.hstack([q, q]))
        c = self._c[0]
        keep = np.diff(self._breaks) > 0.0
        polys = []
        for k in np.flatnonzero(keep):
            mat = np.empty((c.shape[2], 1), dtype=object)
            for j in range(c.shape[2]):
                mat[j, 0] = Polynomial(c[k, :, j].copy())
            polys.append(mat)
        breaks = np.concatenate([[0.0], np.cumsum(np.diff(self._breaks)[keep])])
        return PiecewisePolynomial(polys, breaks.tolist())
