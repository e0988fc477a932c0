"""The closed loop's arm servo: differential IK toward a moving tool target under joint
velocity and acceleration limits, with a collision check ahead of the command.

``GraspServo`` is a ``LeafSystem`` with discrete state [q (6), v (6), a (6)] updated every
``ServoLimits.period``; it drives the station directly (``arm_desired_state`` and the
reference ``arm_desired_acceleration``), so its command is continuous in position and
velocity by construction and its acceleration is bounded.

Per update, with T the gripper TCP and the target X_WT* (t) = (R*, p* + v_ff (t - t_ref)):
  V* = [clip(k_rot log(R* R^T)), clip(k_lin (p* - p) + v_ff)]      (rad/s, m/s, in W)
  qdot* = J^T (J J^T + lambda^2 I)^-1 V*, scaled so every |qdot*_i| <= v_max_i
  v <- v + clip(qdot* - v, +-a_max dt);   q <- q + v dt (+ a dt^2 / 2)
and the move is refused (the arm brakes at a_max instead) when the configuration a short
look-ahead along v would collide with the cell (and what the checker was given besides: the
tracked object), or leave the joint limits; unless the arm is in collision already and the
move goes no deeper (it backs out of what came into it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from planning import ArmCollisionChecker, UR5eArm
from planning.kinematics.fk import jacobian_base_link
from planning.system_lifetime import weak_callback
from station.errors import StationError

N = 6


@dataclasses.dataclass(frozen=True)
class ServoLimits:
    """The servo's limits and gains (SI units).

    Attributes:
      period: update period [s].
      v_max: per-joint speed limit [rad/s] (the UR5e's rated 3.14 rad/s, derated).
      a_max: per-joint acceleration limit [rad/s^2].
      tool_speed: largest commanded TCP speed [m/s].
      tool_rate: largest commanded TCP angular speed [rad/s].
      k_lin: position gain [1/s]; k_rot: orientation gain [1/s].
      damping: the damped least squares' lambda [m].
      lookahead: seconds along the velocity whose configuration must be collision-free [s].
    """

    period: float = 0.01
    v_max: tuple[float, ...] = (1.5, 1.5, 1.5, 2.0, 2.0, 2.0)
    a_max: tuple[float, ...] = (4.0, 4.0, 4.0, 6.0, 6.0, 6.0)
    tool_speed: float = 0.35
    tool_rate: float = 1.2
    k_lin: float = 4.0
    k_rot: float = 3.0
    damping: float = 0.02
    lookahead: float = 0.15

    def __post_init__(self) -> None:
        for name in ("period", "tool_speed", "tool_rate", "k_lin", "k_rot", "lookahead"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise StationError(f"ServoLimits.{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise StationError(f"ServoLimits.damping must be >= 0, got {self.damping!r}")
        for name in ("v_max", "a_max"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (N,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise StationError(f"ServoLimits.{name} must be {N} numbers > 0, got {v!r}")


@dataclasses.dataclass(frozen=True)
class ServoTarget:
    """Where the servo drives the TCP: ``X_WT`` (4, 4) at time ``t_ref`` [s], moving with
    ``v_W`` (3,) [m/s] (a feed-forward the target is extrapolated with); ``None`` = stop."""

    X_WT: np.ndarray | None = None
    v_W: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    t_ref: float = 0.0

    def at(self, t: float) -> np.ndarray | None:
        """The target pose at time ``t``, or None."""
        if self.X_WT is None:
            return None
        X = np.array(self.X_WT, float)
        X[:3, 3] += self.v_W * (t - self.t_ref)
        return X

    def __deepcopy__(self, memo: dict) -> ServoTarget:
        return self  # immutable


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(3,) axis x angle of R_target R^T in W [rad] (the rotation that takes R to R_target)."""
    E = R_target @ R.T
    c = 0.5 * (np.trace(E) - 1.0)
    w = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    s = float(np.linalg.norm(w))  # sin(angle)
    angle = math.atan2(s, c)  # precise at small angles, unlike acos
    if s < 1e-6 and c < 0.0:
        # angle near pi: the axis from the symmetric part
        M = 0.5 * (E + np.eye(3))
        axis = M[:, int(np.argmax(np.diag(M)))]
        return angle * axis / np.linalg.norm(axis)
    if s < 1e-12:
        return w  # angle ~ 0: w = the small rotation vector itself
    return angle * w / s


def _clip_norm(x: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(x))
    return x if n <= limit else x * (limit / n)


class GraspServo(LeafSystem):
    """Differential-IK servo (module docstring). Ports:

    - input ``target`` (abstract :class:`ServoTarget`);
    - output ``arm_desired_state`` (12: q rad, v rad/s), ``arm_desired_acceleration``
      (6: rad/s^2), ``tool_error`` (2: [position m, angle rad] from the target now; [inf,
      inf] without a target), ``blocked`` (1: 1.0 while the collision check holds it back).
    """

    __slots__ = ()  # see planning.system_lifetime

    def __init__(
        self,
        arm: UR5eArm,
        q0: np.ndarray,
        limits: ServoLimits | None = None,
        checker: ArmCollisionChecker | None = None,
    ) -> None:
        super().__init__()
        self._arm = arm
        self._lim = limits or ServoLimits()
        self._checker = checker
        self._R_WB = arm.X_WB[:3, :3]
        self._vmax = np.asarray(self._lim.v_max, float)
        self._amax = np.asarray(self._lim.a_max, float)
        q0 = np.asarray(q0, float)
        if q0.shape != (N,) or not np.all(np.isfinite(q0)):
            raise StationError(f"GraspServo q0 must be 6 finite joint angles, got {q0!r}")
        self._state = self.DeclareDiscreteState(np.r_[q0, np.zeros(2 * N), 0.0])
        self._target = self.DeclareAbstractInputPort("target", AbstractValue.Make(ServoTarget()))
        self.DeclarePeriodicDiscreteUpdateEvent(self._lim.period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "arm_desired_state",
            2 * N,
            weak_callback(self._calc_state),
            {self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(
            "arm_desired_acceleration",
            N,
            weak_callback(self._calc_acc),
            {self.xd_ticket()},
        )
        self.DeclareVectorOutputPort("tool_error", 2, weak_callback(self._calc_error))
        self.DeclareVectorOutputPort(
            "blocked", 1, weak_callback(self._calc_blocked), {self.xd_ticket()}
        )

    @property
    def limits(self) -> ServoLimits:
        return self._lim

    def reset(self, context: Context, q: np.ndarray) -> None:
        """Hold at ``q`` at rest (the servo's own context)."""
        context.get_mutable_discrete_state(self._state).SetFromVector(
            np.r_[np.asarray(q, float), np.zeros(2 * N), 0.0]
        )

    def command(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, v, a) the servo commands now."""
        x = context.get_discrete_state(self._state).get_value()
        return x[:N].copy(), x[N : 2 * N].copy(), x[2 * N : 3 * N].copy()

    def tool_pose(self, context: Context) -> np.ndarray:
        """X_WT (4, 4) of the commanded configuration."""
        return self._arm.fk(self.command(context)[0])

    def joint_velocity(self, q: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Damped least-squares joint velocity for the TCP twist V = [w; v] in W."""
        J_B = jacobian_base_link(q, self._arm.X_6T)
        J = np.vstack([self._R_WB @ J_B[:3], self._R_WB @ J_B[3:]])
        lam2 = self._lim.damping**2
        return J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), V)

    def _desired_twist(self, q: np.ndarray, target: ServoTarget, t: float) -> np.ndarray:
        X_goal = target.at(t)
        if X_goal is None:
            return np.zeros(6)
        X = self._arm.fk(q)
        w = _clip_norm(self._lim.k_rot * rotation_error(X_goal[:3, :3], X[:3, :3]),
                       self._lim.tool_rate)  # fmt: skip
        v = _clip_norm(
            self._lim.k_lin * (X_goal[:3, 3] - X[:3, 3]) + target.v_W, self._lim.tool_speed
        )
        return np.r_[w, v]

    def _ok(self, q: np.ndarray) -> bool:
        if np.any(q < self._arm.q_lower) or np.any(q > self._arm.q_upper):
            return False
        return self._checker is None or self._checker.config_free(q)

    def _backing_out(self, q: np.ndarray, q_ahead: np.ndarray) -> bool:
        """Whether a move from ``q``, already in collision (something came into the arm's
        padding: a moving object the look-ahead was given), to ``q_ahead`` (within the
        joint limits) goes no deeper (its smallest signed distance does not fall): such a
        move is let through, or the arm would stay frozen where it was touched."""
        if self._checker is None or not self._checker.in_limits(q_ahead):
            return False
        if self._checker.config_free(q):
            return False
        return self._checker.clearance(q_ahead) >= self._checker.clearance(q)

    def _update(self, context: Context, state) -> EventStatus:
        x = context.get_discrete_state(self._state).get_value()
        q, v = x[:N], x[N : 2 * N]
        dt = self._lim.period
        target = self._target.Eval(context)
        qd = self.joint_velocity(q, self._desired_twist(q, target, context.get_time() + dt))
        peak = float(np.max(np.abs(qd) / self._vmax))
        if peak > 1.0:
            qd = qd / peak
        dv = np.clip(qd - v, -self._amax * dt, self._amax * dt)
        v_new = v + dv
        blocked = 0.0
        q_ahead = q + v_new * (dt + self._lim.lookahead)
        if np.any(v_new != 0.0) and not self._ok(q_ahead) and not self._backing_out(q, q_ahead):
            # brake at the acceleration limit instead
            dv = np.clip(-v, -self._amax * dt, self._amax * dt)
            v_new = v + dv
            blocked = 1.0
        a = dv / dt
        q_new = q + v * dt + 0.5 * a * dt * dt
        state.get_mutable_vector(self._state).SetFromVector(np.r_[q_new, v_new, a, blocked])
        return EventStatus.Succeeded()

    def _calc_state(self, context: Context, out: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        out.SetFromVector(x[: 2 * N])

    def _calc_acc(self, context: Context, out: BasicVector) -> None:
        x = context.get_discrete_state(self._state).get_value()
        out.SetFromVector(x[2 * N : 3 * N])

    def _calc_blocked(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector([context.get_discrete_state(self._state).get_value()[3 * N]])

    def _calc_error(self, context: Context, out: BasicVector) -> None:
        X_goal = self._target.Eval(context).at(context.get_time())
        if X_goal is None:
            out.SetFromVector([math.inf, math.inf])
            return
        X = self.tool_pose(context)
        e_R = rotation_error(X_goal[:3, :3], X[:3, :3])
        out.SetFromVector([np.linalg.norm(X_goal[:3, 3] - X[:3, 3]), np.linalg.norm(e_R)])
