"""Planning in the real cell: collision checking, IK against Drake, plans checked densely by an
independent collision query, failure reasons."""

import numpy as np
import pytest
from pydrake.geometry import Box
from pydrake.math import RigidTransform

from planning import (
    CartesianStatus,
    GraspedObject,
    GripperCommand,
    NumericIKOptions,
    PickConfig,
    PickStage,
    PickStatus,
    PlanStatus,
    RRTConfig,
    convex_from_points,
    describe_contacts,
    goal_set,
    plan_pick,
    plan_rrt_connect,
    solve_ik_numeric,
    straight_line,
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


# --- The grasped object, paddings, named contacts, pick stages --------------------------

BOX_SIZE = np.array([0.04, 0.04, 0.06])  # on the table at (0.5, 0), closed across y


def _box_pick(z_tcp=0.04):
    """The box on the table as points, and top-down grasps closing across y at its centre
    line (TCP ``z_tcp`` above the table)."""
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.5, 0.0, BOX_SIZE[2] / 2]
    grasped = GraspedObject.box(X_WO, BOX_SIZE)
    G = np.eye(4)
    G[:3, :3] = np.c_[[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]
    G[:3, 3] = [0.5, 0.0, z_tcp]
    G2 = G.copy()
    G2[:3, 1:3] *= -1  # the same grasp turned half a turn about the approach
    return grasped, np.stack([G, G2])


def test_a_lift_into_an_overhang_is_refused_with_the_object_only(cell):
    scenario, _, checker, arm = cell
    home = np.asarray(scenario.arm.initial_q)
    grasped, G = _box_pick()
    # A ledge 2 mm above the box's top, over its +x edge: clear of the fingers and the
    # housing, but in the way of the box when it is lifted.
    checker.set_perceived_boxes(np.array([[0.5375, 0.0, 0.066]]), np.array([[0.045, 0.03, 0.008]]))
    try:
        plain = plan_pick(arm, checker, home, G)
        assert plain.success, plain.message
        held = plan_pick(arm, checker, home, G, grasped=grasped)
        assert held.status is PickStatus.LIFT_FAILED and held.stage is PickStage.LIFT
        assert "lift with the object" in held.message
        assert "carried_object <-> world" in held.message  # the perceived ledge is on world
    finally:
        checker.clear_perceived()
    # In the open the same lift is fine: the box leaves the table it stood on.
    held = plan_pick(arm, checker, home, G, grasped=grasped)
    assert held.success, held.message
    assert any("table_top" in str(c) for c in held.carried_contacts)


def test_carrying_keeps_contacts_at_the_grasp_but_refuses_deeper(cell):
    _, _, checker, arm = cell
    grasped, G = _box_pick()
    q = free_top_down_config(arm, checker, G[0][:3, 3])
    X_low = G[0].copy()
    X_low[2, 3] -= 0.003  # 3 mm further into the table than the grasp
    q_low = arm.ik(X_low).solutions(0)
    q_low = q_low[np.argmin(np.abs(q_low - q).max(axis=1))]
    shape = convex_from_points(grasped.in_grasp_frame(G[0]))
    with checker.carrying(shape, RigidTransform(), grasped.width(G[0])):
        assert not checker.config_free(q), "the box stands on the table: touching it"
    with checker.carrying(shape, RigidTransform(), grasped.width(G[0]), q_grasp=q) as kept:
        assert [c.body_b for c in kept] == ["table_top"]
        assert checker.config_free(q)
        assert not checker.config_free(q_low)
        assert "carried_object <-> table_top" in describe_contacts(checker.contacts(q_low))
    assert checker.config_free(q), "paddings and attachment are restored"
    assert checker.finger_opening == pytest.approx(0.085)


def test_clearance_is_geometric_and_contacts_name_the_bodies(cell):
    scenario, _, checker, arm = cell
    q = free_top_down_config(arm, checker, [0.5, 0.0, 0.05])
    d = checker.clearance(q)
    with checker.padded(0.0):
        assert checker.clearance(q) == pytest.approx(d, abs=1e-12)
    with checker.padded(0.04):  # the fingertips are 31 mm above the table
        assert checker.clearance(q) == pytest.approx(d, abs=1e-12)
        names = {(c.body_a, c.body_b) for c in checker.contacts(q)}
        assert ("left_finger", "table_top") in names and ("right_finger", "table_top") in names
    assert checker.contacts(q) == []
    # A straight approach into the table names what collides.
    X = arm.fk(q)
    X[2, 3] = -0.01
    line = straight_line(arm, checker, q, X)
    assert line.status is CartesianStatus.IN_COLLISION
    assert "finger <-> table_top" in line.message


def test_self_collision_padding_refuses_near_self_contact():
    scenario = load_scenario(scenario_name="empty")
    model = make_planning_model(scenario)
    padded = model.collision_checker()
    bare = model.collision_checker(self_padding=0.0)
    assert padded.self_padding == 0.005 and bare.self_padding == 0.0
    rng = np.random.default_rng(4)
    Q = rng.uniform(-np.pi, np.pi, (1500, 6))
    near = np.flatnonzero(bare.configs_free(Q) & ~padded.configs_free(Q))
    assert len(near) > 0
    robot = {b for b in ("upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
                         "wrist_3_link", "shoulder_link", "base_link", "gripper_base",
                         "left_finger", "right_finger", "base_link_inertia", "base")}  # fmt: skip
    for q in Q[near[:5]]:
        contacts = padded.contacts(q)
        assert contacts and all(0.0 <= c.distance < 0.005 for c in contacts)
        assert all(c.body_a in robot and c.body_b in robot for c in contacts)


def test_approach_opening_is_the_checked_opening(cell):
    scenario, _, checker, arm = cell
    home = np.asarray(scenario.arm.initial_q)
    _, G = _box_pick()
    # Walls 3 mm outside fingers opened to 60 mm, inside fingers opened to 85 mm.
    half_gap = 0.03 + 0.019 + 0.003
    checker.set_perceived_boxes(
        np.array([[0.5, half_gap + 0.01, 0.05], [0.5, -half_gap - 0.01, 0.05]]),
        np.full((2, 3), 0.02),
    )
    try:
        wide = plan_pick(arm, checker, home, G, PickConfig(approach_opening=0.085))
        assert wide.status in (PickStatus.APPROACH_FAILED, PickStatus.NO_REACHABLE_PREGRASP)
        narrow = plan_pick(arm, checker, home, G, PickConfig(approach_opening=0.06))
        assert narrow.success, narrow.message
        assert narrow.items[0] == GripperCommand(0.06, 0.0)
        # The margin is the approach's padding: 4 mm is more than the 3 mm there is.
        tight = plan_pick(
            arm, checker, home, G, PickConfig(approach_opening=0.06, approach_margin=0.004)
        )
        assert tight.status is PickStatus.APPROACH_FAILED and "finger <-> world" in tight.message
    finally:
        checker.clear_perceived()


@pytest.mark.parametrize("stage", ["transit", "approach", "lift"])
def test_timing_failures_name_their_stage(cell, monkeypatch, stage):
    import planning.pick_plan as pp

    scenario, _, checker, arm = cell
    home = np.asarray(scenario.arm.initial_q)
    _, G = _box_pick()
    calls = []
    real = pp.timed_and_checked

    def failing(path, *args):
        calls.append(path)
        if len(calls) == ["transit", "approach", "lift"].index(stage) + 1:
            return None, "forced"
        return real(path, *args)

    monkeypatch.setattr(pp, "timed_and_checked", failing)
    plan = plan_pick(arm, checker, home, G)
    assert plan.status is PickStatus.TIMING_FAILED
    assert plan.stage is PickStage(stage)
    assert f"{stage} timing: forced" in plan.message


def test_the_lift_keeps_to_its_own_share_of_the_limits(cell):
    scenario, _, checker, arm = cell
    home = np.asarray(scenario.arm.initial_q)
    _, G = _box_pick()
    plans = {f: plan_pick(arm, checker, home, G, PickConfig(lift_factor=f)) for f in (0.25, 1.0)}
    for f, plan in plans.items():
        assert plan.success, plan.message
        lift, approach = plan.timings["lift"], plan.timings["approach"]
        ts = np.linspace(0.0, lift.duration, 200)
        v = np.array([lift.trajectory.state_at(t)[1] for t in ts])
        assert np.abs(v).max() <= f * PickConfig().vel_limits * (1 + 1e-6)
        # the approach keeps slow_factor whatever the lift's share
        va = np.array([approach.trajectory.state_at(t)[1] for t in np.linspace(0, 1, 50)])
        assert np.abs(va).max() <= 0.25 * PickConfig().vel_limits * (1 + 1e-6)
    # the same path, four times the limits: at least a third faster
    assert plans[1.0].timings["lift"].duration < 0.67 * plans[0.25].timings["lift"].duration
    with pytest.raises(Exception, match=r"lift_factor must be in \(0, 1\]"):
        PickConfig(lift_factor=0.0)
