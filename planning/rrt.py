"""Joint-space motion planning: bidirectional RRT-Connect to a set of goal configurations,
with shortcutting. Deterministic for a given seed when the iteration limit, not the time
budget, ends the search."""

from __future__ import annotations

import dataclasses
import enum
import time
from typing import Protocol

import numpy as np

from planning.errors import InvalidInputError


class ConfigurationSpace(Protocol):
    """What the planner needs of a collision checker (``planning.ArmCollisionChecker`` is one)."""

    lower: np.ndarray
    upper: np.ndarray

    def config_free(self, q: np.ndarray) -> bool: ...

    def configs_free(self, Q: np.ndarray) -> np.ndarray: ...

    def edge_free(self, qa: np.ndarray, qb: np.ndarray) -> bool: ...


class PlanStatus(enum.Enum):
    """Why a plan exists or not."""

    SUCCESS = "success"
    INVALID_INPUT = "invalid input"
    START_OUTSIDE_LIMITS = "start outside the joint limits"
    START_IN_COLLISION = "start in collision"
    NO_VALID_GOAL = "no goal is inside the limits and collision-free"
    BUDGET_EXHAUSTED = "time or iteration budget exhausted"


@dataclasses.dataclass(frozen=True)
class RRTConfig:
    """Planner settings.

    step: largest extension of a tree per iteration [rad, joint-space norm];
    time_budget: wall-clock limit [s]; max_iterations: tree-growth limit;
    shortcut_iterations: random shortcut attempts after a path is found;
    sample_margin: samples are drawn, with probability ``local_sampling``, from the box
    around start and goals grown by this margin [rad] (inside the limits), else from the
    whole joint box.
    """

    step: float = 0.5
    time_budget: float = 1.0
    max_iterations: int = 20000
    shortcut_iterations: int = 60
    sample_margin: float = 1.0
    local_sampling: float = 0.5

    def __post_init__(self) -> None:
        for name in ("step", "time_budget", "sample_margin"):
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"RRTConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.max_iterations < 1 or self.shortcut_iterations < 0:
            raise InvalidInputError(
                "RRTConfig needs max_iterations >= 1 and shortcut_iterations >= 0"
            )
        if not 0 <= self.local_sampling <= 1:
            raise InvalidInputError(
                f"RRTConfig.local_sampling must be in [0, 1], got {self.local_sampling}"
            )


@dataclasses.dataclass
class PlanResult:
    """A planned joint-space path, or the reason there is none.

    path: (M,6) waypoints from start to the reached goal (empty unless SUCCESS); goal_index:
    which of the given goals was reached (-1 if none); iterations: tree-growth steps;
    time_s: wall time; message: details for a person.
    """

    status: PlanStatus
    path: np.ndarray
    goal_index: int = -1
    iterations: int = 0
    time_s: float = 0.0
    message: str = ""

    @property
    def success(self) -> bool:
        return self.status is PlanStatus.SUCCESS

    @property
    def length(self) -> float:
        """Joint-space length of the path [rad]."""
        return path_length(self.path)


def path_length(path: np.ndarray) -> float:
    """Sum of joint-space segment lengths of an (M,6) path [rad]."""
    p = np.asarray(path)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


class _Tree:
    def __init__(self, roots: np.ndarray, root_ids: np.ndarray, capacity: int = 1024):
        n = len(roots)
        self.nodes = np.empty((max(capacity, 2 * n), roots.shape[1]))
        self.nodes[:n] = roots
        self.parent = np.full(len(self.nodes), -1, dtype=int)
        self.root_id = np.full(len(self.nodes), -1, dtype=int)
        self.root_id[:n] = root_ids
        self.size = n

    def add(self, q: np.ndarray, parent: int) -> int:
        if self.size == len(self.nodes):
            self.nodes = np.vstack([self.nodes, np.empty_like(self.nodes)])
            self.parent = np.r_[self.parent, np.full(len(self.parent), -1)]
            self.root_id = np.r_[self.root_id, np.full(len(self.root_id), -1)]
        i = self.size
        self.nodes[i] = q
        self.parent[i] = parent
        self.root_id[i] = self.root_id[parent]
        self.size += 1
        return i

    def nearest(self, q: np.ndarray) -> int:
        d = np.einsum("ij,ij->i", self.nodes[: self.size] - q, self.nodes[: self.size] - q)
        return int(np.argmin(d))

    def branch(self, i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(self.nodes[i].copy())
            i = self.parent[i]
        return out  # from node i back to the root


def _steer(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    d = b - a
    n = np.linalg.norm(d)
    return b.copy() if n <= step else a + d * (step / n)


def shortcut(
    space: ConfigurationSpace, path: np.ndarray, iterations: int, rng: np.random.Generator
) -> np.ndarray:
    """Shorten a collision-free path by replacing random sub-paths with straight edges."""
    p = [np.asarray(q, dtype=float) for q in path]
    if len(p) < 3:
        return np.asarray(p)
    # First a greedy pass: from each waypoint, jump to the farthest one it sees.
    out = [p[0]]
    i = 0
    while i < len(p) - 1:
        j = len(p) - 1
        while j > i + 1 and not space.edge_free(p[i], p[j]):
            j -= 1
        out.append(p[j])
        i = j
    p = out
    for _ in range(iterations):
        if len(p) < 3:
            break
        i, j = sorted(rng.choice(len(p), size=2, replace=False))
        if j - i < 2:
            continue
        if space.edge_free(p[i], p[j]):
            p = p[: i + 1] + p[j:]
    return np.asarray(p)


def plan_rrt_connect(
    space: ConfigurationSpace,
    q_start: np.ndarray,
    goals: np.ndarray,
    config: RRTConfig = RRTConfig(),
    seed: int = 0,
) -> PlanResult:
    """Plan from ``q_start`` (6,) to any of ``goals`` (K,6): a collision-free path whose edges
    the space checks densely, shortcut. Goals outside the limits or in collision are
    dropped; the result says which goal was reached."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    q0 = np.asarray(q_start, dtype=float).reshape(-1)
    G = np.atleast_2d(np.asarray(goals, dtype=float))
    dof = len(space.lower)
    if q0.shape != (dof,) or G.ndim != 2 or G.shape[1] != dof or len(G) == 0:
        return PlanResult(
            PlanStatus.INVALID_INPUT,
            np.zeros((0, dof)),
            message=f"q_start must have shape ({dof},) and goals (K, {dof}) with K >= 1; got "
            f"{q0.shape} and {G.shape}",
        )
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(G))):
        return PlanResult(PlanStatus.INVALID_INPUT, np.zeros((0, dof)), message="non-finite input")
    if np.any(q0 < space.lower - 1e-9) or np.any(q0 > space.upper + 1e-9):
        return PlanResult(
            PlanStatus.START_OUTSIDE_LIMITS, np.zeros((0, dof)), message=f"q_start={q0}"
        )
    if not space.config_free(q0):
        return PlanResult(
            PlanStatus.START_IN_COLLISION, np.zeros((0, dof)), message=f"q_start={q0}"
        )
    ok = space.configs_free(G)
    valid = np.flatnonzero(ok)
    if len(valid) == 0:
        return PlanResult(
            PlanStatus.NO_VALID_GOAL, np.zeros((0, dof)), message=f"all {len(G)} goals rejected"
        )

    def done(path: list[np.ndarray], goal: int, iters: int) -> PlanResult:
        arr = shortcut(space, np.asarray(path), config.shortcut_iterations, rng)
        return PlanResult(PlanStatus.SUCCESS, arr, int(goal), iters, time.perf_counter() - t0)

    # Straight to the nearest goals first: most table-top queries need nothing more.
    order = valid[np.argsort(np.linalg.norm(G[valid] - q0, axis=1))]
    for g in order[:4]:
        if space.edge_free(q0, G[g]):
            return done([q0, G[g]], g, 0)

    lo = np.maximum(space.lower, np.minimum(q0, G[valid].min(axis=0)) - config.sample_margin)
    hi = np.minimum(space.upper, np.maximum(q0, G[valid].max(axis=0)) + config.sample_margin)
    start = _Tree(q0[None], np.array([-1]))
    goal = _Tree(G[valid], valid)
    a, b = start, goal
    for it in range(1, config.max_iterations + 1):
        if time.perf_counter() - t0 > config.time_budget:
            break
        if rng.random() < config.local_sampling:
            q_rand = rng.uniform(lo, hi)
        else:
            q_rand = rng.uniform(space.lower, space.upper)
        i_near = a.nearest(q_rand)
        q_new = _steer(a.nodes[i_near], q_rand, config.step)
        if not space.edge_free(a.nodes[i_near], q_new):
            a, b = b, a
            continue
        i_new = a.add(q_new, i_near)
        # Connect: grow b toward q_new until it arrives or is blocked.
        j = b.nearest(q_new)
        while True:
            q_next = _steer(b.nodes[j], q_new, config.step)
            if not space.edge_free(b.nodes[j], q_next):
                break
            j = b.add(q_next, j)
            if np.allclose(q_next, q_new):
                branch_a, branch_b = a.branch(i_new), b.branch(j)
                if a is start:
                    path = branch_a[::-1] + branch_b[1:]
                    g = b.root_id[j]
                else:
                    path = branch_b[::-1] + branch_a[1:]
                    g = a.root_id[i_new]
                return done(path, g, it)
        a, b = b, a
    return PlanResult(
        PlanStatus.BUDGET_EXHAUSTED,
        np.zeros((0, dof)),
        iterations=it,
        time_s=time.perf_counter() - t0,
        message=f"{start.size + goal.size} nodes after {it} iterations",
    )
