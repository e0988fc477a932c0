"""Tests of the closed-form UR5e kinematics in planning.kinematics.ur5e."""

from __future__ import annotations

import ast
import dataclasses
import math
import pathlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import planning
from planning import (
    UR5E,
    IKStatus,
    InvalidInputError,
    PlanningError,
    SelectionReason,
    Singularity,
    UR5eDH,
    X_BaseLink_DHBase,
    fk,
    fk_base_link,
    ik,
    ik_base_link,
    jacobian,
    jacobian_base_link,
    select_nearest,
    select_nearest_batch,
)

TWO_PI = 2 * math.pi
LIM = UR5E.q_limits


def wrap(x):
    return np.remainder(np.asarray(x) + math.pi, TWO_PI) - math.pi


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(LIM[:, 0], LIM[:, 1], size=(n, 6))


def reference_fk(q) -> np.ndarray:
    """Textbook standard-DH product, written with scalars, independent of the module."""
    d = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
    a = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
    alpha = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]
    T = np.eye(4)
    for i in range(6):
        ct, st_ = math.cos(q[i]), math.sin(q[i])
        ca, sa = math.cos(alpha[i]), math.sin(alpha[i])
        A = np.array(
            [
                [ct, -st_ * ca, st_ * sa, a[i] * ct],
                [st_, ct * ca, -ct * sa, a[i] * st_],
                [0.0, sa, ca, d[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        T = T @ A
    return T


def singularity_distance(q) -> float:
    """min(|sin q3|, |sin q5|, |a2 c2 + a3 c23 + d5 s234| / 1 m): distance to the three
    singularities of the UR arm (elbow, wrist, shoulder)."""
    d = UR5E
    shoulder = abs(
        d.a2 * math.cos(q[1]) + d.a3 * math.cos(q[1] + q[2]) + d.d5 * math.sin(q[1] + q[2] + q[3])
    )
    return min(abs(math.sin(q[2])), abs(math.sin(q[4])), shoulder)


def rot(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def make_tool() -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = rot([0.3, -1.0, 0.2], 0.7)
    X[:3, 3] = [0.01, -0.02, 0.15]
    return X


def contains_modulo_2pi(solutions: np.ndarray, q: np.ndarray, tol: float = 1e-7) -> bool:
    return bool(np.any(np.all(np.abs(wrap(solutions - q)) < tol, axis=1)))


def assert_roundtrip(result, X, tool=None, tol=1e-9):
    pose_of = np.nonzero(result.valid)[0]
    assert pose_of.size > 0
    err = np.abs(fk(result.q[result.valid], tool) - X[pose_of])
    assert err.max() < tol, f"max |FK(IK(X)) - X| = {err.max():.3e}"


# ---------------------------------------------------------------------------------------------
# Parameters and the package boundary
# ---------------------------------------------------------------------------------------------


def test_dh_parameters_are_the_ur5e_values():
    assert (UR5E.d1, UR5E.a2, UR5E.a3, UR5E.d4, UR5E.d5, UR5E.d6) == (
        0.1625,
        -0.425,
        -0.3922,
        0.1333,
        0.0997,
        0.0996,
    )
    np.testing.assert_allclose(UR5E.alpha, [math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0])
    np.testing.assert_allclose(UR5E.q_limits[:, 1], [TWO_PI, TWO_PI, math.pi] + [TWO_PI] * 3)
    np.testing.assert_allclose(UR5E.q_limits[:, 0], -UR5E.q_limits[:, 1])
    np.testing.assert_allclose(UR5E.v_max, [math.pi] * 6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        UR5E.d1 = 0.2  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"alpha": (0.0,) * 6}, "alpha"),
        ({"q_lower": (1.0,) * 6, "q_upper": (0.0,) * 6}, "q_lower must be below"),
        ({"d4": 0.0}, "d4"),
        ({"a2": float("nan")}, "a2"),
        ({"v_max": (1.0,) * 5}, "v_max"),
    ],
)
def test_dh_rejects_bad_parameters(kwargs, fragment):
    with pytest.raises(InvalidInputError, match=fragment):
        UR5eDH(**kwargs)


def test_planning_does_not_import_station_or_perception():
    root = pathlib.Path(planning.__file__).parent
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] not in ("station", "perception"), (path, name)


def test_errors_are_typed():
    assert issubclass(InvalidInputError, PlanningError)
    assert issubclass(InvalidInputError, ValueError)


# ---------------------------------------------------------------------------------------------
# Forward kinematics and Jacobian
# ---------------------------------------------------------------------------------------------


def test_fk_zero_configuration():
    X = fk(np.zeros(6))
    # Stretched arm along -x of the DH base; flange z along -y of the base.
    np.testing.assert_allclose(X[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    np.testing.assert_allclose(X[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)
    Xb = fk_base_link(np.zeros(6))
    np.testing.assert_allclose(Xb[:3, 3], [0.8172, 0.2329, 0.0628], atol=1e-12)


def test_fk_matches_reference_and_shapes():
    rng = np.random.default_rng(3)
    q = random_q(rng, 20)
    X = fk(q)
    assert X.shape == (20, 4, 4)
    for i in range(20):
        np.testing.assert_allclose(X[i], reference_fk(q[i]), atol=1e-13)
        single = fk(q[i])
        assert single.shape == (4, 4)
        np.testing.assert_allclose(single, X[i], atol=1e-15)
    tool = make_tool()
    np.testing.assert_allclose(fk(q, tool), X @ tool, atol=1e-14)
    assert fk(np.zeros((0, 6))).shape == (0, 4, 4)


def _fd_jacobian(q, tool=None, h=1e-6):
    J = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Xp, Xm = fk(q + dq, tool), fk(q - dq, tool)
        R = fk(q, tool)[:3, :3]
        W = (Xp[:3, :3] - Xm[:3, :3]) / (2 * h) @ R.T  # skew(omega)
        J[:3, i] = [W[2, 1], W[0, 2], W[1, 0]]
        J[3:, i] = (Xp[:3, 3] - Xm[:3, 3]) / (2 * h)
    return J


@pytest.mark.parametrize("with_tool", [False, True])
def test_jacobian_matches_finite_differences(with_tool):
    rng = np.random.default_rng(4)
    tool = make_tool() if with_tool else None
    q = random_q(rng, 10)
    J = jacobian(q, tool)
    assert J.shape == (10, 6, 6)
    for i in range(10):
        np.testing.assert_allclose(J[i], _fd_jacobian(q[i], tool), atol=1e-7)
        np.testing.assert_allclose(jacobian(q[i], tool), J[i], atol=1e-15)


def test_jacobian_base_link_rotates_rows():
    rng = np.random.default_rng(5)
    q = random_q(rng, 1)[0]
    Jd = jacobian(q)
    Jb = jacobian_base_link(q)
    np.testing.assert_allclose(Jb[:3], -Jd[:3] * np.array([[1], [1], [-1]]), atol=1e-15)
    np.testing.assert_allclose(Jb[3:], -Jd[3:] * np.array([[1], [1], [-1]]), atol=1e-15)
    # Finite differences of fk_base_link give the same Jacobian.
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        v = (fk_base_link(q + dq)[:3, 3] - fk_base_link(q - dq)[:3, 3]) / (2 * h)
        np.testing.assert_allclose(Jb[3:, i], v, atol=1e-7)


# ---------------------------------------------------------------------------------------------
# IK: round trips, branches, twins
# ---------------------------------------------------------------------------------------------

q_strategy = arrays(
    np.float64,
    (6,),
    elements=st.floats(-math.pi, math.pi, allow_nan=False, allow_infinity=False),
).map(lambda q: q * np.array([2, 2, 1, 2, 2, 2]))


@settings(max_examples=150, deadline=None)
@given(q=q_strategy)
def test_ik_roundtrip_random_configurations(q):
    X = fk(q)
    res = ik(X)
    sols = res.solutions(0)
    assert res.single and len(res) == 1
    assert res.status[0].has_solutions
    assert sols.shape[0] == res.n_solutions[0] > 0
    # Every returned solution reaches the pose.
    err = np.abs(fk(sols) - X).max()
    assert err < 1e-9, err
    # All inside the limits.
    assert np.all(sols >= LIM[:, 0]) and np.all(sols <= LIM[:, 1])
    if singularity_distance(q) > 1e-4:
        # The sampled configuration is among the solutions, up to 2 pi ...
        assert contains_modulo_2pi(sols, q)
        # ... and exactly, since every in-limit twin is returned.
        assert np.any(np.all(np.abs(sols - q) < 1e-7, axis=1))
        assert res.status[0] == IKStatus.OK
    # (At a singularity the joints are ill-conditioned or, at the wrist, not unique; the
    # dedicated singularity tests below cover those poses.)


def test_ik_batch_roundtrip_and_structure():
    rng = np.random.default_rng(7)
    q = random_q(rng, 500)
    X = fk(q)
    res = ik(X)
    assert res.q.shape[0] == 500 and res.q.shape[2] == 6
    assert np.all(res.success)
    assert_roundtrip(res, X)
    # Padding is NaN, valid entries form a prefix.
    assert np.all(np.isnan(res.q[~res.valid]))
    assert np.all(np.isfinite(res.q[res.valid]))
    assert np.all(np.diff(res.valid.astype(int), axis=1) <= 0)
    assert np.all(res.branch[~res.valid] == -1)
    assert np.all((res.branch[res.valid] >= 0) & (res.branch[res.valid] < 8))
    # Branch order is non-decreasing within each pose.
    b = np.where(res.valid, res.branch, 127)
    assert np.all(np.diff(b, axis=1) >= 0)
    # The sampled q is found exactly (twins included).
    found = np.any(np.all(np.abs(res.q - q[:, None, :]) < 1e-7, axis=2) & res.valid, axis=1)
    assert np.all(found)


def test_branches_follow_the_documented_sign_conventions():
    rng = np.random.default_rng(8)
    q = random_q(rng, 300)
    res = ik(fk(q), include_twins=False)
    qv = res.q[res.valid]
    br = res.branch[res.valid]
    wrist_neg = (br >> 1) & 1
    elbow_neg = br & 1
    assert np.all(np.where(wrist_neg == 1, np.sin(qv[:, 4]) <= 1e-12, np.sin(qv[:, 4]) >= -1e-12))
    assert np.all(np.where(elbow_neg == 1, np.sin(qv[:, 2]) <= 1e-12, np.sin(qv[:, 2]) >= -1e-12))
    # Shoulder bit: sign of cos(q1 - phi), phi the azimuth of the wrist point.
    X = fk(qv)
    p5 = X[:, :3, 3] - UR5E.d6 * X[:, :3, 2]
    phi = np.arctan2(p5[:, 1], p5[:, 0])
    shoulder_neg = (br >> 2) & 1
    cos_rel = np.cos(qv[:, 0] - phi)
    assert np.all(np.where(shoulder_neg == 1, cos_rel <= 1e-9, cos_rel >= -1e-9))
    # One solution per branch, no duplicates of a branch within a pose.
    for i in range(len(res)):
        branches = res.branch[i, res.valid[i]]
        assert len(set(branches.tolist())) == branches.size


WIDE_LIMITS = LIM.copy()
WIDE_LIMITS[5] = [-4 * math.pi, 4 * math.pi]
WIDE_LIMITS[0] = [0.0, TWO_PI]
WIDE_LIMITS[2] = [-2.5, 2.5]


@pytest.mark.parametrize("lim", [LIM, WIDE_LIMITS], ids=["default", "custom"])
def test_twins_are_exactly_the_in_limit_2pi_shifts(lim):
    rng = np.random.default_rng(9)
    q = random_q(rng, 40)
    q[:, 0] = np.abs(q[:, 0])
    q[:, 2] = np.clip(q[:, 2], -2.5, 2.5)
    res = ik(fk(q), q_limits=lim)
    base = ik(fk(q), q_limits=lim, include_twins=False)
    for i in range(40):
        sols = res.solutions(i)
        assert contains_modulo_2pi(sols, q[i])
        # Expected, in the documented order: analytic branch, then the cartesian product of
        # each joint's in-limit shifts (joint 1 slowest, shifts ascending).
        expected = []
        for b in range(8):
            if not res.branch_reachable[i, b]:
                continue
            options = []
            for j in range(6):
                v = res.q_branches[i, b, j] + TWO_PI * np.arange(-3, 4)
                options.append(v[(v >= lim[j, 0]) & (v <= lim[j, 1])])
            grid = np.stack(np.meshgrid(*options, indexing="ij"), axis=-1).reshape(-1, 6)
            expected.append(grid)
        expected = np.concatenate(expected)
        assert sols.shape == expected.shape
        np.testing.assert_allclose(sols, expected, atol=1e-12)
        # Without twins: per reachable branch (those with an in-limit value of every joint),
        # the in-limit value with the smallest shift.
        one = base.solutions(i)
        shift = (one - base.q_branches[i][base.branch[i, base.valid[i]]]) / TWO_PI
        np.testing.assert_allclose(shift, np.round(shift), atol=1e-12)
        for row, b in zip(one, base.branch[i, base.valid[i]], strict=True):
            for j in range(6):
                v = res.q_branches[i, b, j] + TWO_PI * np.arange(-3, 4)
                ok = v[(v >= lim[j, 0]) & (v <= lim[j, 1])]
                assert row[j] == pytest.approx(ok[np.argmin(np.abs(ok - res.q_branches[i, b, j]))])
        assert np.all(one >= lim[:, 0]) and np.all(one <= lim[:, 1])


def test_ik_with_tool_offset():
    rng = np.random.default_rng(10)
    tool = make_tool()
    q = random_q(rng, 100)
    X = fk(q, tool)
    res = ik(X, tool=tool)
    assert np.all(res.success)
    assert_roundtrip(res, X, tool=tool)
    for i in range(100):
        assert contains_modulo_2pi(res.solutions(i), q[i])


def test_custom_joint_limits_are_respected():
    rng = np.random.default_rng(11)
    q = random_q(rng, 200)
    q[:, 0] = rng.uniform(-1.0, 1.0, 200)
    lim = LIM.copy()
    lim[0] = [-1.0, 1.0]
    lim[4] = [0.0, math.pi]
    res = ik(fk(q), q_limits=lim)
    qv = res.q[res.valid]
    assert np.all(qv >= lim[:, 0]) and np.all(qv <= lim[:, 1])
    inside = (q[:, 4] >= 0) & (q[:, 4] <= math.pi)
    for i in np.flatnonzero(inside):
        assert contains_modulo_2pi(res.solutions(i), q[i])
    # A pose whose solutions all fall outside tight limits.
    tight = np.column_stack([np.full(6, 0.5), np.full(6, 0.5001)])
    X = fk(np.array([0.1, -1.0, 1.2, -0.5, 1.0, 0.3]))
    out = ik(X, q_limits=tight)
    assert out.status == (IKStatus.OUTSIDE_JOINT_LIMITS,)
    assert out.n_solutions[0] == 0
    assert out.branch_reachable[0].any()


def test_vectorised_equals_per_pose_loop():
    rng = np.random.default_rng(12)
    q = random_q(rng, 60)
    q[10:15, 4] = 0.0  # wrist singular
    q[15:20, 2] = 0.0  # elbow singular
    X = fk(q)
    X[20:25, :3, 3] *= 10.0  # out of reach
    X[25, :3, 3] = [0.0, 0.0, 0.3]  # inside the shoulder cylinder
    batch = ik(X)
    assert {IKStatus.OK, IKStatus.WRIST_SINGULAR, IKStatus.ELBOW_SINGULAR} <= set(batch.status)
    assert IKStatus.OUT_OF_REACH in batch.status
    for i in range(60):
        one = ik(X[i])
        assert one.status[0] == batch.status[i]
        n = one.n_solutions[0]
        assert n == batch.n_solutions[i]
        np.testing.assert_allclose(batch.q[i, :n], one.q[0, :n], atol=1e-12, rtol=0)
        np.testing.assert_array_equal(batch.branch[i, :n], one.branch[0, :n])
        np.testing.assert_array_equal(batch.singularity[i, :n], one.singularity[0, :n])


def test_empty_batch():
    res = ik(np.zeros((0, 4, 4)))
    assert len(res) == 0 and res.q.shape == (0, 0, 6) and res.status == ()


# ---------------------------------------------------------------------------------------------
# Singular and unreachable poses
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("q5", [0.0, math.pi, -math.pi])
def test_wrist_singular_poses(q5):
    rng = np.random.default_rng(13)
    q = random_q(rng, 50)
    q[:, 4] = q5
    X = fk(q)
    res = ik(X)
    assert set(res.status) == {IKStatus.WRIST_SINGULAR}
    assert_roundtrip(res, X)
    flagged = res.valid & ((res.singularity & Singularity.WRIST) != 0)
    assert flagged.any(axis=1).all()
    assert np.all(np.abs(np.sin(res.q[flagged][:, 4])) < 1e-9)
    # Convention: q6 = q6_singular (0) up to 2 pi, unless the elbow cannot reach with it, in
    # which case the chosen q6 puts the elbow at its reach boundary.
    qf = res.q[flagged]
    at_conv = np.abs(wrap(qf[:, 5])) < 1e-12
    elbow = (res.singularity[flagged] & Singularity.ELBOW) != 0
    assert np.all(at_conv | elbow)
    assert at_conv.mean() > 0.5
    # At the singularity joints 2, 3, 4 and 6 turn about parallel axes, so the pose fixes
    # q2 + q3 + q4 + q6 (q2 + q3 + q4 - q6 at q5 = pi), not q6: some flagged solution with
    # the original q1 has the original sum, modulo 2 pi.
    for i in range(50):
        s = res.q[i][flagged[i]]
        sign = 1.0 if math.cos(q5) > 0 else -1.0
        combo = wrap(s[:, 1:4].sum(axis=1) + sign * s[:, 5] - (q[i, 1:4].sum() + sign * q[i, 5]))
        assert np.any((np.abs(combo) < 1e-6) & (np.abs(wrap(s[:, 0] - q[i, 0])) < 1e-6))


def test_wrist_singular_custom_convention():
    q = np.array([0.3, -1.2, 1.4, -0.7, 0.0, 2.0])
    X = fk(q)
    res = ik(X, q6_singular=0.7)
    assert res.status == (IKStatus.WRIST_SINGULAR,)
    flagged = res.valid[0] & ((res.singularity[0] & Singularity.WRIST) != 0)
    np.testing.assert_allclose(wrap(res.q[0, flagged, 5]), 0.7, atol=1e-12)
    assert_roundtrip(res, X[None])


def test_near_but_not_at_wrist_singularity_is_exact():
    q = np.array([0.3, -1.2, 1.4, -0.7, 1e-8, 2.0])
    X = fk(q)
    res = ik(X)
    assert res.status[0] == IKStatus.OK
    assert_roundtrip(res, X[None])
    assert contains_modulo_2pi(res.solutions(0), q, tol=1e-6)


@pytest.mark.parametrize(
    "q",
    [
        [-0.822596897, -5.75101329, 1e-9, 5.14048788, 1e-9, -1.21938043],
        [-2.42063626, 2.93527588, -1e-12, -2.20169974, 1e-9, -2.54278380],
        [0.3, -1.2, 0.0, -0.7, 1e-8, 2.0],
    ],
)
def test_near_wrist_singular_with_stretched_elbow_is_reachable(q):
    # q6 from atan2 is off by ~eps / |sin q5| here, which alone would put the stretched
    # elbow just out of reach; IK nudges q6 back and still reaches the pose. Near two
    # singularities at once the joints are ill-conditioned (q3 moves by ~sqrt(d5 * q6 error)),
    # so the original q is only matched loosely; the pose is matched tightly.
    q = np.array(q)
    X = fk(q)
    res = ik(X)
    assert res.status[0].has_solutions
    assert_roundtrip(res, X[None])
    assert contains_modulo_2pi(res.solutions(0), q, tol=1e-3)


def _shoulder_singular_q(q: np.ndarray) -> np.ndarray:
    """Move q2 so that a2 c2 + a3 c23 + d5 s234 = 0 (wrist point on the shoulder boundary)."""
    from scipy.optimize import brentq

    d = UR5E

    def f(q2):
        return d.a2 * math.cos(q2) + d.a3 * math.cos(q2 + q[2]) + d.d5 * math.sin(q2 + q[2] + q[3])

    grid = np.linspace(-math.pi, math.pi, 721)
    vals = [f(g) for g in grid]
    for k in range(720):
        if vals[k] * vals[k + 1] < 0:
            out = q.copy()
            out[1] = brentq(f, grid[k], grid[k + 1], xtol=1e-15, rtol=1e-15)
            return out
    raise AssertionError("no root")


def test_shoulder_singular_poses():
    rng = np.random.default_rng(14)
    qs = np.array([_shoulder_singular_q(q) for q in random_q(rng, 20)])
    assert np.all(np.abs(np.linalg.det(jacobian(qs))) < 1e-12)
    X = fk(qs)
    res = ik(X)
    assert set(res.status) == {IKStatus.SHOULDER_SINGULAR}
    assert_roundtrip(res, X)
    for i in range(20):
        assert contains_modulo_2pi(res.solutions(i), qs[i], tol=1e-6)


def test_elbow_singular_poses():
    rng = np.random.default_rng(15)
    q = random_q(rng, 20)
    q[:, 2] = 0.0
    X = fk(q)
    res = ik(X)
    assert set(res.status) == {IKStatus.ELBOW_SINGULAR}
    assert_roundtrip(res, X)


def test_regular_poses_are_not_flagged():
    rng = np.random.default_rng(16)
    q = random_q(rng, 200)
    ok = (np.abs(np.sin(q[:, 4])) > 1e-3) & (np.abs(np.sin(q[:, 2])) > 1e-3)
    res = ik(fk(q[ok]))
    assert set(res.status) == {IKStatus.OK}
    assert np.all(res.singularity[res.valid] == 0)


def test_out_of_reach_poses():
    rng = np.random.default_rng(17)
    X = np.tile(np.eye(4), (30, 1, 1))
    X[:, :3, :3] = [rot(rng.normal(size=3), rng.uniform(0, 3)) for _ in range(30)]
    directions = rng.normal(size=(30, 3))
    X[:, :3, 3] = 1.5 * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    res = ik(X)
    assert set(res.status) == {IKStatus.OUT_OF_REACH}
    assert np.all(res.n_solutions == 0)
    assert not res.branch_reachable.any()
    # Wrist point on the base axis: inside the d4 cylinder, unreachable.
    Xc = np.eye(4)
    Xc[:3, 3] = [0.0, 0.0, 0.3 + UR5E.d6]
    assert ik(Xc).status == (IKStatus.OUT_OF_REACH,)
    # Just beyond the stretched arm along the reach boundary.
    q = np.array([0.4, -0.3, 0.0, 0.2, 0.9, -0.1])
    X0 = fk(q)
    X1 = X0.copy()
    p5 = X0[:3, 3] - UR5E.d6 * X0[:3, 2]
    X1[:3, 3] += 1e-4 * (p5 - np.array([0, 0, UR5E.d1])) / np.linalg.norm(p5)
    assert ik(X1).status[0] in (IKStatus.OUT_OF_REACH, IKStatus.OK)
    assert ik(X0).status[0] == IKStatus.ELBOW_SINGULAR


# ---------------------------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(3, 3), (4,), (2, 3, 4), (4, 4, 2), ()])
def test_ik_rejects_wrong_shapes(shape):
    with pytest.raises(InvalidInputError, match=r"\(4, 4\) or \(N, 4, 4\)") as info:
        ik(np.zeros(shape))
    assert str(shape) in str(info.value)


def test_ik_rejects_bad_pose_contents_with_useful_messages():
    X = np.tile(fk(np.zeros(6)), (4, 1, 1))
    bad = X.copy()
    bad[2, 0, 3] = np.nan
    with pytest.raises(InvalidInputError, match=r"X_DT\[2\] has NaN or inf"):
        ik(bad)
    bad = X.copy()
    bad[1, :3, :3] *= 1.1
    with pytest.raises(InvalidInputError, match=r"X_DT\[1\].*not a proper rotation"):
        ik(bad)
    bad = X.copy()
    bad[3, :3, 0] *= -1  # reflection
    with pytest.raises(InvalidInputError, match=r"det = -1"):
        ik(bad)
    bad = X.copy()
    bad[0, 3, 0] = 1.0
    with pytest.raises(InvalidInputError, match=r"last row"):
        ik(bad)
    with pytest.raises(InvalidInputError, match="X_BT"):
        ik_base_link(np.full((4, 4), np.inf))
    with pytest.raises(InvalidInputError, match="on_invalid"):
        ik(X, on_invalid="ignore")
    with pytest.raises(InvalidInputError, match="type"):
        ik("not a pose")


def test_ik_flag_mode_marks_invalid_poses():
    rng = np.random.default_rng(18)
    q = random_q(rng, 5)
    X = fk(q)
    X[1, 0, 0] = np.nan
    X[3, :3, :3] *= 2.0
    res = ik(X, on_invalid="flag")
    assert res.status[1] == IKStatus.INVALID_INPUT
    assert res.status[3] == IKStatus.INVALID_INPUT
    assert res.n_solutions[1] == 0 and res.n_solutions[3] == 0
    for i in (0, 2, 4):
        assert res.status[i].has_solutions
        assert contains_modulo_2pi(res.solutions(i), q[i])


def test_other_argument_validation():
    X = fk(np.zeros(6))
    with pytest.raises(InvalidInputError, match=r"q_limits must have shape \(6, 2\)"):
        ik(X, q_limits=np.zeros((2, 6)))
    with pytest.raises(InvalidInputError, match="lower < upper"):
        ik(X, q_limits=np.column_stack([np.ones(6), np.zeros(6)]))
    with pytest.raises(InvalidInputError, match="tool"):
        ik(X, tool=np.eye(3))
    with pytest.raises(InvalidInputError, match="tool"):
        fk(np.zeros(6), tool=2 * np.eye(4))
    with pytest.raises(InvalidInputError, match=r"\(6,\) or \(N, 6\)"):
        fk(np.zeros(5))
    with pytest.raises(InvalidInputError, match="finite"):
        fk(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(InvalidInputError, match=r"\(6,\) or \(N, 6\)"):
        jacobian(np.zeros((3, 7)))
    with pytest.raises(InvalidInputError, match="wrist_singular_tol"):
        ik(X, wrist_singular_tol=-1.0)


def test_rigid_transform_inputs():
    pydrake_math = pytest.importorskip("pydrake.math")
    q = np.array([0.2, -1.1, 1.3, -0.4, 0.8, 0.1])
    X_BT = fk_base_link(q)
    res = ik_base_link(pydrake_math.RigidTransform(X_BT))
    assert contains_modulo_2pi(res.solutions(0), q)
    res2 = ik_base_link([pydrake_math.RigidTransform(X_BT)] * 3)
    assert len(res2) == 3 and np.all(res2.success)


# ---------------------------------------------------------------------------------------------
# base_link frame
# ---------------------------------------------------------------------------------------------


def test_base_link_frame():
    Rz = np.eye(4)
    Rz[:2, :2] = [[-1.0, 0.0], [0.0, -1.0]]
    np.testing.assert_array_equal(X_BaseLink_DHBase, Rz)
    assert not X_BaseLink_DHBase.flags.writeable
    rng = np.random.default_rng(19)
    q = random_q(rng, 50)
    tool = make_tool()
    X_BT = fk_base_link(q, tool)
    np.testing.assert_allclose(X_BT, X_BaseLink_DHBase @ fk(q, tool), atol=1e-15)
    res = ik_base_link(X_BT, tool=tool)
    assert np.all(res.success)
    pose_of = np.nonzero(res.valid)[0]
    assert np.abs(fk_base_link(res.q[res.valid], tool) - X_BT[pose_of]).max() < 1e-9
    for i in range(50):
        assert contains_modulo_2pi(res.solutions(i), q[i])
    # Solving the base_link pose as if it were a DH pose gives different joints.
    wrong = ik(X_BT, tool=tool)
    assert not all(
        contains_modulo_2pi(wrong.solutions(i), q[i]) for i in range(50) if wrong.success[i]
    )


# ---------------------------------------------------------------------------------------------
# Branch selection
# ---------------------------------------------------------------------------------------------


def _brute_force_nearest(sols, q_current, weights, lim, sing_margin, lim_margin):
    best, best_i = math.inf, -1
    for i, s in enumerate(sols):
        if abs(math.sin(s[4])) < sing_margin:
            continue
        if np.any(s < lim[:, 0] + lim_margin) or np.any(s > lim[:, 1] - lim_margin):
            continue
        c = math.sqrt(float(np.sum(weights * (s - q_current) ** 2)))
        if c < best:
            best, best_i = c, i
    return best_i, best


def test_select_nearest_matches_brute_force():
    rng = np.random.default_rng(20)
    q = random_q(rng, 30)
    res = ik(fk(q))
    weights = np.array([3.0, 2.0, 2.0, 1.0, 1.0, 0.5])
    for i in range(30):
        q_current = q[i] + rng.normal(scale=0.3, size=6)
        sel = select_nearest(res, q_current, weights=weights, pose_index=i)
        sols = res.solutions(i)
        bi, bc = _brute_force_nearest(sols, q_current, weights, LIM, 0.05, 0.02)
        assert sel.index == bi
        if bi >= 0:
            assert sel.ok and sel.reason == SelectionReason.OK
            np.testing.assert_array_equal(sel.q, sols[bi])
            assert sel.cost == pytest.approx(bc, rel=1e-12)


def test_select_nearest_recovers_current_configuration():
    q = np.array([0.5, -1.3, 1.1, -1.0, 1.2, 0.4])
    sel = select_nearest(ik(fk(q)), q)
    assert sel.ok
    np.testing.assert_allclose(sel.q, q, atol=1e-9)
    assert sel.cost < 1e-9


def test_select_nearest_weights_change_the_choice():
    sols = np.array([[0.0, 0, 0, 0, 1.0, 0], [0.0, 0, 0, 0, 1.0, 0]])
    sols[0, 0] = 1.0  # far in joint 1
    sols[1, 5] = 1.5  # farther in joint 6
    q0 = np.array([0.0, 0, 0, 0, 1.0, 0])
    assert select_nearest(sols, q0).index == 0
    assert select_nearest(sols, q0, weights=[10.0, 1, 1, 1, 1, 1]).index == 1


def test_select_nearest_rejections_and_reasons():
    q0 = np.zeros(6)
    near_sing = np.array([[0.1, -1.0, 1.0, 0.0, 0.01, 0.0], [0.2, -1.0, 1.0, 0.0, math.pi, 0.0]])
    sel = select_nearest(near_sing, q0)
    assert sel.reason == SelectionReason.NEAR_WRIST_SINGULARITY
    assert sel.index == -1 and np.all(np.isnan(sel.q)) and sel.cost == math.inf
    assert sel.n_near_singularity == 2
    near_lim = np.array([[TWO_PI - 0.001, -1.0, 1.0, 0.0, 1.0, 0.0]])
    assert select_nearest(near_lim, q0).reason == SelectionReason.NEAR_JOINT_LIMITS
    assert select_nearest(near_lim, q0, limit_margin=0.0).ok
    mixed = np.concatenate([near_sing, near_lim])
    assert select_nearest(mixed, q0).reason == SelectionReason.NEAR_SINGULARITY_OR_LIMITS
    assert select_nearest(np.zeros((0, 6)), q0).reason == SelectionReason.NO_SOLUTIONS
    far = np.eye(4)
    far[:3, 3] = [5.0, 0.0, 0.0]
    assert select_nearest(ik(far), q0).reason == SelectionReason.NO_SOLUTIONS
    # A far but clean solution wins over a near but singular one.
    both = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [2.0, -1.0, 1.0, 0.0, 1.0, 0.0]])
    assert select_nearest(both, q0).index == 1
    assert select_nearest(both, q0, singularity_margin=0.0).index == 0


def test_select_nearest_validation():
    q0 = np.zeros(6)
    with pytest.raises(InvalidInputError, match=r"\(K, 6\)"):
        select_nearest(np.zeros((3, 5)), q0)
    with pytest.raises(InvalidInputError, match="weights"):
        select_nearest(np.zeros((1, 6)), q0, weights=[1, 1, 1, 1, 1, -1])
    with pytest.raises(InvalidInputError, match="singularity_margin"):
        select_nearest(np.zeros((1, 6)), q0, singularity_margin=1.5)
    with pytest.raises(InvalidInputError, match="q_current"):
        select_nearest(np.zeros((1, 6)), np.zeros((2, 6)))
    with pytest.raises(InvalidInputError, match="pose_index"):
        select_nearest(ik(fk(q0)), q0, pose_index=3)


def test_select_nearest_batch_equals_single():
    rng = np.random.default_rng(21)
    q = random_q(rng, 40)
    q[5, 4] = 0.0
    X = fk(q)
    X[7, :3, 3] = [3.0, 0.0, 0.0]
    res = ik(X)
    q_current = q + rng.normal(scale=0.2, size=q.shape)
    batch = select_nearest_batch(res, q_current)
    assert batch.reason[7] == SelectionReason.NO_SOLUTIONS
    assert res.status[5] == IKStatus.WRIST_SINGULAR
    # The singular branches of pose 5 are skipped; a regular shoulder branch is chosen.
    assert batch.ok[5] and abs(math.sin(batch.q[5, 4])) >= 0.05
    only_singular = res.valid & ((res.singularity & Singularity.WRIST) != 0)
    masked = dataclasses.replace(res, valid=only_singular)
    assert select_nearest_batch(masked, q_current).reason[5] == (
        SelectionReason.NEAR_WRIST_SINGULARITY
    )
    for i in range(40):
        one = select_nearest(res, q_current[i], pose_index=i)
        assert one.index == batch.index[i]
        assert one.reason == batch.reason[i]
        if one.ok:
            np.testing.assert_array_equal(one.q, batch.q[i])
    shared = select_nearest_batch(res, q_current[0])
    assert shared.index.shape == (40,)


# ---------------------------------------------------------------------------------------------
# Cross-check against the Drake model (models/ur5e/ur5e.urdf, when present in the checkout)
# ---------------------------------------------------------------------------------------------

UR5E_URDF = pathlib.Path(__file__).resolve().parents[2] / "models" / "ur5e" / "ur5e.urdf"
UR5E_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


@pytest.mark.skipif(not UR5E_URDF.exists(), reason=f"{UR5E_URDF} is not in this checkout")
def test_fk_and_jacobian_match_the_drake_model():
    pytest.importorskip("pydrake")
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(file_name=str(UR5E_URDF))
    base = plant.GetFrameByName("base_link")
    tool0 = plant.GetFrameByName("tool0")
    plant.WeldFrames(plant.world_frame(), base)
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    joints = [plant.GetJointByName(name) for name in UR5E_JOINTS]
    columns = [j.position_start() for j in joints]
    rng = np.random.default_rng(22)
    for q in random_q(rng, 30):
        for joint, value in zip(joints, q, strict=True):
            joint.set_angle(ctx, value)
        X_BT = plant.CalcRelativeTransform(ctx, base, tool0).GetAsMatrix4()
        np.testing.assert_allclose(fk_base_link(q), X_BT, atol=1e-12)
        J = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kQDot, tool0, [0.0, 0.0, 0.0], base, base
        )
        np.testing.assert_allclose(jacobian_base_link(q), J[:, columns], atol=1e-12)
        assert contains_modulo_2pi(ik_base_link(X_BT).solutions(0), q)
