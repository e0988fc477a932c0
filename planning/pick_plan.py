"""A pick as a plan: open, transit to a pre-grasp, straight approach, close, straight lift.

Planning takes poses, not grasp objects: the candidates are TCP poses X_WG (grasp frame
convention: x = approach, y = closing axis) from any source. The caller keeps the target
object out of the checker's environment (its points removed from the perceived voxels, or
left out of the known geometry), since the fingers must reach around it. The object itself
may be given as points (``GraspedObject``): the lift is then checked with it attached at the
grasp and the fingers closed to its width, so that it may not be lifted into a neighbour or
the arm.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydrake.math import RigidTransform

from planning.cartesian import CartesianResult, straight_line
from planning.collision import convex_from_points
from planning.errors import InvalidInputError
from planning.executor import GripperCommand, PlanItem
from planning.goals import goal_set
from planning.grasped import GraspedObject
from planning.kinematics.arm_model import UR5eArm
from planning.rrt import PlanResult, RRTConfig, plan_rrt_connect
from planning.timing import TimingResult, parameterize
from planning.trajectory_check import check_trajectory


class TransitPlanner(Protocol):
    """A planner for the transit: a collision-free joint path from ``q_start`` (6,) to any of
    ``goals`` (K, 6), checked by ``checker`` (an ``ArmCollisionChecker``). RRT-Connect
    (:func:`rrt_transit`) is the default; any callable with this signature replaces it."""

    def __call__(
        self, checker, q_start: NDArray, goals: NDArray, config: PickConfig, seed: int
    ) -> PlanResult: ...


#: A time parameterization: (path (M, 6), vel, acc, joint_limits=(lo, hi), interpolation=)
#: -> TimingResult (always a usable trajectory); ``planning.timing.parameterize`` (TOPP-RA)
#: is the default.
TimeParameterizer = Callable[..., TimingResult]


def rrt_transit(checker, q_start, goals, config: PickConfig, seed: int) -> PlanResult:
    """The default transit planner: RRT-Connect with ``config.rrt``."""
    return plan_rrt_connect(checker, q_start, goals, config.rrt, seed=seed)


class PickStatus(enum.Enum):
    SUCCESS = "success"
    INVALID_INPUT = "invalid input"
    NO_REACHABLE_PREGRASP = "no candidate has a collision-free IK solution at its pre-grasp"
    TRANSIT_FAILED = "no collision-free path to any pre-grasp"
    APPROACH_FAILED = "no straight, collision-free approach from a reached pre-grasp"
    LIFT_FAILED = "no straight, collision-free lift from the grasp"
    TIMING_FAILED = "the timed trajectory of a stage collides (spline and polyline)"


class PickStage(enum.Enum):
    """The part of a pick a plan (or its failure) belongs to."""

    NONE = "none"
    PREGRASP = "pregrasp"
    TRANSIT = "transit"
    APPROACH = "approach"
    LIFT = "lift"


@dataclasses.dataclass(frozen=True)
class PickConfig:
    """Pick geometry and limits (SI).

    pregrasp_distance: how far back along the approach axis the pre-grasp is [m];
    lift_height: straight lift in +z of W after closing [m];
    approach_opening: the finger opening [m] the plan commands first (dwell ``open_dwell``
    [s]) and with which the pre-grasp goals, the transit and the approach are checked;
    approach_margin: robot-environment padding [m] of the approach and the lift checks,
    which must come close to the table (the transit keeps the checker's own padding);
    close_width: gripper command at the grasp [m] (0: squeeze with the force limit);
    close_dwell: time to close [s]; vel_limits / acc_limits: joint limits for transit
    [rad/s, rad/s^2]; slow_factor: share of those limits for the approach; lift_factor:
    share of them for the lift;
    check_step: the largest joint change [rad, Euclidean] between consecutive samples of a
    timed trajectory, each pair and the edge between them checked;
    max_attempts: reached pre-grasps tried before giving up on the approach;
    carry_allowance: with a grasped object given, how much deeper [m] than at the grasp it
    may go into what it touches there (its support, a neighbour) during the lift.

    The approach check and the label filter (``perception.grasps.gripper_geometry``) agree
    when they are given the same three numbers: ``approach_opening`` = the width of the
    label's ``GripperBoxModel`` finger boxes (the filter uses each label's ``widths``, so
    the station sets them to this one opening, which is also the trial's start opening),
    ``approach_margin`` = the clearance the filter keeps from the table plane and the other
    objects (the filter has none: its boxes may touch the plane z = 0), and
    ``pregrasp_distance`` = the filter's ``approach_clearance`` sweep (``TrialConfig.
    approach_distance``, 0.05 m). The planner checks the gripper's Drake collision geometry,
    not the filter's boxes; the pre-grasp goals and the transit keep the checker's own,
    larger padding.
    """

    pregrasp_distance: float = 0.10
    lift_height: float = 0.10
    approach_opening: float = 0.085
    approach_margin: float = 0.002
    open_dwell: float = 0.0
    close_width: float = 0.0
    close_dwell: float = 1.0
    vel_limits: float = np.pi
    acc_limits: float = 5.0
    slow_factor: float = 0.25
    lift_factor: float = 0.25
    check_step: float = 0.01
    max_attempts: int = 6
    carry_allowance: float = 0.001
    rrt: RRTConfig = RRTConfig()

    def __post_init__(self) -> None:
        nonneg = ("pregrasp_distance", "lift_height", "approach_margin", "open_dwell",
                  "close_width", "close_dwell", "carry_allowance")  # fmt: skip
        for name in nonneg:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidInputError(f"PickConfig.{name} must be finite and >= 0, got {v!r}")
        for name in ("approach_opening", "vel_limits", "acc_limits", "check_step"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"PickConfig.{name} must be finite and > 0, got {v!r}")
        for name in ("slow_factor", "lift_factor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1):
                raise InvalidInputError(f"PickConfig.{name} must be in (0, 1], got {v!r}")
        if not (isinstance(self.max_attempts, int) and self.max_attempts >= 1):
            raise InvalidInputError(
                f"PickConfig.max_attempts must be an integer >= 1, got {self.max_attempts!r}"
            )


@dataclasses.dataclass
class PickPlan:
    """The outcome: ``items`` for the executor (open, transit, approach, close, lift), the
    joint waypoint paths by name, the candidate used, and, if it failed, why and in which
    ``stage``. ``carried_contacts``: what the grasped object touched at the grasp (kept, not
    deepened, by the lift check)."""

    status: PickStatus
    message: str = ""
    grasp_index: int = -1
    items: list[PlanItem] = dataclasses.field(default_factory=list)
    paths: dict[str, NDArray[np.float64]] = dataclasses.field(default_factory=dict)
    timings: dict[str, TimingResult] = dataclasses.field(default_factory=dict)
    transit: PlanResult | None = None
    stage: PickStage = PickStage.NONE
    refused: list[str] = dataclasses.field(default_factory=list)
    carried_contacts: list = dataclasses.field(default_factory=list)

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
    parameterizer: TimeParameterizer | None = None,
) -> tuple[TimingResult | None, str]:
    """TOPP-RA (or ``parameterizer``) through the waypoints (a smooth spline); if the spline
    leaves the checked polyline into a collision, time the polyline itself (it stops at
    every waypoint). Each is checked densely (``check_trajectory``: samples ``check_step``
    apart and the edges between them). Returns the timing and how it was made, or None and
    why."""
    lower, upper = checker.lower, checker.upper
    timer = parameterizer or parameterize
    why = []
    for interpolation in ("spline", "polyline"):
        timing = timer(path, vel, acc, joint_limits=(lower, upper), interpolation=interpolation)
        check = check_trajectory(timing.trajectory, checker, check_step)
        if check.free:
            return timing, interpolation
        why.append(
            f"the {interpolation} collides at t = {check.t_collision:.3f} s ({check.detail})"
        )
    return None, "; ".join(why)


def _carried(checker, grasped: GraspedObject, X_WG: NDArray, q_grasp, config: PickConfig):
    """The context that checks with ``grasped`` attached at the grasp X_WG, the fingers at
    its width along the closing axis (at most ``approach_opening``: they close from there)."""
    points_G = grasped.in_grasp_frame(X_WG)
    return checker.carrying(
        convex_from_points(points_G, "grasped"),
        RigidTransform(),
        min(grasped.width(X_WG), config.approach_opening),
        q_grasp=q_grasp,
        allowance=config.carry_allowance,
    )


def plan_pick(
    arm: UR5eArm,
    checker,
    q_start: ArrayLike,
    X_WG: ArrayLike,
    config: PickConfig = PickConfig(),
    seed: int = 0,
    grasped: GraspedObject | None = None,
    *,
    transit: TransitPlanner | None = None,
    parameterizer: TimeParameterizer | None = None,
) -> PickPlan:
    """Plan a pick of the best reachable grasp among candidates X_WG ((4,4) or (K,4,4), in
    preference order; TCP poses in W) from ``q_start``. ``transit`` replaces RRT-Connect for
    the move to the pre-grasp, ``parameterizer`` TOPP-RA for the timing.

    ``checker`` is an ``ArmCollisionChecker`` whose carry body is at the TCP (as
    ``station.planning_model`` builds it) when ``grasped`` is given: the lift is then checked
    with the object's points (in W at the grasp) attached, the approach without them.
    """
    q0 = np.asarray(q_start, dtype=float).reshape(-1)
    G = np.asarray(X_WG, dtype=float).reshape(-1, 4, 4)
    if q0.shape != (6,) or not np.all(np.isfinite(q0)) or not np.all(np.isfinite(G)):
        return PickPlan(
            PickStatus.INVALID_INPUT, "q_start must be 6 finite numbers and X_WG finite 4x4 poses"
        )
    with checker.fingers_at(config.approach_opening):
        return _plan(
            arm, checker, q0, G, config, seed, grasped, transit or rrt_transit, parameterizer
        )


def _plan(
    arm, checker, q0, G, config: PickConfig, seed: int, grasped, planner, parameterizer
) -> PickPlan:
    goals = goal_set(arm, pregrasp_poses(G, config.pregrasp_distance), q0, checker)
    if len(goals) == 0:
        return PickPlan(
            PickStatus.NO_REACHABLE_PREGRASP,
            f"{len(G)} candidates, {goals.n_ik_solutions} IK solutions, none free",
            stage=PickStage.PREGRASP,
        )
    Q, I = goals.q, goals.pose_index
    slow_v, slow_a = config.vel_limits * config.slow_factor, config.acc_limits * config.slow_factor
    lift_v, lift_a = config.vel_limits * config.lift_factor, config.acc_limits * config.lift_factor
    refused: list[str] = []
    last_status, last_stage = PickStatus.APPROACH_FAILED, PickStage.APPROACH
    for attempt in range(config.max_attempts):
        if len(Q) == 0:
            break
        transit = planner(checker, q0, Q, config, seed + attempt)
        if not transit.success:
            return PickPlan(
                PickStatus.TRANSIT_FAILED,
                f"{transit.status.value}: {transit.message}",
                transit=transit,
                stage=PickStage.TRANSIT,
                refused=refused,
            )
        k = int(I[transit.goal_index])
        X_lift = G[k].copy()
        X_lift[2, 3] += config.lift_height
        with checker.padded(config.approach_margin):
            approach: CartesianResult = straight_line(arm, checker, transit.path[-1], G[k])
            lift, contacts = None, []
            if approach.success:
                q_grasp = approach.path[-1]
                with _lift_context(checker, grasped, G[k], q_grasp, config) as contacts:
                    lift = straight_line(arm, checker, q_grasp, X_lift)
        if not (approach.success and lift.success):
            stage, failed, last_status, last_stage = (
                ("approach", approach, PickStatus.APPROACH_FAILED, PickStage.APPROACH)
                if not approach.success
                else ("lift", lift, PickStatus.LIFT_FAILED, PickStage.LIFT)
            )
            with_object = " with the object" if stage == "lift" and grasped is not None else ""
            refused.append(f"candidate {k}: {stage}{with_object} {failed.message}")
            Q, I = Q[I != k], I[I != k]
            continue
        timings = {}
        for name, stage, path, v, a in (
            ("transit", PickStage.TRANSIT, transit.path, config.vel_limits, config.acc_limits),
            ("approach", PickStage.APPROACH, approach.path, slow_v, slow_a),
            ("lift", PickStage.LIFT, lift.path, lift_v, lift_a),
        ):
            with contextlib.ExitStack() as stack:
                if name != "transit":
                    stack.enter_context(checker.padded(config.approach_margin))
                if name == "lift":
                    stack.enter_context(_lift_context(checker, grasped, G[k], lift.path[0], config))
                timing, how = timed_and_checked(
                    path, checker, v, a, config.check_step, parameterizer
                )
            if timing is None:
                return PickPlan(
                    PickStatus.TIMING_FAILED,
                    f"candidate {k}: {name} timing: {how}",
                    k,
                    transit=transit,
                    stage=stage,
                    refused=refused,
                )
            timings[name] = timing
        items = [
            GripperCommand(config.approach_opening, config.open_dwell),
            timings["transit"],
            timings["approach"],
            GripperCommand(config.close_width, config.close_dwell),
            timings["lift"],
        ]
        paths = {"transit": transit.path, "approach": approach.path, "lift": lift.path}
        return PickPlan(
            PickStatus.SUCCESS, "", k, items, paths, timings, transit, PickStage.NONE,
            refused, list(contacts),
        )  # fmt: skip
    message = "; ".join(refused) if refused else "no pre-grasp left to try"
    return PickPlan(last_status, message, stage=last_stage, refused=refused)


@contextlib.contextmanager
def _lift_context(checker, grasped, X_WG, q_grasp, config: PickConfig):
    """Inside: the lift's checks (the object attached if given). Yields the contacts of the
    object at the grasp that the lift may keep but not deepen."""
    if grasped is None:
        yield []
        return
    with _carried(checker, grasped, X_WG, q_grasp, config) as contacts:
        yield contacts
