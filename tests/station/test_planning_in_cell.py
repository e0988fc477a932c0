"""Planning in the real cell: collision checking, IK against Drake, plans checked densely by an
independent collision query, failure reasons."""

import numpy as np
import pytest
from pydrake.geometry import Box
from pydrake.math import RigidTransform

from planning import (
    NumericIKOptions,
    PickStatus,
    PlanStatus,
    RRTConfig,
    goal_set,
    plan_pick,
    plan_rrt_connect,
    solve_ik_numeric,
    voxelize,
)
from station.bench.planning import build_suite
from station.planning_model import make_planning_model
from station.scenario import load_scenario


@pytest.fixture(scope="module")
def cell():
    scenario = load_scenario(scenario_name="empty")
    model = make_planning_model(scenario)
    checker = model.collision_checker()
    arm = model.ur5e_arm()
    return scenario, model, checker, arm


class IndependentCheck:
    """Collision test straight from the scene graph (no padding, no SceneGraphCollisionChecker)."""

    def __init__(self, model, finger_opening=0.085):
        self.model = model
        self.ctx = model.diagram.CreateDefaultContext()
        self.plant = model.diagram.plant()
        self.pc = self.plant.GetMyMutableContextFromRoot(self.ctx)
        self.sg_ctx = model.diagram.scene_graph().GetMyContextFromRoot(self.ctx)
        self.q = self.plant.GetPositions(self.pc)
        self.q[model.finger_position_indices] = finger_opening / 2

    def collides(self, q):
        full = self.q.copy()
        full[self.model.arm_position_indices] = q
        self.plant.SetPositions(self.pc, full)
        qo = self.model.diagram.scene_graph().get_query_output_port().Eval(self.sg_ctx)
        return qo.HasCollisions()

    def path_free(self, path, step=0.01):
        for a, b in zip(path[:-1], path[1:], strict=True):
            n = max(2, int(np.ceil(np.abs(b - a).max() / step)) + 1)
            for s in np.linspace(0.0, 1.0, n):
                if self.collides(a + s * (b - a)):
                    return False
        return True


def test_fk_of_the_analytic_model_matches_the_drake_tcp(cell):
    _, model, _, arm = cell
    plant = model.diagram.plant()
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        full = plant.GetPositions(ctx)
        full[model.arm_position_indices] = q
        plant.SetPositions(ctx, full)
        X = plant.CalcRelativeTransform(
            ctx, plant.world_frame(), plant.GetFrameByName("tcp")
        ).GetAsMatrix4()
        np.testing.assert_allclose(arm.fk(q), X, atol=1e-12)


def test_closed_form_ik_agrees_with_drake_numeric_ik(cell):
    _, model, _, arm = cell
    plant = model.diagram.plant()
    rng = np.random.default_rng(1)
    compared, gaps = 0, []
    for _ in range(15):
        q_true = rng.uniform(-np.pi, np.pi, 6)
        X = arm.fk(q_true)
        seed = q_true + rng.normal(0, 0.2, 6)
        tight = NumericIKOptions(position_tolerance=1e-7, orientation_tolerance=1e-6)
        numeric = solve_ik_numeric(plant, X, seed, model.arm_position_indices, options=tight)
        if not numeric.success:
            continue
        np.testing.assert_allclose(arm.fk(numeric.q)[:3, 3], X[:3, 3], atol=2e-4)
        sols = arm.ik(X).solutions(0)
        d = np.abs(sols - numeric.q).max(axis=1)
        # Drake's solution is one of the closed-form branches (to SNOPT's tolerance; other
        # branches are tenths of a radian away or more).
        assert d.min() < 0.02
        gaps.append(d.min())
        compared += 1
    assert compared >= 10
    assert np.median(gaps) < 1e-4


def test_voxelize_covers_every_point_and_merges_runs():
    rng = np.random.default_rng(0)
    P = rng.uniform([0, 0, 0], [0.2, 0.1, 0.05], (2000, 3))
    centres, sizes = voxelize(P, 0.02)
    lo, hi = centres - sizes / 2, centres + sizes / 2
    inside = np.zeros(len(P), bool)
    for a, b in zip(lo, hi, strict=True):
        inside |= np.all((P >= a - 1e-12) & (P <= b + 1e-12), axis=1)
    assert inside.all()
    # A slow reference: the set of occupied cells, counted one by one.
    cells = {tuple(np.floor(p / 0.02).astype(int)) for p in P}
    assert np.isclose(np.prod(sizes, axis=1).sum(), len(cells) * 0.02**3)
    assert len(centres) < len(cells), "runs along x are merged"


def free_top_down_config(arm, checker, p_WT):
    """A collision-free configuration with the TCP at p_WT, approaching straight down."""
    X = np.eye(4)
    X[:3, :3] = np.c_[[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]
    X[:3, 3] = p_WT
    q = arm.ik(X).solutions(0)
    return q[checker.configs_free(q)][0]


def test_perceived_points_block_and_exclusion_unblocks(cell):
    scenario, _, checker, arm = cell
    q = free_top_down_config(arm, checker, [0.5, 0.0, 0.1])
    # A cloud of an object right where the fingers are.
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.48, -0.02, 0.06], [0.52, 0.02, 0.14], (500, 3))
    assert checker.set_perceived_points(pts, voxel=0.01) > 0
    assert not checker.config_free(q)
    checker.set_perceived_points(pts, voxel=0.01, exclude=np.ones(len(pts), bool))
    assert checker.config_free(q)
    checker.clear_perceived()


def test_attached_object_collides_with_the_table(cell):
    _, _, checker, arm = cell
    q = free_top_down_config(arm, checker, [0.5, 0.0, 0.08])
    # A 20 cm tall box held at the TCP (its x: the approach, down) reaches through the table.
    assert checker.carry_body == "carried_object"
    checker.attach(Box(0.2, 0.04, 0.04), RigidTransform([0.1, 0, 0]))
    assert not checker.config_free(q)
    checker.detach()
    assert checker.config_free(q)


def test_planned_paths_are_collision_free_under_an_independent_dense_check():
    scene = build_suite(n_scenes=1, queries_per_scene=10, seed=3, log=lambda m: None)[0]
    check = IndependentCheck(scene.model)
    planned = 0
    for i, q in enumerate(scene.queries):
        goals = goal_set(scene.arm, q.X_WT, q.q_start, scene.checker)
        if len(goals) == 0:
            continue
        r = plan_rrt_connect(scene.checker, q.q_start, goals.q, RRTConfig(time_budget=2.0), seed=i)
        assert r.success, r.message
        assert check.path_free(r.path)
        np.testing.assert_allclose(r.path[0], q.q_start)
        X_end = scene.arm.fk(r.path[-1])
        assert np.min([np.abs(X_end - Xc).max() for Xc in q.X_WT]) < 1e-9
        planned += 1
    assert planned >= 8


def test_failure_reasons_in_the_cell(cell):
    scenario, _, checker, arm = cell
    home = np.asarray(scenario.arm.initial_q)
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.3]
    plan = plan_pick(arm, checker, home, far)
    assert plan.status is PickStatus.NO_REACHABLE_PREGRASP
    into_table = home.copy()
    into_table[1] = 0.3  # shoulder lifted down through the table
    assert not checker.config_free(into_table)
    r = plan_rrt_connect(checker, into_table, home[None])
    assert r.status is PlanStatus.START_IN_COLLISION
    # A perceived block where the straight joint-space move would sweep the gripper, and no
    # time: the budget ends the search.
    goal = home.copy()
    goal[0] += 2.0
    p_mid = arm.fk(0.5 * (home + goal))[:3, 3]
    checker.set_perceived_boxes(p_mid[None], np.full((1, 3), 0.2))
    try:
        assert checker.config_free(goal) and not checker.edge_free(home, goal)
        r = plan_rrt_connect(checker, home, goal[None], RRTConfig(time_budget=1e-3))
        assert r.status is PlanStatus.BUDGET_EXHAUSTED
    finally:
        checker.clear_perceived()


def test_torque_limited_timing_respects_the_torques():
    from perception import robotiq_2f85
    from planning import TimingNote, parameterize
    from planning.timing import torque_ratio
    from planning.timing.dynamics import drake_inverse_dynamics
    from station.arm_control import make_controller_plant

    spec = robotiq_2f85()
    tau_of = drake_inverse_dynamics(make_controller_plant(spec))
    path = np.array([[0.0, -1.57, 1.57, -1.57, -1.57, 0.0], [1.5, -0.6, 0.4, -1.2, -1.0, 1.0]])
    free = parameterize(path)
    need = np.abs(
        np.array(
            [
                tau_of(*s)
                for s in zip(
                    *free.trajectory.sample(np.linspace(0, free.duration, 200)), strict=True
                )
            ]
        )
    ).max(axis=0)
    # Limits below what the unconstrained trajectory needs, above what holding it up needs.
    limits = np.maximum(0.6 * need, 1.2 * np.abs(tau_of(path[0], np.zeros(6), np.zeros(6))) + 1.0)
    limits = np.maximum(limits, 1.2 * np.abs(tau_of(path[1], np.zeros(6), np.zeros(6))) + 1.0)
    timed = parameterize(path, torque_limits=limits, inverse_dynamics=tau_of)
    assert TimingNote.TORQUE_INFEASIBLE not in timed.notes
    assert torque_ratio(timed.trajectory, limits, tau_of, samples=1000) <= 1.0 + 1e-6
    assert timed.duration > free.duration
    # A limit below gravity's hold torque cannot be met by going slower.
    weak = parameterize(path, torque_limits=np.full(6, 0.5), inverse_dynamics=tau_of)
    assert TimingNote.TORQUE_INFEASIBLE in weak.notes
