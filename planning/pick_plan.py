"""A pick as a plan: transit to a pre-grasp, straight approach, close, straight lift.

Planning takes poses, not grasp objects: the candidates are TCP poses X_WG (grasp frame
convention: x = approach, y = closing axis) from any source. The caller keeps the target
object out of the checker's environment (its points removed from the perceived voxels, or
left out of the known geometry), since the fingers must reach around it.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.cartesian import CartesianResult, straight_line
from planning.executor import GripperCommand, PlanItem
from planning.goals import goal_set
from planning.kinematics.arm_model import UR5eArm
from planning.rrt import PlanResult, RRTConfig, plan_rrt_connect
from planning.timing import TimingResult, parameterize


class PickStatus(enum.Enum):
    SUCCESS = "success"
    INVALID_INPUT = "invalid input"
    NO_REACHABLE_PREGRASP = "no candidate has a collision-free IK solution at its pre-grasp"
    TRANSIT_FAILED = "no collision-free path to any pre-grasp"
    APPROACH_FAILED = "no straight, collision-free approach from a reached pre-grasp"
    LIFT_FAILED = "no straight, collision-free lift from the grasp"


@dataclasses.dataclass(frozen=True)
class PickConfig:
    """Pick geometry and limits (SI).

    pregrasp_distance: how far back along the approach axis the pre-grasp is [m];
    lift_height: straight lift in +z of W after closing [m]; open_width / close_width:
    gripper commands [m] (close_width 0: squeeze with the force limit); close_dwell: time to
    close [s]; vel_limits / acc_limits: joint limits for transit [rad/s, rad/s^2];
    slow_factor: share of those limits for the approach and the lift; check_step: the
    largest joint change between densely checked samples of a timed trajectory [rad];
    max_attempts: reached pre-grasps tried before giving up on the approach;
    approach_padding: robot-environment padding [m] of the approach and the lift, which
    must come close to the table (the transit keeps the checker's own padding).
    """

    pregrasp_distance: float = 0.10
    lift_height: float = 0.10
    open_width: float = 0.085
    close_width: float = 0.0
    close_dwell: float = 1.0
    vel_limits: float = np.pi
    acc_limits: float = 5.0
    slow_factor: float = 0.25
    check_step: float = 0.01
    max_attempts: int = 6
    approach_padding: float = 0.002
    rrt: RRTConfig = RRTConfig()


@dataclasses.dataclass
class PickPlan:
    """The outcome: ``items`` for the executor (transit, approach, close, lift), the joint
    waypoint paths by name, the candidate used, and why it failed if it did."""

    status: PickStatus
    message: str = ""
    grasp_index: int = -1
    items: list[PlanItem] = dataclasses.field(default_factory=list)
    paths: dict[str, NDArray[np.float64]] = dataclasses.field(default_factory=dict)
    timings: dict[str, TimingResult] = dataclasses.field(default_factory=dict)
    transit: PlanResult | None = None

    @property
    def success(self) -> bool:
        return self.status is PickStatus.SUCCESS

    @property
    def duration(self) -> float:
        return sum(t.duration for t in self.timings.values())


def pregrasp_poses(X_WG: NDArray, distance: float) -> NDArray[np.float64]:
    """Poses ``distance`` back along each grasp's approach axis (its x column). (K,4,4)."""
    X = np.array(X_WG, dtype=float).reshape(-1, 4, 4)
    X[:, :3, 3] -= distance * X[:, :3, 0]
    return X


def timed_and_checked(
    path: NDArray,
    checker,
    vel: float,
    acc: float,
    check_step: float,
) -> tuple[TimingResult | None, str]:
    """TOPP-RA through the waypoints (a smooth spline); if the spline leaves the checked
    polyline into a collision, time the polyline itself (it stops at every waypoint)."""
    lower, upper = checker.lower, checker.upper
    for interpolation in ("spline", "polyline"):
        timing = parameterize(
            path, vel, acc, joint_limits=(lower, upper), interpolation=interpolation
        )
        traj = timing.trajectory
        n = max(2, int(np.ceil(timing.path_length / check_step * 1.5)) + 1)
        Q = traj.value(np.linspace(0.0, traj.duration, n))
        if np.all(checker.configs_free(Q)):
            return timing, interpolation
    return None, "both the spline and the polyline collide"


def plan_pick(
    arm: UR5eArm,
    checker,
    q_start: ArrayLike,
    X_WG: ArrayLike,
    config: PickConfig = PickConfig(),
    seed: int = 0,
) -> PickPlan:
    """Plan a pick of the best reachable grasp among candidates X_WG ((4,4) or (K,4,4), in
    preference order; TCP poses in W) from ``q_start``."""
    q0 = np.asarray(q_start, dtype=float).reshape(-1)
    G = np.asarray(X_WG, dtype=float).reshape(-1, 4, 4)
    if q0.shape != (6,) or not np.all(np.isfinite(q0)) or not np.all(np.isfinite(G)):
        return PickPlan(
            PickStatus.INVALID_INPUT, "q_start must be 6 finite numbers and X_WG finite 4x4 poses"
        )
    checker.set_finger_opening(config.open_width)
    goals = goal_set(arm, pregrasp_poses(G, config.pregrasp_distance), q0, checker)
    if len(goals) == 0:
        return PickPlan(
            PickStatus.NO_REACHABLE_PREGRASP,
            f"{len(G)} candidates, {goals.n_ik_solutions} IK solutions, none free",
        )
    Q, I = goals.q, goals.pose_index
    slow_v, slow_a = config.vel_limits * config.slow_factor, config.acc_limits * config.slow_factor
    last, last_status = "", PickStatus.APPROACH_FAILED
    for attempt in range(config.max_attempts):
        if len(Q) == 0:
            break
        transit = plan_rrt_connect(checker, q0, Q, config.rrt, seed=seed + attempt)
        if not transit.success:
            return PickPlan(
                PickStatus.TRANSIT_FAILED,
                f"{transit.status.value}: {transit.message}",
                transit=transit,
            )
        k = int(I[transit.goal_index])
        X_lift = G[k].copy()
        X_lift[2, 3] += config.lift_height
        with checker.padded(config.approach_padding):
            approach: CartesianResult = straight_line(arm, checker, transit.path[-1], G[k])
            lift = (
                straight_line(arm, checker, approach.path[-1], X_lift) if approach.success else None
            )
        if not (approach.success and lift.success):
            stage, failed, last_status = (
                ("approach", approach, PickStatus.APPROACH_FAILED)
                if not approach.success
                else ("lift", lift, PickStatus.LIFT_FAILED)
            )
            last = f"candidate {k}: {stage} {failed.status.value}"
            Q, I = Q[I != k], I[I != k]
            continue
        timings = {}
        for name, path, v, a, pad in (
            ("transit", transit.path, config.vel_limits, config.acc_limits, checker.padding),
            ("approach", approach.path, slow_v, slow_a, config.approach_padding),
            ("lift", lift.path, slow_v, slow_a, config.approach_padding),
        ):
            with checker.padded(pad):
                timing, how = timed_and_checked(path, checker, v, a, config.check_step)
            if timing is None:
                return PickPlan(PickStatus.TRANSIT_FAILED, f"{name}: {how}", k, transit=transit)
            timings[name] = timing
        items = [
            timings["transit"],
            timings["approach"],
            GripperCommand(config.close_width, config.close_dwell),
            timings["lift"],
        ]
        paths = {"transit": transit.path, "approach": approach.path, "lift": lift.path}
        return PickPlan(PickStatus.SUCCESS, "", k, items, paths, timings, transit)
    return PickPlan(last_status, last or "no pre-grasp left to try")
