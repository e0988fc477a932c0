"""Tests of planning.timing.toppra (TOPP-RA timing) and the Drake comparison."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planning.timing.toppra as tp
from planning.timing import (
    JointTrajectory,
    TimingNote,
    TimingReason,
    dedupe_waypoints,
    limit_ratios,
    parameterize,
)
from planning.timing.errors import TimingError, TimingInputError
from planning.timing.fallbacks import trapezoid_profile
from planning.timing.grid import path_grid
from planning.timing.limits import CHECK_MARGIN
from station.bench.timing import random_path

VEL = math.pi
ACC = 5.0
TOL = 0.01  # 1% tolerance on the limits at 1 kHz


def _paths(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_path(rng) for _ in range(n)]


def _dist_to_curve(traj: JointTrajectory, q: np.ndarray) -> float:
    """Smallest distance (rad, 2-norm) from q to the trajectory sampled at 20 kHz."""
    t = np.linspace(0.0, traj.duration, max(2, int(traj.duration * 20000)))
    return float(np.min(np.linalg.norm(traj.value(t) - q, axis=1)))


def _assert_good(res, wp, vel=VEL, acc=ACC):
    traj = res.trajectory
    rv, ra = limit_ratios(traj, vel, acc, rate_hz=1000.0)
    assert rv <= 1.0 + TOL, f"velocity limit exceeded by {rv - 1:.2%}"
    assert ra <= 1.0 + TOL, f"acceleration limit exceeded by {ra - 1:.2%}"
    np.testing.assert_allclose(traj.value(0.0), wp[0], atol=1e-9)
    np.testing.assert_allclose(traj.value(traj.duration), wp[-1], atol=1e-9)
    np.testing.assert_allclose(traj.velocity(0.0), 0.0, atol=1e-9)
    np.testing.assert_allclose(traj.velocity(traj.duration), 0.0, atol=1e-9)
    for q in wp:
        assert _dist_to_curve(traj, q) < 1e-3
    return rv, ra


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_paths_respect_limits_and_pass_through_waypoints(seed):
    for wp in _paths(3, seed):
        res = parameterize(wp)
        assert res.reason is TimingReason.TOPPRA
        rv, ra = _assert_good(res, wp)
        # Time-optimal: some limit is active somewhere (a slow, safe profile would fail this).
        assert max(rv, ra) > 0.99


def test_per_joint_limits_are_respected_and_active():
    wp = np.array([[0, 0, 0, 0, 0, 0], [1.0, 0.5, -0.8, 1.2, 0.3, -0.4], [1.5, 1.0, 0, 0, 1, 1]])
    vel = np.array([2.0, 2.0, 3.0, 3.0, 3.0, 3.0])
    acc = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    res = parameterize(wp, vel, acc)
    _assert_good(res, wp, vel, acc)
    slow = parameterize(wp, vel / 2, acc / 4)
    # Halving every speed and quartering every acceleration limit doubles the optimal time.
    assert slow.duration == pytest.approx(2 * res.duration, rel=1e-3)


def test_sampling_is_vectorised_and_consistent():
    res = parameterize(_paths(1, 5)[0])
    traj = res.trajectory
    t = np.linspace(0.0, traj.duration, 401)
    q, qd, qdd = traj.sample(t)
    assert q.shape == qd.shape == qdd.shape == (401, 6)
    assert traj.value(0.3).shape == (6,)
    np.testing.assert_allclose(traj.value(t[7]), q[7])
    # qd and qdd are the derivatives of q (central differences, away from the ends).
    h = 1e-6
    tm = t[1:-1]
    fd = (traj.value(tm + h) - traj.value(tm - h)) / (2 * h)
    np.testing.assert_allclose(qd[1:-1], fd, atol=1e-5)
    fdd = (traj.velocity(tm + h) - traj.velocity(tm - h)) / (2 * h)
    np.testing.assert_allclose(qdd[1:-1], fdd, atol=1e-3)
    # Outside [0, T]: hold the ends at rest.
    np.testing.assert_allclose(traj.value(-1.0), traj.start_position)
    np.testing.assert_allclose(traj.value(traj.duration + 1.0), traj.end_position)
    np.testing.assert_array_equal(traj.velocity(np.array([-1.0, traj.duration + 1])), 0.0)
    np.testing.assert_array_equal(traj.acceleration(traj.duration + 1), 0.0)


def test_the_scalar_state_matches_the_vectorised_sample_everywhere():
    # state_at (the executor's per-step fast path) against sample (the reference): at and
    # between every break, outside [0, T], and on a zero-length segment.
    traj = parameterize(_paths(1, 7)[0]).trajectory
    b = traj.breaks
    t = np.concatenate([b, 0.5 * (b[1:] + b[:-1]), [-0.5, traj.duration + 0.5]])
    q, qd, qdd = traj.sample(t)
    for i, ti in enumerate(t):
        qs, vs, as_ = traj.state_at(ti)
        np.testing.assert_allclose(qs, q[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(vs, qd[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(as_, qdd[i], rtol=0, atol=1e-12)
    held = JointTrajectory([0.0, 0.0, 1.0], np.stack([np.ones((2, 6)), np.ones((2, 6))]))
    np.testing.assert_array_equal(held.state_at(0.0)[0], held.sample(0.0)[0])
    assert not traj.end_position.flags.writeable
    with pytest.raises(TimingInputError, match="finite"):
        traj.state_at(float("nan"))


def test_converts_to_drake_piecewise_polynomial():
    traj = parameterize(_paths(1, 6)[0]).trajectory
    pp = traj.to_piecewise_polynomial()
    assert pp.start_time() == 0.0
    assert pp.end_time() == pytest.approx(traj.duration)
    for t in np.linspace(0.0, traj.duration, 37):
        np.testing.assert_allclose(pp.value(t).ravel(), traj.value(t), atol=1e-9)
        np.testing.assert_allclose(pp.EvalDerivative(t, 1).ravel(), traj.velocity(t), atol=1e-8)
    still = JointTrajectory.stationary(np.ones(6)).to_piecewise_polynomial()
    np.testing.assert_allclose(still.value(0.0).ravel(), 1.0)


def test_time_scaled_slows_down_exactly():
    traj = parameterize(_paths(1, 7)[0]).trajectory
    slow = traj.time_scaled(2.0)
    assert slow.duration == pytest.approx(2 * traj.duration)
    t = np.linspace(0, traj.duration, 50)
    np.testing.assert_allclose(slow.value(2 * t), traj.value(t), atol=1e-12)
    np.testing.assert_allclose(slow.velocity(2 * t), traj.velocity(t) / 2, atol=1e-12)
    np.testing.assert_allclose(slow.acceleration(2 * t), traj.acceleration(t) / 4, atol=1e-9)


def test_duplicate_waypoints_are_removed_with_a_note():
    a, b, c = np.zeros(6), np.full(6, 0.5), np.full(6, 1.0)
    wp = np.array([a, a, b, b + 1e-8, c, c])
    res = parameterize(wp)
    assert res.reason is TimingReason.TOPPRA
    assert TimingNote.DEDUPLICATED_WAYPOINTS in res.notes
    assert res.waypoints.shape == (3, 6)
    np.testing.assert_array_equal(res.waypoints[-1], c)
    _assert_good(res, np.array([a, b, c]))
    clean = parameterize(np.array([a, b, c]))
    assert TimingNote.DEDUPLICATED_WAYPOINTS not in clean.notes
    assert res.duration == pytest.approx(clean.duration, rel=1e-6)


def test_dedupe_keeps_first_and_exact_last():
    q = np.array([[0.0], [1e-9], [1.0], [1.0 + 1e-9]])
    out = dedupe_waypoints(q, 1e-6)
    np.testing.assert_array_equal(out, [[0.0], [1.0 + 1e-9]])
    assert dedupe_waypoints(q, 0.0).shape == (4, 1)


@pytest.mark.parametrize(
    "wp, deduped",
    [
        (np.full((1, 6), 0.3), False),
        (np.full((4, 6), 0.3), True),
        (np.vstack([np.zeros(6), np.full(6, 1e-8)]), True),
    ],
)
def test_single_point_gives_stationary_trajectory(wp, deduped):
    res = parameterize(wp)
    assert res.reason is TimingReason.STATIONARY
    assert (TimingNote.DEDUPLICATED_WAYPOINTS in res.notes) is deduped
    assert res.duration == 0.0
    assert res.trajectory.value(np.array([0.0, 1.0])).shape == (2, 6)
    np.testing.assert_allclose(res.trajectory.value(5.0), wp[0])
    np.testing.assert_array_equal(res.trajectory.velocity(0.0), 0.0)


def test_toppra_failure_retries_on_denser_grid(monkeypatch):
    real = tp.toppra_profile
    calls = []

    def fail_first(spline, grid, vel, acc, extra=()):
        calls.append(grid.size)
        if len(calls) == 1:
            return None, TimingNote.TOPPRA_FAILED, "toppra: no solution (injected)"
        return real(spline, grid, vel, acc, extra)

    monkeypatch.setattr(tp, "toppra_profile", fail_first)
    wp = _paths(1, 8)[0]
    res = parameterize(wp, dense_factor=3)
    assert res.reason is TimingReason.TOPPRA_DENSE_GRID
    assert TimingNote.TOPPRA_FAILED in res.notes
    assert calls[1] > 2.5 * calls[0]
    _assert_good(res, wp)


def _always_fail(*args):
    return None, TimingNote.TOPPRA_FAILED, "failed (injected)"


def test_toppra_failure_falls_back_to_trapezoid_within_limits(monkeypatch):
    monkeypatch.setattr(tp, "toppra_profile", _always_fail)
    for wp in _paths(4, 9):
        res = parameterize(wp)
        assert res.reason is TimingReason.TRAPEZOIDAL_FALLBACK
        assert not res.time_optimal
        assert TimingNote.TOPPRA_FAILED in res.notes
        # The trapezoid is within limits by construction: at most the check margin is added.
        assert res.time_scale <= 1.0 + 2 * CHECK_MARGIN
        _assert_good(res, wp)
        monkeypatch.undo()
        optimal = parameterize(wp)
        monkeypatch.setattr(tp, "toppra_profile", _always_fail)
        assert res.duration >= optimal.duration


@pytest.mark.parametrize("seed", [12, 13])
def test_trapezoid_profile_is_within_limits_by_construction(seed):
    from scipy.interpolate import CubicSpline

    vel = np.array([3.0, 3.0, 3.0, 2.0, 2.0, 1.0])
    acc = np.array([5.0, 4.0, 3.0, 2.0, 8.0, 8.0])
    for wp in _paths(3, seed):
        ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
        spline = CubicSpline(ss, wp)
        grid, sd = trapezoid_profile(spline, vel, acc)
        traj = tp.compose_trajectory(spline, grid, sd)
        rv, ra = limit_ratios(traj, vel, acc, rate_hz=2000.0, points_per_segment=21)
        assert rv <= 1.0 + 1e-9
        assert ra <= 1.0 + 1e-9
        assert max(rv, ra) > 0.3  # not absurdly slow either
        np.testing.assert_allclose(traj.end_position, wp[-1], atol=1e-9)


def test_stalled_path_velocity_is_detected_and_handled(monkeypatch):
    import toppra.algorithm as algo

    real = algo.TOPPRA.compute_parameterization

    def stall(self, sd_start, sd_end, return_data=False):
        sdd, sd, v = real(self, sd_start, sd_end)
        sd = sd.copy()
        sd[len(sd) // 2 : len(sd) // 2 + 2] = 0.0  # two consecutive zeros inside the path
        return sdd, sd, v

    monkeypatch.setattr(algo.TOPPRA, "compute_parameterization", stall)
    wp = _paths(1, 10)[0]
    res = parameterize(wp)
    assert TimingNote.PATH_VELOCITY_STALLED in res.notes
    assert res.reason is TimingReason.TRAPEZOIDAL_FALLBACK
    assert np.all(np.isfinite(res.trajectory.breaks))
    _assert_good(res, wp)


def test_spline_leaving_joint_limits_is_noted():
    wp = np.zeros((3, 6))
    wp[:, 0] = [0.0, 1.0, 1.0]
    wp[:, 1] = [0.0, 0.0, 1.0]  # the spline of joint 0 peaks at 1.125 between waypoints
    lower, upper = np.full(6, -2.0), np.full(6, 1.0)
    res = parameterize(wp, joint_limits=(lower, upper))
    assert TimingNote.LEAVES_JOINT_LIMITS in res.notes
    inside = parameterize(wp, joint_limits=(lower, np.full(6, 2.0)))
    assert TimingNote.LEAVES_JOINT_LIMITS not in inside.notes


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"path_q": np.zeros(6)}, r"shape \(M, n\)"),
        ({"path_q": np.zeros((0, 6))}, r"M >= 1"),
        ({"path_q": [[0, 0, 0, 0, 0, 0], [1, 1, 1, np.nan, 1, 1]]}, r"waypoints \[1\]"),
        ({"path_q": [[0.0] * 6, [np.inf] * 6]}, "finite"),
        ({"path_q": [["a"] * 6]}, "numeric"),
        ({"vel_limits": 0.0}, r"vel_limits must be finite and > 0"),
        ({"vel_limits": [1.0] * 5}, r"shape \(6,\)"),
        ({"acc_limits": -1.0}, r"acc_limits must be finite and > 0"),
        ({"acc_limits": [1, 1, 1, 1, 1, np.nan]}, "acc_limits"),
        ({"joint_limits": (np.zeros(6), np.full(6, 0.5))}, r"waypoint 1 joint 0 is 1 rad"),
        ({"joint_limits": (np.zeros(5), np.ones(5))}, r"shape \(6,\)"),
        ({"joint_limits": (np.ones(6), np.zeros(6))}, "lower <= upper"),
        ({"joint_limits": np.ones(6)}, "pair"),
        ({"grid_intervals": 1}, "grid_intervals"),
        ({"dense_factor": 1.5}, "dense_factor"),
        ({"dedupe_tol": -1.0}, "dedupe tolerance"),
    ],
)
def test_bad_inputs_raise_with_messages(kwargs, match):
    args = {"path_q": np.array([np.zeros(6), np.ones(6)])}
    args.update(kwargs)
    path = args.pop("path_q")
    with pytest.raises(TimingInputError, match=match):
        parameterize(path, **args)


def test_error_types():
    assert issubclass(TimingInputError, TimingError)
    assert issubclass(TimingInputError, ValueError)
    with pytest.raises(TimingInputError, match="shape"):
        JointTrajectory([0.0, 1.0], np.zeros((2, 1, 6)))
    with pytest.raises(TimingInputError, match="start at 0"):
        JointTrajectory([1.0, 2.0], np.zeros((1, 1, 6)))
    traj = JointTrajectory.stationary(np.zeros(6), 1.0)
    with pytest.raises(TimingInputError, match="scalar or shape"):
        traj.value(np.zeros((2, 2)))
    with pytest.raises(TimingInputError, match="factor"):
        traj.time_scaled(0.0)


def test_polyline_interpolation_stops_at_each_waypoint_time_optimally():
    wp = np.array([[0.0, 0, 0, 0, 0, 0], [2.0, 1.0, 0, 0, 0, 0], [2.0, 1.0, 0.2, 0, 0, 0]])
    res = parameterize(wp, interpolation="polyline")
    assert res.reason is TimingReason.POLYLINE
    _assert_good(res, wp)
    traj = res.trajectory
    # Segment 1 moves joints 0 and 1 by (2, 1): joint 0 is the bottleneck; its move is a
    # trapezoid with v = pi, a = 5 (it cruises: 2 rad > pi^2 / 5): T = 2/pi + pi/5.
    t1 = 2.0 / math.pi + math.pi / 5.0
    # Segment 2 moves joint 2 by 0.2 rad: triangular, T = 2 sqrt(0.2 / 5).
    t2 = 2.0 * math.sqrt(0.2 / 5.0)
    assert traj.duration == pytest.approx(t1 + t2, rel=1e-8)
    np.testing.assert_allclose(traj.value(t1), wp[1], atol=1e-8)
    np.testing.assert_allclose(traj.velocity(t1), 0.0, atol=1e-7)
    # Straight in joint space: joint 1 is always half of joint 0 during segment 1.
    t = np.linspace(0.0, t1, 100)
    q = traj.value(t)
    np.testing.assert_allclose(q[:, 1], 0.5 * q[:, 0], atol=1e-12)
    with pytest.raises(TimingInputError, match="'spline' or 'polyline'"):
        parameterize(wp, interpolation="linear")


def test_ill_conditioned_spline_falls_back_to_straight_segments():
    # Two near-duplicate waypoints (about 2e-5 rad apart, above the dedupe tolerance) at a
    # turn make the not-a-knot spline swing very far (|dq/ds| ~ 1e5): straight segments.
    wp = np.array(
        [
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [-1.2, 0.0, 1.6, 0.0, 0.0, 1.1],
            [-1.2 + 1e-5, 1e-5, 1.6, 0.0, 0.0, 1.1 - 1e-5],
            [-1.2 + 1e-5, 2e-5, 1.6 + 1e-5, 0.0, 0.0, 1.1],
            [0.3, 0.9, 1.0, 0.0, 0.0, 0.2],
            [0.9, 0.1, 0.5, 0.0, 0.0, 1.2],
        ]
    )
    res = parameterize(wp)
    assert TimingNote.ILL_CONDITIONED_SPLINE in res.notes
    assert res.reason is TimingReason.POLYLINE
    _assert_good(res, wp)
    assert res.duration < 10.0
    # Well-spaced waypoints keep the spline.
    ok = parameterize(wp[[0, 1, 4, 5]])
    assert ok.reason is TimingReason.TOPPRA


def test_limit_ratios_refinement_finds_peaks_between_samples():
    # One segment with qd(t) = 4 t (1 - t): peak 1 at t = 0.5, which 2 samples miss.
    c = np.zeros((1, 4, 1))
    c[0, 2, 0] = 2.0
    c[0, 3, 0] = -4.0 / 3.0
    traj = JointTrajectory([0.0, 1.0], c)
    coarse, _ = limit_ratios(traj, 1.0, 100.0, rate_hz=None, points_per_segment=2, refine_points=0)
    fine, _ = limit_ratios(traj, 1.0, 100.0, rate_hz=None, points_per_segment=2)
    assert coarse == pytest.approx(0.0, abs=1e-12)  # both ends at rest
    assert fine == pytest.approx(1.0, abs=1e-12)  # refined 33 points include t = 0.5


@settings(max_examples=40, deadline=None, database=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(2, 7),
    log_step=st.floats(-6.0, 0.5),
    vel=st.floats(0.1, 6.0),
    acc=st.floats(0.1, 40.0),
)
def test_property_any_path_is_timed_within_limits(seed, m, log_step, vel, acc):
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 10.0**log_step, (m - 1, 6))
    steps[rng.random(m - 1) < 0.25] = 0.0  # exact duplicates
    wp = np.vstack([np.zeros(6), np.cumsum(steps, axis=0)])
    res = parameterize(wp, vel, acc)
    traj = res.trajectory
    rv, ra = limit_ratios(traj, vel, acc, rate_hz=1000.0)
    assert rv <= 1.0 + TOL and ra <= 1.0 + TOL, (rv, ra, res.reason, res.attempts)
    np.testing.assert_allclose(traj.value(0.0), wp[0], atol=1e-12)
    np.testing.assert_allclose(traj.end_position, res.waypoints[-1], atol=1e-9)
    assert np.linalg.norm(res.waypoints[-1] - wp[-1]) <= 1e-6
    np.testing.assert_allclose(traj.velocity(traj.duration), 0.0, atol=1e-9)


def test_error_inside_toppra_falls_back(monkeypatch):
    import toppra.algorithm as algo

    def boom(self, sd_start, sd_end, return_data=False):
        raise ValueError("injected solver error")

    monkeypatch.setattr(algo.TOPPRA, "compute_parameterization", boom)
    wp = _paths(1, 14)[0]
    res = parameterize(wp)
    assert res.reason is TimingReason.TRAPEZOIDAL_FALLBACK
    assert TimingNote.TOPPRA_FAILED in res.notes
    assert any("injected solver error" in a for a in res.attempts)
    _assert_good(res, wp)


def test_velocity_bound_holds_between_gridpoints_before_any_slow_down():
    # A reversal right after two waypoints 1.5e-6 rad apart: |q'| peaks between gridpoints.
    # The interval velocity constraint bounds sd by the largest |q'| over each interval, so
    # TOPP-RA's profile itself meets the velocity limit everywhere (no uniform slow-down).
    wp = np.zeros((5, 6))
    wp[:, 2] = [0.0, 1.4007607457832454, 1.741561312154305, 1.7415628397573182, 0.5534583]
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    spline = tp.chord_spline(ss, wp)
    grid = path_grid(ss, 100)
    vel, acc = np.full(6, 0.01), np.full(6, 1.0)
    sd, failure, _ = tp.toppra_profile(spline, grid, vel, acc)
    assert failure is None
    rv, _ = limit_ratios(tp.compose_trajectory(spline, grid, sd), vel, acc, 1000.0, 9, 65)
    assert rv <= 1.0 + 1e-9
    assert rv > 0.99
    res = parameterize(wp, vel, acc)
    assert res.time_scale <= 1.0 + 2 * CHECK_MARGIN
