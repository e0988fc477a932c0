"""``pickstation bench planning``: IK, motion planning and TOPP-RA figures on a fixed, seeded
suite of queries in the default cell with settled clutter as obstacles.

Query families (``Query.family``); every goal is several tool poses (yaws about a vertical,
top-down approach), the planner may reach any of their IK branches:

- ``table``: from home or a random collision-free start to a pre-grasp 10 cm above an object
  (mostly one straight joint-space edge);
- ``bin_to_table``: from the TCP 3.5-5 cm above the bin's floor (its walls are 12 cm) to a pre-grasp
  3 cm above an object on the table;
- ``deep_bin``: from 3 cm above an object to the TCP 3.5-5 cm above the bin's floor;
- ``over_clutter``: from the TCP 5 cm above the table beside the clutter to the same on the
  opposite side, on a line from the arm's base through the clutter's centre.

bin_to_table and deep_bin are drawn until no straight joint-space edge reaches any goal.

Both planners use one ``ArmCollisionChecker`` per scene: ours through its Python methods
(one Drake call per edge or batch), OMPL through a motion validator that makes one Drake
``CheckEdgeCollisionFree`` call per motion on a preallocated plant configuration.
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
LOW_PREGRASP_HEIGHT = 0.03  # m above the object's top, bin and over-the-clutter queries
FAMILIES = ("table", "bin_to_table", "deep_bin", "over_clutter")
BIN_CENTRE = np.array([0.05, -0.52])  # xy of the bin in W (models/scenarios) [m]
BIN_FLOOR_Z = 0.01  # top of the bin's floor [m]
BIN_FREE_HALF = 0.07  # |x|, |y| of the TCP from the bin's centre: the open gripper fits [m]
BIN_TCP_HEIGHT = (0.035, 0.05)  # TCP above the bin's floor [m] (walls: 12 cm)
LOW_TCP_Z = 0.05  # over-the-clutter start and goal height of the TCP above the table [m]
HARD_TRIES = 12  # draws per query of the bin_to_table, deep_bin and over_clutter families
CLUTTER_SIDE_OFFSET = 0.08  # how far beyond the outermost object they are [m]


@dataclasses.dataclass
class Query:
    q_start: np.ndarray
    X_WT: np.ndarray  # (K,4,4) candidate tool poses
    target: str
    goals: GoalSet | None = None  # the joint goals, computed once (see _goals)
    family: str = "table"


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


def _top_down(p_W: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """(K,4,4) TCP poses at p_W approaching straight down, closing axis at each yaw."""
    out = np.repeat(np.eye(4)[None], len(yaws), axis=0)
    for k, yaw in enumerate(yaws):
        x = np.array([0.0, 0.0, -1.0])  # approach straight down
        y = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # closing axis
        out[k, :3, :3] = np.c_[x, y, np.cross(x, y)]
        out[k, :3, 3] = p_W
    return out


def _above(geometry, X_WO) -> np.ndarray:
    """The xy centre and top z of an object's bounding box corners in W (3,)."""
    box = geometry.aabb()
    corners = np.array([[x, y, z] for x in box[:, 0] for y in box[:, 1] for z in box[:, 2]])
    pts = (X_WO.GetAsMatrix4() @ np.c_[corners, np.ones(8)].T).T[:, :3]
    centre = pts.mean(axis=0)
    return np.array([centre[0], centre[1], pts[:, 2].max()])


def _pregrasp_poses(geometry, X_WO, yaws: np.ndarray, height: float = PREGRASP_HEIGHT):
    return _top_down(_above(geometry, X_WO) + [0.0, 0.0, height], yaws)


def _free_config(arm, checker, X_WT: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
    """The collision-free IK branch of any pose in X_WT (K,4,4) nearest q_ref, or None."""
    goals = goal_set(arm, X_WT, q_ref, checker)
    if len(goals) == 0:
        return None
    return goals.q[int(np.argmin(np.linalg.norm(goals.q - q_ref, axis=1)))]


def _bin_poses(rng: np.random.Generator, candidates: int) -> np.ndarray:
    """Top-down TCP poses low in the bin: a random xy inside it, ``BIN_TCP_HEIGHT`` above its
    floor."""
    xy = BIN_CENTRE + rng.uniform(-BIN_FREE_HALF, BIN_FREE_HALF, 2)
    z = BIN_FLOOR_Z + rng.uniform(*BIN_TCP_HEIGHT)
    yaws = rng.uniform(0, np.pi) + np.arange(candidates) * np.pi / candidates
    return _top_down(np.r_[xy, z], yaws)


def _hard_queries(
    arm, checker, objects: list, home: np.ndarray, rng: np.random.Generator, n: int,
    candidates: int,
) -> list[Query]:  # fmt: skip
    """Up to ``n`` queries of each of the bin_to_table, deep_bin and over_clutter families;
    bin_to_table and deep_bin drawn until no straight joint-space edge from the start reaches
    any goal (so that they need a planner; at most ``HARD_TRIES`` draws per query)."""
    out: list[Query] = []

    def needs_planner(q0: np.ndarray, X: np.ndarray) -> bool:
        goals = goal_set(arm, X, q0, checker)
        return len(goals) > 0 and not np.any(checker.edges_free([(q0, g) for g in goals.q]))

    def yaws() -> np.ndarray:
        return rng.uniform(0, np.pi) + np.arange(candidates) * np.pi / candidates

    def bin_start() -> np.ndarray:
        while True:
            q = _free_config(arm, checker, _bin_poses(rng, candidates), home)
            if q is not None:
                return q

    tops = np.array([_above(g, X) for g, X in objects])
    for i in range(n):
        g, X_WO = objects[i % len(objects)]
        for _ in range(HARD_TRIES):
            q0, X = bin_start(), _pregrasp_poses(g, X_WO, yaws(), LOW_PREGRASP_HEIGHT)
            if needs_planner(q0, X):
                out.append(Query(q0, X, g.name, family="bin_to_table"))
                break
    for i in range(n):
        for _ in range(HARD_TRIES):
            g, X_WO = objects[i % len(objects)]
            X0 = _pregrasp_poses(g, X_WO, yaws(), LOW_PREGRASP_HEIGHT)
            q0 = _free_config(arm, checker, X0, home)
            q0 = home if q0 is None else q0
            X = _bin_poses(rng, candidates)
            if needs_planner(q0, X):
                out.append(Query(q0, X, "bin", family="deep_bin"))
                break
    centre = tops[:, :2].mean(axis=0)
    base_xy = arm.X_WB[:2, 3]
    radius = float(np.linalg.norm(tops[:, :2] - centre, axis=1).max()) + CLUTTER_SIDE_OFFSET
    made = tries = 0
    while made < n and tries < HARD_TRIES * n:
        tries += 1
        # Along the line from the arm's base through the clutter (within 0.3 rad of it):
        # the move must cross the clutter, not go round it at the same radius.
        phi = np.arctan2(centre[1] - base_xy[1], centre[0] - base_xy[0]) + rng.uniform(-0.3, 0.3)
        u = np.array([np.cos(phi), np.sin(phi)])
        z = [LOW_TCP_Z]
        q0 = _free_config(arm, checker, _top_down(np.r_[centre + radius * u, z], yaws()), home)
        X_goal = _top_down(np.r_[centre - radius * u, z], yaws())
        # Not drawn until blocked: in the settled clutter a straight edge almost always
        # clears it (no blocked one in 240 draws of one scene), so that filter leaves none.
        if q0 is None or len(goal_set(arm, X_goal, q0, checker)) == 0:
            continue
        out.append(Query(q0, X_goal, "table", family="over_clutter"))
        made += 1
    return out


def build_suite(
    n_scenes: int = 5,
    queries_per_scene: int = 40,
    seed: int = 0,
    candidates: int = 4,
    log: Callable[[str], None] = print,
) -> list[SuiteScene]:
    """The fixed query suite: ``n_scenes`` settled clutter scenes (seeds seed..seed+n-1), each
    with ``queries_per_scene`` table queries and max(2, queries_per_scene // 4) of each of
    the other families."""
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
        hard_rng = np.random.default_rng([seed, k, 1])
        n_hard = max(2, queries_per_scene // 4)
        queries += _hard_queries(arm, checker, objects, home, hard_rng, n_hard, candidates)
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


@dataclasses.dataclass
class _Record:
    family: str
    success: bool
    ms: float = float("nan")
    length: float = float("nan")
    direct: bool = False
    edges: int = 0


def _figures(records: list[_Record], queries: int) -> dict:
    """Success rate, time median / p95 [ms], median path length [rad], share of successes
    that are one straight edge, median edge checks, over ``records`` (feasible queries)."""
    ok = [r for r in records if r.success]
    med, p95 = _stats([r.ms for r in ok])
    return {
        "queries": queries,
        "feasible": len(records),
        "success_rate": len(ok) / max(len(records), 1),
        "median_ms": med,
        "p95_ms": p95,
        "path_length_rad": float(np.median([r.length for r in ok])) if ok else float("nan"),
        # Share of successes that are one straight edge (no tree, or simplified to one).
        "direct_share": sum(r.direct for r in ok) / max(len(ok), 1),
        "edge_checks_median": float(np.median([r.edges for r in ok])) if ok else float("nan"),
    }


def _by_family(records: list[_Record], counts: dict[str, int]) -> dict:
    """Overall figures and, under ``families``, the same per query family."""
    out = _figures(records, sum(counts.values()))
    out["families"] = {
        f: _figures([r for r in records if r.family == f], counts[f]) for f in counts
    }
    return out


def _family_counts(suite: list[SuiteScene]) -> dict[str, int]:
    return {f: sum(q.family == f for s in suite for q in s.queries) for f in FAMILIES}


class _CountingSpace:
    """The checker as the planner's ConfigurationSpace, counting edge checks."""

    def __init__(self, checker: ArmCollisionChecker):
        self.checker, self.lower, self.upper, self.edges = checker, checker.lower, checker.upper, 0

    def config_free(self, q: np.ndarray) -> bool:
        return self.checker.config_free(q)

    def configs_free(self, Q: np.ndarray) -> np.ndarray:
        return self.checker.configs_free(Q)

    def edge_free(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        self.edges += 1
        return self.checker.edge_free(qa, qb)


def straight_edge_share(suite: list[SuiteScene]) -> dict[str, float]:
    """Per family: share of feasible queries where the straight joint-space edge from the
    start to at least one goal (any IK branch of any candidate) is collision-free."""
    hits: dict[str, list[bool]] = {f: [] for f in FAMILIES}
    for scene in suite:
        for q in scene.queries:
            goals = _goals(scene, q)
            if len(goals):
                free = scene.checker.edges_free([(q.q_start, g) for g in goals.q])
                hits[q.family].append(bool(np.any(free)))
    return {f: float(np.mean(h)) if h else float("nan") for f, h in hits.items()}


def bench_plan(suite: list[SuiteScene], config: RRTConfig, seed: int = 0) -> tuple[dict, list]:
    """Our RRT-Connect over the suite. Returns the figures and the successful paths."""
    records, paths = [], []
    for s, scene in enumerate(suite):
        space = _CountingSpace(scene.checker)
        for i, q in enumerate(scene.queries):
            goals = _goals(scene, q)
            if len(goals) == 0:
                continue
            space.edges = 0
            t0 = time.perf_counter()
            r = plan_rrt_connect(space, q.q_start, goals.q, config, seed=seed + 1000 * s + i)
            dt = time.perf_counter() - t0
            rec = _Record(q.family, r.success, edges=space.edges)
            if r.success:
                rec.ms, rec.length, rec.direct = 1e3 * dt, r.length, r.iterations == 0
                paths.append(r.path)
            records.append(rec)
    return _by_family(records, _family_counts(suite)), paths


def _ompl_checks(ob, cc: ArmCollisionChecker, arm_idx: np.ndarray):
    """(state validity function, motion validator class) on ``cc``'s Drake checker."""
    dc = cc.drake_checker
    q_state = cc.full_q(cc.lower)

    def state_free(state) -> bool:
        q_state[arm_idx] = [state[j] for j in range(6)]
        return dc.CheckConfigCollisionFree(q_state)

    class DrakeEdges(ob.MotionValidator):
        """One Drake edge check per motion (states inside the bounds by construction)."""

        def __init__(self, si):
            super().__init__(si)
            self.qa, self.qb, self.edges = cc.full_q(cc.lower), cc.full_q(cc.lower), 0

        def checkMotion(self, s1, s2, *args):
            self.edges += 1
            self.qa[arm_idx] = [s1[j] for j in range(6)]
            self.qb[arm_idx] = [s2[j] for j in range(6)]
            return dc.CheckEdgeCollisionFree(self.qa, self.qb)

    return state_free, DrakeEdges


def bench_ompl(suite: list[SuiteScene], time_budget: float) -> dict:
    """OMPL's RRTConnect + its full path simplification on the same goal sets and the same
    Drake checker: a motion validator making one ``CheckEdgeCollisionFree`` call per motion
    (Drake interpolates and checks at the checker's edge step in C++), a state validity
    checker one ``CheckConfigCollisionFree`` per state, both on preallocated plant
    configurations (no Python per interpolated state)."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        return {"ompl_available": False}
    ou.setLogLevel(ou.LOG_ERROR)
    records, solve_ms = [], []
    for scene in suite:
        cc = scene.checker
        arm_idx = np.asarray(scene.model.arm_position_indices)
        space = ob.RealVectorStateSpace(6)
        bounds = ob.RealVectorBounds(6)
        for j in range(6):
            bounds.setLow(j, float(cc.lower[j]))
            bounds.setHigh(j, float(cc.upper[j]))
        space.setBounds(bounds)

        def to_np(state) -> np.ndarray:
            return np.array([state[j] for j in range(6)])

        state_free, motion_validator = _ompl_checks(ob, cc, arm_idx)

        for q in scene.queries:
            goals = _goals(scene, q)
            if len(goals) == 0:
                continue
            si = ob.SpaceInformation(space)
            si.setStateValidityChecker(state_free)
            mv = motion_validator(si)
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
            rec = _Record(q.family, False)
            if solved and ss.haveExactSolutionPath():
                solve_ms.append(1e3 * (time.perf_counter() - t0))
                ss.simplifySolution()  # OMPL's full simplification (shortcut + smooth)
                dt = time.perf_counter() - t0
                path = ss.getSolutionPath()
                P = np.array([to_np(path.getState(k)) for k in range(path.getStateCount())])
                rec = _Record(
                    q.family,
                    True,
                    1e3 * dt,
                    float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()),
                    len(P) == 2,
                )
            rec.edges = mv.edges
            records.append(rec)
    out = {"ompl_available": True, **_by_family(records, _family_counts(suite))}
    out["solve_median_ms"] = float(np.median(solve_ms)) if solve_ms else float("nan")
    return out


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
    out["suite"]["straight_edge_free_share"] = straight_edge_share(suite)
    log("plan: RRT-Connect + shortcutting ...")
    out["plan"], paths = bench_plan(suite, config, seed)
    if with_ompl:
        log("plan: OMPL RRTConnect + simplification ...")
        out["plan"]["ompl"] = bench_ompl(suite, config.time_budget)
    log("toppra: the planned paths, ours vs Drake's Toppra ...")
    out["toppra"] = bench_toppra(paths)
    return out
