"""The pipeline's motion planning: pick an object among the selected candidates, carry it
to the bin, go home. Built once per episode from the scenario (the planner's model of the
cell: table, bin, arm and gripper; objects only as perceived points).

Seams: ``transit`` (a ``planning.TransitPlanner``: checker, start, goals -> path; RRT-Connect
by default) and ``parameterizer`` (a ``planning.TimeParameterizer``; TOPP-RA by default)
replace the transit planner and the timing everywhere here. Every timed segment is checked
densely against the perceived obstacles (``planning.timed_and_checked``).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import Delaunay, QhullError, cKDTree

from planning import (
    GraspedObject,
    GripperCommand,
    InvalidInputError,
    PickConfig,
    PickPlan,
    PickStatus,
    TimeParameterizer,
    TransitPlanner,
    plan_pick,
    rrt_transit,
    timed_and_checked,
)
from planning.collision import convex_from_points
from planning.goals import goal_set
from planning.timing import parameterize
from station.errors import StationError
from station.grasp_clearance import grasp_clearance
from station.pipeline.config import PipelineConfig
from station.pipeline.records import Outcome
from station.pipeline.selection import ObjectCandidates, PerceivedScene
from station.planning_model import make_planning_model
from station.scenario import Scenario
from station.station_builder import gripper_force_limit_of, gripper_speed_of

#: The close allows for an object this much narrower than the grasp's width [m] (the
#: detectors' width is of a partial view) before ``PipelineConfig.squeeze_time`` counts.
CLOSE_SLACK = 0.005
#: Time the fingers take to come to rest after their set point stops [s] (a close on
#: nothing, a 30 mm grasp: 1.1 mm apart 0.05 s after the set point reached zero).
FINGER_SETTLE = 0.15
#: The drop waits until the opening width set point is this much wider than the held width
#: [m], so both pads have left the object, before ``PipelineConfig.settle_after_drop`` counts.
RELEASE_GAP = 0.01

_STATUS_OUTCOME = {
    PickStatus.NO_REACHABLE_PREGRASP: Outcome.NO_IK,
    PickStatus.TRANSIT_FAILED: Outcome.NO_PATH,
    PickStatus.APPROACH_FAILED: Outcome.NO_PATH,
    PickStatus.LIFT_FAILED: Outcome.NO_PATH,
    PickStatus.TIMING_FAILED: Outcome.TIMING_FAILED,
    PickStatus.INVALID_INPUT: Outcome.NO_IK,
}

#: How far a failed pick got: the outcome recorded is that of the try that got furthest.
_REACH = {Outcome.NO_IK: 0, Outcome.NO_PATH: 1, Outcome.TIMING_FAILED: 2}


def bin_drop_position(scenario: Scenario, height: float) -> np.ndarray:
    """[x, y, z] in W: ``height`` over the floor of the scenario's welded ``bin`` model."""
    for d in scenario.directives:
        weld = getattr(d, "add_weld", None)
        if weld is not None and weld.child.startswith("bin::"):
            X = weld.X_PC.GetDeterministicValue() if weld.X_PC is not None else None
            p = np.zeros(3) if X is None else np.asarray(X.translation(), float)
            return p + [0.0, 0.0, height]
    raise StationError(
        "the scenario has no welded 'bin' model to drop objects into; add one (see the "
        "shipped clutter scenario) or give the pipeline a drop_position"
    )


@dataclasses.dataclass
class PlannedPick:
    """A pick plan for one of the candidates, or why none: ``plan`` (None if no object
    could be planned), the object tried last, its outcome if it failed, the wall time spent
    planning and timing [ms]."""

    plan: PickPlan | None
    target: ObjectCandidates | None
    grasped: GraspedObject | None
    failure: Outcome | None
    message: str
    plan_ms: float


#: A perceived object this close to the one being grasped is an obstacle of voxels, not a
#: convex hull [m] (``PipelinePlanner.set_obstacles``).
NEIGHBOUR_GAP = 0.015

#: How far the TCP moves straight up to leave a collision before going home [m].
RETREAT_HEIGHT = 0.08


def inside_hull(points: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(N,) bool: the ``points`` (N, 3) inside the convex hull of ``points[mask]`` (the
    object to be grasped) that are not in ``mask``. The carried object is that hull; other
    points inside it (a neighbour's edge the hull spans, a mis-clustered piece) are not
    obstacles it could avoid: left in, the hull starts the lift already deep in them and any
    change of that depth counts as a collision."""
    out = np.zeros(len(points), bool)
    obj = points[mask]
    if len(obj) < 4 or not np.any(~mask):
        return out
    try:
        hull = Delaunay(obj)
    except QhullError:  # flat or degenerate: no volume to be inside
        return out
    rest = np.flatnonzero(~mask)
    out[rest] = hull.find_simplex(points[rest]) >= 0
    return out


class PipelinePlanner:
    """Plans the motions of clutter clearance (module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        config: PipelineConfig,
        *,
        transit: TransitPlanner | None = None,
        parameterizer: TimeParameterizer | None = None,
    ) -> None:
        self.config = config
        self.model = make_planning_model(scenario)
        self.checker = self.model.collision_checker()
        self.arm = self.model.ur5e_arm()
        self.gripper = self.model.gripper_spec
        self.clearance = grasp_clearance(self.gripper)
        self.close_speed = gripper_speed_of(scenario, self.gripper)
        self.open_from_fingers = scenario.gripper.open_from_fingers
        self.force_limit = gripper_force_limit_of(scenario, self.gripper)
        self.transit = transit or rrt_transit
        base = parameterizer or parameterize
        self.parameterize_ms = 0.0  # wall time spent timing paths, accumulated

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return base(*args, **kwargs)
            finally:
                self.parameterize_ms += 1e3 * (time.perf_counter() - t0)

        self.parameterizer = timed
        self.q_home = np.asarray(scenario.arm.initial_q, float)
        self.drop_W = (
            np.asarray(config.drop_position, float)
            if config.drop_position is not None
            else bin_drop_position(scenario, config.drop_height)
        )
        self.q_drop = self._drop_configuration()

    # ------------------------------------------------------------------ configurations
    def _drop_configuration(self) -> np.ndarray:
        """The arm over the bin, the gripper pointing down: the collision-free IK branch
        nearest home, over eight turns about the vertical."""
        poses = []
        for yaw in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            X = np.eye(4)
            x = np.array([0.0, 0.0, -1.0])
            y = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            X[:3, :3] = np.c_[x, y, np.cross(x, y)]
            X[:3, 3] = self.drop_W
            poses.append(X)
        goals = goal_set(self.arm, np.asarray(poses), self.q_home, self.checker)
        if len(goals) == 0:
            raise StationError(
                f"the arm cannot reach the drop position {self.drop_W.round(3).tolist()} "
                "collision-free with the gripper down; move it (drop_position, drop_height)"
            )
        return goals.q[int(np.argmin(np.linalg.norm(goals.q - self.q_home, axis=1)))]

    def pick_config(self, widths: np.ndarray) -> PickConfig:
        """The pick's geometry for candidates of these widths [m] (the detectors' approach
        clearance, so the planner checks what the grasps assumed)."""
        return PickConfig(
            **self.clearance.pick_parameters(float(np.max(widths))),
            lift_height=self.config.lift_height,
            lift_factor=self.config.lift_factor,
            carry_allowance=self.config.lift_allowance,
        )

    # ------------------------------------------------------------------ planning
    def set_obstacles(self, scene: PerceivedScene, exclude: np.ndarray | None = None) -> None:
        """The perceived obstacles: the convex hull of each perceived object (cluster) and
        the points of no cluster as voxels, less the points in ``exclude`` (N,) bool (the
        object to be grasped). A cluster with points within ``NEIGHBOUR_GAP`` of the excluded
        points is voxels too: a convex hull over-covers a concave or touching neighbour (a
        bowl's hull fills its inside), and the held object, lifted out of it, would count as
        colliding from the start."""
        keep = np.ones(len(scene.points), bool) if exclude is None else ~np.asarray(exclude)
        pts, lab = scene.points[keep], scene.clusters[keep]
        near = np.zeros(len(pts), bool)
        if exclude is not None and np.any(exclude) and len(pts):
            d, _ = cKDTree(scene.points[np.asarray(exclude)]).query(pts)
            near = d < NEIGHBOUR_GAP
        sets, loose = [], [pts[lab < 0]]
        for k in np.unique(lab[lab >= 0]):
            members = lab == k
            (loose if np.any(near & members) else sets).append(pts[members])
        self.checker.set_perceived_hulls(sets, np.concatenate(loose), self.config.obstacle_voxel)

    def pick(
        self, q: np.ndarray, objects: list[ObjectCandidates], scene: PerceivedScene, seed: int
    ) -> PlannedPick:
        """Plan a pick of the first object (in order) that has a plan: each object's
        candidates grouped by the held object they would lift (``_by_held_object``), each
        group planned with its own carried hull. Without a plan, the failure recorded is
        the one that got furthest (no IK < no path < timing), every try's in the message."""
        t0 = time.perf_counter()
        if not objects:
            return PlannedPick(None, None, None, Outcome.NO_GRASP, "no candidates", 0.0)
        failure, messages = Outcome.NO_IK, []
        for obj in objects:
            mask = scene.object_mask(obj.key, obj.centre_W)
            for sub, held in self._by_held_object(obj, scene):
                out = mask | held
                self.set_obstacles(scene, exclude=out | inside_hull(scene.points, out))
                grasped = None
                if held.sum() >= 4:
                    try:
                        grasped = GraspedObject(scene.points[held])
                    except InvalidInputError:
                        grasped = None
                plan = plan_pick(
                    self.arm,
                    self.checker,
                    q,
                    sub.X_WT,
                    self.pick_config(sub.widths),
                    seed,
                    grasped,
                    transit=self.transit,
                    parameterizer=self.parameterizer,
                )
                if plan.success:
                    plan = self._timed_close(plan, float(sub.widths[plan.grasp_index]))
                    ms = 1e3 * (time.perf_counter() - t0)
                    return PlannedPick(plan, sub, grasped, None, "", ms)
                this = _STATUS_OUTCOME.get(plan.status, Outcome.NO_PATH)
                if _REACH[this] > _REACH[failure]:  # the failure of the furthest-reaching try
                    failure = this
                messages.append(f"object {obj.key}: {plan.status.value} ({plan.message})")
        ms = 1e3 * (time.perf_counter() - t0)
        return PlannedPick(None, objects[-1], None, failure, "; ".join(messages), ms)

    def _by_held_object(
        self, obj: ObjectCandidates, scene: PerceivedScene
    ) -> list[tuple[ObjectCandidates, np.ndarray]]:
        """``obj``'s candidates grouped by what each would hold (``scene.held_mask``), in
        the order of each group's best candidate: (the group's candidates, (N,) bool)."""
        groups: dict[bytes, tuple[list[int], np.ndarray]] = {}
        for k in range(len(obj.indices)):
            held = scene.held_mask(obj.X_WT[k], float(obj.widths[k]), self.gripper)
            groups.setdefault(np.packbits(held).tobytes(), ([], held))[0].append(k)
        out = []
        for ks, held in groups.values():
            ks = np.asarray(ks)
            sub = dataclasses.replace(
                obj, indices=obj.indices[ks], X_WT=obj.X_WT[ks], widths=obj.widths[ks]
            )
            out.append((sub, held))
        return out

    def close_time(self, width: float, opening: float) -> float:
        """How long the close of a grasp of ``width`` [m] from the approach ``opening`` [m]
        lasts [s]: the width set point's travel, at the gripper's speed, to
        ``squeeze_time`` of closing past ``width - CLOSE_SLACK`` (or to zero, where that is
        nearer), then ``FINGER_SETTLE`` for the fingers to follow it; at most
        ``PickConfig().close_dwell``. So a close on nothing ends with the fingers shut, and
        the hold read as the lift begins is not a finger still on its way."""
        past = width - CLOSE_SLACK - self.config.squeeze_time * self.close_speed
        travel = max(0.0, opening - max(0.0, past)) / self.close_speed
        return min(PickConfig().close_dwell, travel + FINGER_SETTLE)

    def _timed_close(self, plan: PickPlan, width: float) -> PickPlan:
        """``plan`` with its close (the gripper command after the approach) lasting
        :meth:`close_time` for the chosen grasp's ``width``; with ``PipelineConfig.
        squeeze_share`` on, ``PickConfig().close_dwell`` (the supervisor ends it when the
        squeeze has built)."""
        items = list(plan.items)
        opening = items[0].width  # the approach opening the plan commands first
        k = next(i for i in range(1, len(items)) if isinstance(items[i], GripperCommand))
        dwell = (
            PickConfig().close_dwell
            if self.config.squeeze_share > 0
            else self.close_time(width, opening)
        )
        items[k] = GripperCommand(items[k].width, dwell)
        return dataclasses.replace(plan, items=items)

    def _timed_transit(self, q_from: np.ndarray, q_to: np.ndarray, seed: int):
        """A timed, checked transit, or (None, why)."""
        cfg = PickConfig()
        res = self.transit(self.checker, q_from, q_to[None], cfg, seed)
        if not res.success:
            return None, f"no path: {res.status.value} ({res.message})"
        timing, how = timed_and_checked(
            res.path, self.checker, cfg.vel_limits, cfg.acc_limits, cfg.check_step,
            self.parameterizer,
        )  # fmt: skip
        if timing is None:
            return None, f"timing: {how}"
        return timing, ""

    def transport(
        self,
        q_from: np.ndarray,
        seed: int,
        carried_G: np.ndarray | None = None,
        held_width: float | None = None,
    ) -> tuple[list, str]:
        """Items that carry what the gripper holds to the bin, open there, and go home; or
        ([], why). The obstacles are those of the last :meth:`pick` (the picked object left
        out); ``carried_G`` (N, 3), the held object's perceived points in the TCP frame, is
        checked with the arm on the way to the bin. The opening over the bin lasts
        :meth:`open_time` of ``held_width`` [m] (the gripper's reading as the lift ended;
        None: the whole opening)."""
        q_drop = self.q_drop
        if carried_G is not None and len(carried_G) >= 4:
            width = float(np.ptp(carried_G[:, 1]))
            shape = convex_from_points(carried_G, "carried")
            with self.checker.carrying(
                shape, RigidTransform(), min(width, self.gripper.max_opening), q_grasp=q_from
            ):
                q_drop = self.centred_drop(carried_G)
                to_bin, why = self._timed_transit(q_from, q_drop, seed)
        else:
            to_bin, why = self._timed_transit(q_from, q_drop, seed)
        if to_bin is None:
            return [], f"to the bin: {why}"
        home, why = self._timed_transit(q_drop, self.q_home, seed + 1)
        if home is None:
            return [], f"from the bin home: {why}"
        opening = self.gripper.max_opening
        return [to_bin, GripperCommand(opening, self.open_time(held_width)), home], ""

    def open_time(self, held_width: float | None) -> float:
        """How long the opening over the bin lasts before the arm goes home [s]: the width
        set point's travel, at the gripper's speed, to ``RELEASE_GAP`` past ``held_width``
        [m] (to the full opening when None or wider), then ``PipelineConfig.
        settle_after_drop`` for the object to fall clear. The travel starts at the close
        command (where the squeeze left the set point), or at ``held_width`` with the
        scenario's ``gripper.open_from_fingers``. The set point opens at the gripper's
        speed, so a fixed wait let a wide object (a 73 mm mug: 0.73 s of travel) be carried
        off by the arm still pinched."""
        closed = PickConfig().close_width
        start, release = closed, self.gripper.max_opening
        if held_width is not None and np.isfinite(held_width):
            held = max(closed, float(held_width))
            release = min(release, held + RELEASE_GAP)
            if self.open_from_fingers:
                start = min(self.gripper.max_opening, held)
        return max(0.0, release - start) / self.close_speed + self.config.settle_after_drop

    def centred_drop(self, carried_G: np.ndarray) -> np.ndarray:
        """The drop configuration moved so that the held object's centre (the mean of its
        points ``carried_G`` (N, 3) in the TCP frame), not the TCP, is over the drop point:
        a grasp near one end of an object would otherwise drop it over the bin's wall. The
        IK branch nearest ``q_drop``, collision-free with what is carried; ``q_drop`` itself
        when there is none."""
        X = self.arm.fk(self.q_drop)
        c_W = X[:3, :3] @ carried_G.mean(axis=0) + X[:3, 3]
        X[:2, 3] += self.drop_W[:2] - c_W[:2]
        goals = goal_set(self.arm, X, self.q_drop, self.checker)
        if len(goals) == 0:
            return self.q_drop
        return goals.q[int(np.argmin(np.abs(goals.q - self.q_drop).max(axis=1)))]

    def _retreat(self, q_from: np.ndarray) -> tuple[object, np.ndarray] | None:
        """A slow straight move of the TCP ``RETREAT_HEIGHT`` up (unchecked: away from what
        it touches), as (timing, end q), or None without an IK solution near ``q_from``."""
        X = self.arm.fk(q_from)
        X[2, 3] += RETREAT_HEIGHT
        sols = self.arm.ik(X)
        n = int(sols.n_solutions[0])
        if n == 0:
            return None
        Q = sols.q[0, :n]
        q_up = Q[int(np.argmin(np.abs(Q - q_from).max(axis=1)))]
        if np.abs(q_up - q_from).max() > 0.5:  # another branch: not a small move
            return None
        path = np.linspace(q_from, q_up, 6)
        timing = self.parameterizer(
            path, 0.5, 1.0, joint_limits=(self.checker.lower, self.checker.upper),
            interpolation="polyline",
        )  # fmt: skip
        return timing, q_up

    def home(self, q_from: np.ndarray, seed: int, *, recover: bool = False) -> tuple[list, str]:
        """Items that open the gripper and go home; or ([], why). ``recover`` (after a
        collision, or whenever the start is in collision): forget the perceived obstacles
        (the scene has changed), retreat straight up first when still in collision."""
        opening = self.gripper.max_opening
        items: list = [GripperCommand(opening, 0.3)]
        if np.allclose(q_from, self.q_home, atol=1e-3):
            return items, ""
        with self.checker.fingers_at(opening):
            if recover or not self.checker.config_free(q_from):
                self.checker.clear_perceived()
                if not self.checker.config_free(q_from):
                    up = self._retreat(q_from)
                    if up is not None:
                        items.append(up[0])
                        q_from = up[1]
            home, why = self._timed_transit(q_from, self.q_home, seed)
        if home is None:
            return [], why
        return items + [home], ""
