"""RRT-Connect on toy spaces with known answers, checked densely by an independent test."""

import numpy as np
import pytest

from planning.rrt import PlanStatus, RRTConfig, path_length, plan_rrt_connect


class BoxWorld:
    """A 6-D joint box with axis-aligned forbidden boxes; edges checked at 0.01 rad."""

    def __init__(self, obstacles, step=0.01):
        self.lower = np.full(6, -np.pi)
        self.upper = np.full(6, np.pi)
        self.obstacles = [(np.asarray(lo), np.asarray(hi)) for lo, hi in obstacles]
        self.step = step
        self.checks = 0

    def _blocked(self, Q):
        Q = np.atleast_2d(Q)
        hit = np.zeros(len(Q), bool)
        for lo, hi in self.obstacles:
            hit |= np.all((Q > lo) & (Q < hi), axis=1)
        return hit

    def config_free(self, q):
        self.checks += 1
        return bool(not self._blocked(q)[0] and np.all(q >= self.lower) and np.all(q <= self.upper))

    def configs_free(self, Q):
        return np.array([self.config_free(q) for q in np.atleast_2d(Q)])

    def edge_free(self, a, b):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / self.step)) + 1)
        s = np.linspace(0, 1, n)[:, None]
        return not self._blocked(a + s * (b - a)).any()


WALL = ([-0.2, -4, -4, -4, -4, -4], [0.2, 2.5, 4, 4, 4, 4])  # a wall in q0 with a gap at q1 > 2.5


def dense_free(world, path, step=0.005):
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / step)) + 1
        s = np.linspace(0, 1, n)[:, None]
        if world._blocked(a + s * (b - a)).any():
            return False
    return True


def test_direct_connection_when_nothing_is_in_the_way():
    w = BoxWorld([])
    r = plan_rrt_connect(w, np.zeros(6), np.full((1, 6), 0.5))
    assert r.success and len(r.path) == 2
    assert r.length == pytest.approx(np.linalg.norm(np.full(6, 0.5)))


def test_goes_around_a_wall_and_is_collision_free_densely():
    w = BoxWorld([WALL])
    start = np.r_[-1.0, np.zeros(5)]
    goal = np.r_[1.0, np.zeros(5)]
    r = plan_rrt_connect(w, start, goal[None], RRTConfig(time_budget=5.0), seed=1)
    assert r.success, r.message
    np.testing.assert_allclose(r.path[0], start)
    np.testing.assert_allclose(r.path[-1], goal)
    assert dense_free(w, r.path)
    assert r.path[:, 1].max() > 2.5, "the only way through is the gap"


def test_same_seed_same_path_and_shortcutting_helps():
    w = BoxWorld([WALL])
    start, goal = np.r_[-1.0, np.zeros(5)], np.r_[1.0, np.zeros(5)][None]
    cfg = RRTConfig(time_budget=10.0, shortcut_iterations=0)
    a = plan_rrt_connect(w, start, goal, cfg, seed=3)
    b = plan_rrt_connect(w, start, goal, cfg, seed=3)
    assert a.success and b.success
    np.testing.assert_array_equal(a.path, b.path)
    c = plan_rrt_connect(
        w, start, goal, RRTConfig(time_budget=10.0, shortcut_iterations=200), seed=3
    )
    assert c.success and c.length <= a.length + 1e-12
    # The shortest way through the gap is about 2 * hypot(1, 2.5): no path can beat it.
    assert c.length >= 2 * np.hypot(1.0, 2.5) - 1e-6


def test_reaches_one_of_several_goals_and_reports_which():
    w = BoxWorld([WALL])
    goals = np.array(
        [np.r_[1.0, np.zeros(5)], np.r_[0.0, -3.0, np.zeros(4)], np.r_[-0.5, 0.5, np.zeros(4)]]
    )
    # Goal 1 sits inside the wall; goal 2 is on the start's side and nearest.
    r = plan_rrt_connect(w, np.r_[-1.0, np.zeros(5)], goals)
    assert r.success and r.goal_index == 2


@pytest.mark.parametrize(
    "start, goals, status",
    [
        (np.zeros(6), np.full((1, 6), 0.5), PlanStatus.START_IN_COLLISION),
        (np.r_[-1.0, np.zeros(5)], np.zeros((1, 6)), PlanStatus.NO_VALID_GOAL),
        (np.r_[-4.0, np.zeros(5)], np.zeros((1, 6)), PlanStatus.START_OUTSIDE_LIMITS),
        (np.zeros(5), np.zeros((1, 6)), PlanStatus.INVALID_INPUT),
        (np.r_[np.nan, np.zeros(5)], np.zeros((1, 6)), PlanStatus.INVALID_INPUT),
    ],
)
def test_failure_reasons(start, goals, status):
    w = BoxWorld([WALL])
    r = plan_rrt_connect(w, start, goals)
    assert r.status is status and len(r.path) == 0 and r.message


def test_timeout_is_a_reason_not_a_crash():
    # A closed wall: the goal is unreachable, so only the budget can end the search.
    w = BoxWorld([([-0.2, -4, -4, -4, -4, -4], [0.2, 4, 4, 4, 4, 4])])
    r = plan_rrt_connect(
        w, np.r_[-1.0, np.zeros(5)], np.r_[1.0, np.zeros(5)][None], RRTConfig(time_budget=0.2)
    )
    assert r.status is PlanStatus.BUDGET_EXHAUSTED
    assert 0.2 <= r.time_s < 1.0


def test_path_length_helper():
    assert path_length(np.array([[0.0] * 6, [3.0, 4.0, 0, 0, 0, 0]])) == pytest.approx(5.0)
