"""``pickstation bench planning``: IK, motion planning and TOPP-RA figures on a fixed, seeded
suite of table-top queries in the default cell with settled clutter as obstacles.

Each query goes from home or a random collision-free start to a pre-grasp 10 cm above an
object, the goal given as several tool poses (different yaws about the vertical approach).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from planning.collision import ArmCollisionChecker
from planning.goals import GoalSet, goal_set
from planning.kinematics.arm_model import UR5eArm
from planning.kinematics.numeric_ik import solve_ik_numeric
from planning.rrt import RRTConfig, plan_rrt_connect
from station.bench.station import settled_clutter
from station.planning_model import PlanningModel, make_planning_model
from station.scenario import Scenario, load_scenario

PREGRASP_HEIGHT = 0.10  # m above the object's top


@dataclasses.dataclass
class Query:
    q_start: np.ndarray
    X_WT: np.ndarray  # (K,4,4) candidate tool poses
    target: str
    goals: GoalSet | None = None  # the joint goals, computed once (see _goals)


@dataclasses.dataclass
class SuiteScene:
    scenario: Scenario
    model: PlanningModel
    checker: ArmCollisionChecker
    arm: UR5eArm
    queries: list[Query]


def _settled(scenario: Scenario) -> list:
    """(ObjectGeometry, settled X_WO) of every object of the scenario's clutter."""
    station, _, _, report = settled_clutter(scenario, cameras=False)
    return [(o.geometry, report.poses[o.name]) for o in station.objects]


def _pregrasp_poses(geometry, X_WO, yaws: np.ndarray) -> np.ndarray:
    box = geometry.aabb()
    corners = np.array([[x, y, z] for x in box[:, 0] for y in box[:, 1] for z in box[:, 2]])
    pts = (X_WO.GetAsMatrix4() @ np.c_[corners, np.ones(8)].T).T[:, :3]
    centre = pts.mean(axis=0)
    top = pts[:, 2].max()
    out = np.repeat(np.eye(4)[None], len(yaws), axis=0)
    for k, yaw in enumerate(yaws):
        x = np.array([0.0, 0.0, -1.0])  # approach straight down
        y = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # closing axis
        out[k, :3, :3] = np.c_[x, y, np.cross(x, y)]
        out[k, :3, 3] = [centre[0], centre[1], top + PREGRASP_HEIGHT]
    return out


def build_suite(
    n_scenes: int = 5,
    queries_per_scene: int = 40,
    seed: int = 0,
    candidates: int = 4,
    log: Callable[[str], None] = print,
) -> list[SuiteScene]:
    """The fixed query suite: ``n_scenes`` settled clutter scenes (seeds seed..seed+n-1)."""
    suite = []
    for k in range(n_scenes):
        scenario = load_scenario(scenario_text=f"{{random_seed: {seed + k}}}")
        log(f"suite: settling scene {k + 1}/{n_scenes} ...")
        objects = _settled(scenario)
        model = make_planning_model(scenario, known_objects=objects)
        checker = model.collision_checker()
        arm = model.ur5e_arm()
        rng = np.random.default_rng([seed, k])
        home = np.asarray(scenario.arm.initial_q)
        queries = []
        for i in range(queries_per_scene):
            geometry, X_WO = objects[i % len(objects)]
            if i % 2 == 0:
                q0 = home
            else:
                while True:
                    q0 = rng.uniform(-np.pi, np.pi, 6)
                    if arm.fk(q0)[2, 3] > 0.15 and checker.config_free(q0):
                        break
            yaws = rng.uniform(0, np.pi) + np.arange(candidates) * np.pi / candidates
            queries.append(Query(q0, _pregrasp_poses(geometry, X_WO, yaws), geometry.name))
        suite.append(SuiteScene(scenario, model, checker, arm, queries))
    return suite


def _stats(ms: list[float]) -> tuple[float, float]:
    a = np.asarray(ms)
    return (float(np.median(a)), float(np.percentile(a, 95))) if len(a) else (float("nan"),) * 2


def bench_ik(suite: list[SuiteScene]) -> dict:
    """Closed-form IK (all branches, batch) vs Drake numeric IK on the same poses."""
    ours_us, ok, drake_us, drake_ok = [], [], [], []
    for scene in suite:
        X = np.concatenate([q.X_WT for q in scene.queries])
        scene.arm.ik(X[:8])  # warm up
        t0 = time.perf_counter()
        res = scene.arm.ik(X, include_twins=True)
        ours_us.append(1e6 * (time.perf_counter() - t0) / len(X))
        ok.extend(res.success.tolist())
        plant = scene.model.diagram.plant()
        seed = np.asarray(scene.scenario.arm.initial_q)
        for Xi in X[::4]:  # one candidate per query: numeric IK is slow
            t0 = time.perf_counter()
            r = solve_ik_numeric(plant, Xi, seed, scene.model.arm_position_indices)
            drake_us.append(1e6 * (time.perf_counter() - t0))
            drake_ok.append(r.success)
    return {
        "poses": int(len(ok)),
        "success_rate": float(np.mean(ok)),
        "median_us": float(np.median(ours_us)),
        "drake_poses": int(len(drake_ok)),
        "drake_success_rate": float(np.mean(drake_ok)),
        "drake_median_us": float(np.median(drake_us)),
    }


def _goals(scene: SuiteScene, q: Query) -> GoalSet:
    """The query's goal set (all collision-free IK branches), shared by both planners."""
    if q.goals is None:
        q.goals = goal_set(scene.arm, q.X_WT, q.q_start, scene.checker)
    return q.goals


def bench_plan(suite: list[SuiteScene], config: RRTConfig, seed: int = 0) -> tuple[dict, list]:
    """Our RRT-Connect over the suite. Returns the figures and the successful paths."""
    times, lengths, paths = [], [], []
    feasible = succeeded = direct = 0
    for s, scene in enumerate(suite):
        for i, q in enumerate(scene.queries):
            goals = _goals(scene, q)
            if len(goals) == 0:
                continue
            feasible += 1
            t0 = time.perf_counter()
            r = plan_rrt_connect(
                scene.checker, q.q_start, goals.q, config, seed=seed + 1000 * s + i
            )
            dt = time.perf_counter() - t0
            if r.success:
                succeeded += 1
                direct += r.iterations == 0
                times.append(1e3 * dt)
                lengths.append(r.length)
                paths.append(r.path)
    med, p95 = _stats(times)
    return {
        "queries": sum(len(s.queries) for s in suite),
        "feasible": feasible,
        "success_rate": succeeded / max(feasible, 1),
        "median_ms": med,
        "p95_ms": p95,
        "path_length_rad": float(np.median(lengths)) if lengths else float("nan"),
        # Share of successes needing no tree: a straight edge to one of the nearest goals.
        "direct_share": direct / max(succeeded, 1),
    }, paths


def bench_ompl(suite: list[SuiteScene], time_budget: float) -> dict:
    """OMPL's RRTConnect + path simplification with our collision checker (states and edges
    through the same Drake checks), on the same goal sets."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        return {"ompl_available": False}
    ou.setLogLevel(ou.LOG_ERROR)
    times, solve_times, lengths = [], [], []
    feasible = succeeded = 0
    for scene in suite:
        cc = scene.checker
        space = ob.RealVectorStateSpace(6)
        bounds = ob.RealVectorBounds(6)
        for j in range(6):
            bounds.setLow(j, float(cc.lower[j]))
            bounds.setHigh(j, float(cc.upper[j]))
        space.setBounds(bounds)

        def to_np(state) -> np.ndarray:
            return np.array([state[j] for j in range(6)])

        class Motion(ob.MotionValidator):
            def __init__(self, si, checker: ArmCollisionChecker):
                super().__init__(si)
                self.checker = checker

            def checkMotion(self, s1, s2, *args):
                return self.checker.edge_free(to_np(s1), to_np(s2))

        for q in scene.queries:
            goals = _goals(scene, q)
            if len(goals) == 0:
                continue
            feasible += 1
            si = ob.SpaceInformation(space)
            si.setStateValidityChecker(lambda s, c=cc: c.config_free(to_np(s)))
            mv = Motion(si, cc)
            si.setMotionValidator(mv)
            si.setup()
            ss = og.SimpleSetup(si)
            start = space.allocState()
            for j in range(6):
                start[j] = float(q.q_start[j])
            goal = ob.GoalStates(si)
            for g in goals.q:
                st = space.allocState()
                for j in range(6):
                    st[j] = float(g[j])
                goal.addState(st)
            ss.setStartState(start)
            ss.setGoal(goal)
            ss.setPlanner(og.RRTConnect(si))
            t0 = time.perf_counter()
            solved = ss.solve(time_budget)
            if solved and ss.haveExactSolutionPath():
                solve_times.append(1e3 * (time.perf_counter() - t0))
                ss.simplifySolution()  # OMPL's full simplification (shortcut + smooth)
                dt = time.perf_counter() - t0
                path = ss.getSolutionPath()
                P = np.array([to_np(path.getState(k)) for k in range(path.getStateCount())])
                succeeded += 1
                times.append(1e3 * dt)
                lengths.append(float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()))
    med, p95 = _stats(times)
    return {
        "ompl_available": True,
        "ompl_feasible": feasible,
        "ompl_success_rate": succeeded / max(feasible, 1),
        "ompl_median_ms": med,
        "ompl_p95_ms": p95,
        "ompl_solve_median_ms": float(np.median(solve_times)) if solve_times else float("nan"),
        "ompl_path_length_rad": float(np.median(lengths)) if lengths else float("nan"),
    }


def bench_toppra(paths: list[np.ndarray], vel: float = np.pi, acc: float = 5.0) -> dict:
    """TOPP-RA on the planned paths: our time per trajectory, our duration over Drake's
    Toppra on the same spline, grid and limits, and limit violations sampled at 1 kHz."""
    from planning.timing import limit_ratios, parameterize
    from station.bench.timing import compare_with_drake, revolute_chain_plant

    plant = revolute_chain_plant(6)
    if paths:
        parameterize(paths[0], vel, acc)  # warm up
    ms, ratios, worst, reasons = [], [], 0.0, {}
    for path in paths:
        t0 = time.perf_counter()
        res = parameterize(path, vel, acc)
        ms.append(1e3 * (time.perf_counter() - t0))
        reasons[res.reason.value] = reasons.get(res.reason.value, 0) + 1
        rv, ra = limit_ratios(res.trajectory, vel, acc, rate_hz=1000.0)
        worst = max(worst, rv, ra)
        cmp = compare_with_drake(path, vel, acc, plant=plant)
        if cmp["drake_ok"] and cmp.get("same_path", True) and cmp["drake_s"] > 0:
            ratios.append(cmp["ratio"])
    return {
        "trajectories": len(paths),
        "median_ms": float(np.median(ms)) if ms else float("nan"),
        "duration_ratio_vs_drake": float(np.median(ratios)) if ratios else float("nan"),
        "compared_with_drake": len(ratios),
        "max_limit_violation": max(0.0, worst - 1.0),
        "reasons": reasons,
    }


def bench_planning(
    n_scenes: int = 5,
    queries_per_scene: int = 40,
    seed: int = 0,
    log: Callable[[str], None] = print,
    with_ompl: bool = True,
) -> dict:
    """Every planning figure on the suite."""
    suite = build_suite(n_scenes, queries_per_scene, seed, log=log)
    out: dict = {
        "suite": {"scenes": n_scenes, "queries_per_scene": queries_per_scene, "seed": seed}
    }
    log("ik: closed form vs Drake numeric ...")
    out["ik"] = bench_ik(suite)
    config = RRTConfig(time_budget=1.0)
    log("plan: RRT-Connect + shortcutting ...")
    out["plan"], paths = bench_plan(suite, config, seed)
    if with_ompl:
        log("plan: OMPL RRTConnect + simplification ...")
        out["plan"].update(bench_ompl(suite, config.time_budget))
    log("toppra: the planned paths, ours vs Drake's Toppra ...")
    out["toppra"] = bench_toppra(paths)
    return out
