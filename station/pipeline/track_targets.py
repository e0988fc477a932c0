"""What the closed loop servoes to: its config (:class:`TrackConfig`), the best reachable grasp
of a frame (:func:`choose_grasp`), the object's track from its perceived centroids
(:func:`object_fit`, :func:`velocity_from`), the way round the object to a pre-grasp on
another side of it (:func:`around_object`), the object as the servo's look-ahead keeps off it
(:func:`grown_template`), what a close came to (:func:`close_verdict`) and what follows it
(:func:`after_close`). Used by ``station.pipeline.tracking``."""

from __future__ import annotations

import enum
import math

import numpy as np

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from planning import ArmCollisionChecker, UR5eArm
from station.errors import StationError
from station.pipeline.hold import gripper_holds
from station.pipeline.servo import rotation_error
from station.pipeline.track_config import TrackConfig

#: R -> R diag(1, -1, -1): the same parallel-jaw grasp turned half a turn about its approach.
FLIP = np.diag([1.0, -1.0, -1.0])
#: The opening's rate of change is measured over this last stretch of a close [s].
SETTLE_WINDOW = 0.1
#: A TCP nearer an object's centre than this share of the pre-grasp's distance from it is
#: among the object (:func:`around_object` backs it out first).
INSIDE = 0.8


class CloseVerdict(enum.Enum):
    """What a close came to so far (:func:`close_verdict`)."""

    WAIT = "wait"  # not yet decided: the fingers are still moving
    HELD = "held"  # the gripper holds something and its opening has settled
    FAILED = "failed"  # the fingers met, or never settled: nothing held to hand over


class AfterClose(enum.Enum):
    """What the closed loop does next after a step of a close (:func:`after_close`)."""

    WAIT = "wait"  # go on closing
    RETRY = "retry"  # open, back off to the pre-grasp and track again
    LIFT_HELD = "lift held"  # lift; a hand holding the object may let go
    LIFT_UNHELD = "lift unheld"  # lift to be judged (no retries left); nothing lets go


def object_fit(
    history: tuple[tuple[float, np.ndarray], ...], previous: np.ndarray
) -> tuple[tuple[float, np.ndarray], np.ndarray] | None:
    """((t_last, p at t_last), v): the least-squares line through the (time, centroid)
    samples, evaluated at the last sample; None without samples."""
    if not history:
        return None
    v = velocity_from(history, previous)
    t = np.array([h[0] for h in history])
    P = np.stack([h[1] for h in history])
    if len(history) < 2 or v is previous:
        return (float(t[-1]), P[-1]), v
    p_last = P.mean(axis=0) + v * (t[-1] - t.mean())
    return (float(t[-1]), p_last), v


def velocity_from(
    history: tuple[tuple[float, np.ndarray], ...], previous: np.ndarray
) -> np.ndarray:
    """(3,) velocity [m/s, W]: the slope of a least-squares line through the (time, centroid)
    samples; ``previous`` when fewer than two samples span time."""
    if len(history) < 2:
        return previous
    t = np.array([h[0] for h in history])
    P = np.stack([h[1] for h in history])
    dt = t - t.mean()
    den = float(dt @ dt)
    if den <= 1e-12:
        return previous
    v = dt @ (P - P.mean(axis=0)) / den
    return v if np.linalg.norm(v) < 1.0 else previous  # faster: a segmentation change


def choose_grasp(
    grasps_W: GraspSet,
    gripper: GripperSpec,
    arm: UR5eArm,
    q_now: np.ndarray,
    checker: ArmCollisionChecker | None,
    config: TrackConfig,
    previous: np.ndarray | None = None,
) -> tuple[np.ndarray, float] | None:
    """The best grasp to servo to: (X_WT (4, 4) TCP pose in W, score) or None.

    Of the ``candidates`` best-scored grasps, each in both turns about its approach (a
    parallel-jaw grasp is the same half a turn round); skipped when approaching from below, when
    the grasp or its pre-grasp has no IK solution within ``max_joint_step`` of ``q_now``, or
    when that configuration collides with the cell. Cost = -score (normalized to the best)
    + distance to ``previous`` (the tracked TCP pose, extrapolated) / ``continuity`` + the
    turn from ``previous``'s orientation / ``continuity_angle`` + the IK configuration's
    largest joint step / pi + the share of ``clearance`` the jaws' spare opening
    (``gripper.max_opening`` less the grasp's width) falls short of (a wide grasp leaves
    the fingers little room for the moving object's prediction error)."""
    if len(grasps_W) == 0:
        return None
    g = grasps_W.sorted_by_score()[: config.candidates]
    X_all = g.tcp_poses(gripper)
    keep, poses = [], []
    for i, X in enumerate(X_all):
        if X[2, 0] > config.max_approach_up:
            continue
        flipped = X.copy()
        flipped[:3, :3] = X[:3, :3] @ FLIP
        for Xt in (X, flipped):  # both turns; the joint step in the cost picks one
            pre = Xt.copy()
            pre[:3, 3] -= config.pregrasp_distance * Xt[:3, 0]
            keep.append(i)
            poses += [pre, Xt]
    if not keep:
        return None
    sol = arm.ik(np.stack(poses))
    top = float(max(g.scores.max(), 1e-9))
    best = None
    for k, i in enumerate(keep):
        steps = []
        for j in (2 * k, 2 * k + 1):
            Q = sol.solutions(j)
            if len(Q) == 0:
                break
            d = np.max(np.abs(Q - q_now), axis=1)
            m = int(np.argmin(d))
            if d[m] > config.max_joint_step or (
                checker is not None and not checker.config_free(Q[m])
            ):
                break
            steps.append(float(d[m]))
        if len(steps) < 2:
            continue
        X = poses[2 * k + 1]
        cost = -float(g.scores[i]) / top + max(steps) / math.pi
        if config.clearance > 0:
            spare = gripper.max_opening - float(g.widths[i])
            cost += max(0.0, config.clearance - spare) / config.clearance
        if previous is not None:
            cost += float(np.linalg.norm(X[:3, 3] - previous[:3, 3])) / config.continuity
            turn = float(np.linalg.norm(rotation_error(X[:3, :3], previous[:3, :3])))
            cost += turn / config.continuity_angle
        if best is None or cost < best[2]:
            best = (X, float(g.scores[i]), cost)
    return None if best is None else (best[0], best[1])


def register_translation(
    template: np.ndarray,
    points: np.ndarray,
    guess: np.ndarray,
    *,
    max_distance: float = 0.02,
    iterations: int = 15,
    min_points: int = 30,
) -> np.ndarray | None:
    """Where the object is when part of it is hidden: the translation p (3,) [m, W] that
    puts ``template`` ((M, 3) the object's points relative to its centroid, from a frame
    that showed all of it) onto the visible ``points`` ((N, 3) in W), by translation-only
    ICP from ``guess`` (the predicted centroid). Each visible point is matched to its
    nearest template point; pairs further apart than ``max_distance`` are left out; p moves
    by the mean residual until a step is under 0.1 mm. Matching the visible points into the
    whole template, the hidden part does not pull the estimate as it pulls a centroid.
    None when fewer than ``min_points`` pairs match."""
    from scipy.spatial import cKDTree

    template = np.asarray(template, float).reshape(-1, 3)
    points = np.asarray(points, float).reshape(-1, 3)
    if len(template) < 3 or len(points) < min_points:
        return None
    tree = cKDTree(template)
    p = np.asarray(guess, float).reshape(3).copy()
    for _ in range(iterations):
        d, idx = tree.query(points - p, distance_upper_bound=max_distance)
        ok = np.isfinite(d)
        if np.count_nonzero(ok) < min_points:
            return None
        step = np.mean(points[ok] - p - template[idx[ok]], axis=0)
        p += step
        if np.linalg.norm(step) < 1e-4:
            break
    return p


def close_verdict(
    widths: tuple[tuple[float, float], ...], force: float, waited: float, config: TrackConfig
) -> CloseVerdict:
    """Whether a close ``close_time`` or more ago holds the object, from the gripper alone.

    ``widths``: the (time [s], opening [m]) readings of the close, oldest first (at least
    the last ``SETTLE_WINDOW`` of it); ``force``: the squeeze now [N per finger];
    ``waited``: seconds past ``close_time`` [s]. ``HELD`` when the opening exceeds
    ``hold_min_width``, the force reaches ``hold_min_force`` and the opening changed slower
    than ``settle_rate`` over the last ``SETTLE_WINDOW`` (fingers that still close, on an
    object squeezed out between them, read a force but hold nothing); ``FAILED`` when the
    fingers met (the opening at or under ``hold_min_width``) or ``waited`` reached
    ``settle_time`` without a hold; else ``WAIT``."""
    if not widths:
        raise StationError("close_verdict needs the close's gripper readings (none given)")
    if not (math.isfinite(force) and math.isfinite(waited) and waited >= 0):
        raise StationError(f"close_verdict needs a finite force and waited >= 0, got "
                           f"{force!r}, {waited!r}")  # fmt: skip
    t_now, w_now = widths[-1]
    if w_now <= config.hold_min_width:
        return CloseVerdict.FAILED
    recent = [(t, w) for t, w in widths if t >= t_now - SETTLE_WINDOW - 1e-9]
    t0, w0 = recent[0]
    span = t_now - t0
    settled = span >= 0.5 * SETTLE_WINDOW and abs(w_now - w0) <= config.settle_rate * span
    if settled and gripper_holds(w_now, force, config.hold_min_width, config.hold_min_force):
        return CloseVerdict.HELD
    return CloseVerdict.FAILED if waited >= config.settle_time else CloseVerdict.WAIT


def after_close(
    widths: tuple[tuple[float, float], ...],
    force: float,
    since_close: float,
    closes: int,
    config: TrackConfig,
    hands_over: bool = True,
) -> AfterClose:
    """What follows a step of a close begun ``since_close`` [s] ago, the ``closes``-th of
    the trial (1 = the first), with the close's ``widths`` readings ((time s, opening m),
    oldest first) and the squeeze ``force`` now [N per finger].

    Before ``close_time``: ``WAIT``. Then, with ``hands_over`` (a hand that lets go only
    when asked), the :func:`close_verdict`: ``HELD`` lifts and the hand may let go, ``WAIT``
    waits; without (a belt: nothing to let go), any hold the gripper reads lifts and the
    lift judges it. A failed close is retried while ``closes`` <= ``retries``, else lifted
    to be judged (nothing lets go)."""
    if not widths:
        raise StationError("after_close needs the close's gripper readings (none given)")
    waited = since_close - config.close_time
    if waited < -1e-9:
        return AfterClose.WAIT
    if hands_over:
        verdict = close_verdict(widths, force, max(waited, 0.0), config)
    else:
        held = gripper_holds(widths[-1][1], force, config.hold_min_width, config.hold_min_force)
        verdict = CloseVerdict.HELD if held else CloseVerdict.FAILED
    if verdict is CloseVerdict.WAIT:
        return AfterClose.WAIT
    if verdict is CloseVerdict.HELD:
        return AfterClose.LIFT_HELD
    return AfterClose.RETRY if closes <= config.retries else AfterClose.LIFT_UNHELD


def grown_template(
    template: np.ndarray, centre: np.ndarray, margin: float, max_points: int
) -> np.ndarray:
    """The object as the servo's look-ahead keeps off it: about ``max_points`` of
    ``template`` ((M, 3) its points relative to its centroid [m]), each moved ``margin``
    [m] further out from the centroid, placed at ``centre`` (3,) [m, W]: (K, 3) points whose
    convex hull is the object's grown by about ``margin``."""
    P = np.asarray(template, float)
    c = np.asarray(centre, float)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0 or c.shape != (3,):
        raise StationError(
            f"grown_template needs (M, 3) points and a (3,) centre, got {P.shape}, {c.shape}"
        )
    if not (math.isfinite(margin) and margin >= 0 and max_points >= 1):
        raise StationError(
            f"grown_template needs margin >= 0 and max_points >= 1, got {margin}, {max_points}"
        )
    P = P[:: max(1, len(P) // int(max_points))]
    r = np.linalg.norm(P, axis=1, keepdims=True)
    return P + margin * P / np.maximum(r, 1e-9) + c


def around_object(
    X_tcp: np.ndarray, X_goal: np.ndarray, centre: np.ndarray, max_turn: float
) -> np.ndarray:
    """Where to servo next (a (4, 4) TCP pose in W) on the way from the TCP at ``X_tcp``
    (4, 4) to the pre-grasp ``X_goal`` (4, 4) without passing through the object round
    ``centre`` (3,) [m, W]. With rb the goal's distance from ``centre`` (its standoff):

    - ``X_goal`` itself when the straight way there keeps ``INSIDE`` rb from ``centre``, or
      the TCP already lies within ``max_turn`` [rad] of the goal as seen from ``centre``;
    - else, with the TCP nearer the centre than ``INSIDE`` rb (its fingers round the
      object, after a failed close): straight back along its own approach to rb, its
      orientation kept;
    - else ``X_goal``'s orientation at rb from ``centre``, turned ``max_turn`` from the TCP
      toward the goal: an arc at the pre-grasp's standoff, not the chord through the
      object.

    A moving object is not in the cell the servo's collision look-ahead knows, so the
    supervisor keeps the gripper off it while it picks a grasp."""
    X_tcp = np.asarray(X_tcp, float)
    X_goal = np.asarray(X_goal, float)
    centre = np.asarray(centre, float).reshape(3)
    if X_tcp.shape != (4, 4) or X_goal.shape != (4, 4):
        raise StationError(f"around_object needs (4, 4) poses, got {X_tcp.shape}, {X_goal.shape}")
    if not (math.isfinite(max_turn) and max_turn > 0):
        raise StationError(f"around_object needs max_turn > 0, got {max_turn!r}")
    a, b = X_tcp[:3, 3] - centre, X_goal[:3, 3] - centre
    ra, rb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if rb < 1e-9:
        return X_goal.copy()
    d = b - a  # the straight way, TCP to goal: its nearest point to the centre
    s = float(np.clip(-(a @ d) / max(float(d @ d), 1e-12), 0.0, 1.0))
    ub = b / rb
    ua = a / ra if ra > 1e-9 else -X_tcp[:3, 0]
    angle = math.atan2(float(np.linalg.norm(np.cross(ua, ub))), float(ua @ ub))
    if np.linalg.norm(a + s * d) >= INSIDE * rb or angle <= max_turn:
        return X_goal.copy()
    if ra < INSIDE * rb:
        X = X_tcp.copy()
        X[:3, 3] -= (rb - ra) * X_tcp[:3, 0]
        return X
    axis = np.cross(ua, ub)
    if np.linalg.norm(axis) < 1e-9:  # right behind the object: round any perpendicular
        axis = np.cross(ua, [1.0, 0.0, 0.0] if abs(ua[0]) < 0.9 else [0.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    # Rodrigues: ua turned max_turn about axis (perpendicular to ua)
    u = ua * math.cos(max_turn) + np.cross(axis, ua) * math.sin(max_turn)
    X = X_goal.copy()
    X[:3, 3] = centre + rb * u
    return X
