"""Collision checking of the arm (and gripper) against known and perceived geometry.

A thin, typed layer over Drake's ``SceneGraphCollisionChecker``. Planning works in the 6 arm
joints; the checker's model may have more positions (the two finger joints), which are held at
a set opening. Environment geometry comes from the model itself (table, bin: what the cell
knows) plus two runtime groups: ``perceived`` boxes made from a point cloud, and an
``attached`` object carried by the gripper (``carrying``: the lift and the transport).

Paddings [m]: a configuration collides when a robot body comes closer than the pair's padding
to the environment (``padding``) or to a non-adjacent robot body (``self_padding``; the carried
object counts as a robot body). Distances reported here (``clearance``, ``contacts``) are
geometric signed distances, the padding not subtracted.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator, Sequence

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import Box, Convex, InMemoryMesh, Shape
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex
from pydrake.planning import RobotDiagram, SceneGraphCollisionChecker

from planning.errors import InvalidInputError

PERCEIVED = "perceived"
ATTACHED = "attached"


class CollisionSetupError(InvalidInputError):
    """The checker was given inconsistent model data; the message says what is valid."""


@dataclasses.dataclass(frozen=True)
class Contact:
    """A pair closer than its padding: body names, geometric signed distance [m] (negative:
    penetration) and the pair's padding [m]."""

    body_a: str
    body_b: str
    distance: float
    padding: float
    index_a: int = -1
    index_b: int = -1

    def __str__(self) -> str:
        return f"{self.body_a} <-> {self.body_b} ({1e3 * self.distance:.1f} mm)"


def describe_contacts(contacts: Sequence[Contact], limit: int = 3) -> str:
    """'a <-> b (d mm), ...' of the closest pairs, for failure messages."""
    if not contacts:
        return "no pair closer than its padding"
    text = ", ".join(str(c) for c in contacts[:limit])
    return text + (f" and {len(contacts) - limit} more" if len(contacts) > limit else "")


def convex_from_points(points: np.ndarray, name: str = "carried") -> Convex:
    """A Drake ``Convex`` shape: the convex hull of (N,3) points [m] (N >= 4, not coplanar)."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(P) < 4 or not np.all(np.isfinite(P)):
        raise CollisionSetupError(f"a convex hull needs >= 4 finite points, got {len(P)}")
    if np.linalg.matrix_rank(P - P.mean(axis=0), tol=1e-9) < 3:
        raise CollisionSetupError("the points of a convex hull must not be coplanar")
    text = "".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in P)
    return Convex(InMemoryMesh(mesh_file=MemoryFile(text, ".obj", name)))


def voxelize(
    points: np.ndarray, voxel: float, min_points: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Occupied voxels of a point cloud, merged into boxes along x.

    Args:
      points: (N,3) points in W [m]; NaN rows are ignored.
      voxel: edge length [m].
      min_points: a voxel needs this many points to count (rejects stray noise).
    Returns (centres (M,3), sizes (M,3)) of axis-aligned boxes covering the occupied voxels.
    """
    if voxel <= 0:
        raise CollisionSetupError(f"voxel size must be > 0 m, got {voxel}")
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    keys = np.floor(P / voxel).astype(np.int64)
    uniq, counts = np.unique(keys, axis=0, return_counts=True)
    uniq = uniq[counts >= min_points]
    if len(uniq) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    # Merge runs of consecutive x cells that share (y, z): fewer, longer boxes.
    order = np.lexsort((uniq[:, 0], uniq[:, 2], uniq[:, 1]))
    u = uniq[order]
    new_run = np.ones(len(u), dtype=bool)
    new_run[1:] = (u[1:, 1] != u[:-1, 1]) | (u[1:, 2] != u[:-1, 2]) | (u[1:, 0] != u[:-1, 0] + 1)
    starts = np.flatnonzero(new_run)
    ends = np.r_[starts[1:], len(u)] - 1
    x0, x1 = u[starts, 0], u[ends, 0] + 1
    centres = np.c_[0.5 * (x0 + x1), u[starts, 1] + 0.5, u[starts, 2] + 0.5] * voxel
    sizes = np.c_[(x1 - x0), np.ones(len(starts)), np.ones(len(starts))] * voxel
    return centres, sizes


class ArmCollisionChecker:
    """Collision queries for 6-joint arm configurations.

    Args:
      model: a RobotDiagram (plant + scene graph) of the cell.
      robot_instances: model instances that move with the arm (arm and gripper).
      arm_position_indices: the 6 arm joints' indices in the plant's positions.
      finger_position_indices: finger joints held at ``finger_opening`` / 2 each (may be empty).
      finger_opening: gripper opening used for checks [m].
      padding: distance robot-environment pairs must keep [m].
      self_padding: distance non-adjacent robot bodies (and the carried object and the arm)
        must keep [m]. Bodies joined by a joint or welded together are never checked.
      edge_step: largest joint-space step between checked states on an edge [rad, Euclidean
        norm of the 6 arm joints].
      carry_body: the robot body a carried object is attached to (a body welded at the TCP,
        so that its paddings are its own; ``gripper_base`` works, sharing the housing's).
      touch_bodies: robot bodies a carried object may touch (the fingers holding it).
    """

    def __init__(
        self,
        model: RobotDiagram,
        robot_instances: list[ModelInstanceIndex],
        arm_position_indices: list[int],
        finger_position_indices: list[int] = (),
        finger_opening: float = 0.085,
        padding: float = 0.01,
        self_padding: float = 0.005,
        edge_step: float = 0.01,
        carry_body: str = "gripper_base",
        touch_bodies: Sequence[str] = (),
    ):
        if len(arm_position_indices) != 6:
            raise CollisionSetupError(
                f"arm_position_indices needs the 6 arm joints, got {len(arm_position_indices)}"
            )
        if not (padding >= 0 and self_padding >= 0 and edge_step > 0):
            raise CollisionSetupError(
                "padding and self_padding must be >= 0 m and edge_step > 0 rad, got "
                f"{padding}, {self_padding}, {edge_step}"
            )
        self._checker = SceneGraphCollisionChecker(
            model=model,
            robot_model_instances=list(robot_instances),
            edge_step_size=edge_step,
            env_collision_padding=padding,
            self_collision_padding=self_padding,
        )
        self._padding = float(padding)
        self._self_padding = float(self_padding)
        self._plant = model.plant()
        self._arm = np.asarray(arm_position_indices, dtype=int)
        self._fingers = np.asarray(finger_position_indices, dtype=int)
        self._q_template = self._checker.GetZeroConfiguration().copy()
        self.set_finger_opening(finger_opening)
        lower = self._plant.GetPositionLowerLimits()[self._arm]
        upper = self._plant.GetPositionUpperLimits()[self._arm]
        self.lower, self.upper = lower, upper
        self.edge_step = float(edge_step)
        self._carry_body = self._body(carry_body, "carry_body")
        self._touch = [self._body(n, "touch_bodies") for n in touch_bodies]
        self._carrying = False
        self._unfilter_on_detach: list = []

    def _body(self, name: str, what: str):
        if not self._plant.HasBodyNamed(name):
            raise CollisionSetupError(f"{what}: the model has no body named {name!r}")
        body = self._plant.GetBodyByName(name)
        if not self._checker.IsPartOfRobot(body):
            raise CollisionSetupError(f"{what}: {name!r} is not a robot body")
        return body

    @property
    def padding(self) -> float:
        """Current robot-environment padding [m]."""
        return self._padding

    @property
    def self_padding(self) -> float:
        """Robot-robot padding [m]."""
        return self._self_padding

    def set_padding(self, padding: float) -> None:
        """Change the robot-environment padding [m] (e.g. less for the final approach)."""
        if not padding >= 0:
            raise CollisionSetupError(f"padding must be >= 0 m, got {padding}")
        self._checker.SetPaddingAllRobotEnvironmentPairs(float(padding))
        self._padding = float(padding)

    @contextlib.contextmanager
    def padded(self, padding: float) -> Iterator[None]:
        """Check with ``padding`` [m] inside the ``with`` block, then restore the previous."""
        previous = self._checker.GetPaddingMatrix().copy()
        previous_value = self._padding
        self.set_padding(padding)
        try:
            yield
        finally:
            self._checker.SetPaddingMatrix(previous)
            self._padding = previous_value

    @property
    def drake_checker(self) -> SceneGraphCollisionChecker:
        """The underlying Drake checker (full plant configurations)."""
        return self._checker

    @property
    def finger_opening(self) -> float:
        """The opening [m] the fingers are held at for checks (0 without finger joints)."""
        return float(2 * self._q_template[self._fingers[0]]) if len(self._fingers) else 0.0

    def set_finger_opening(self, width: float) -> None:
        """Hold the fingers at ``width`` [m] (each finger at half) for later checks."""
        if not (np.isfinite(width) and width >= 0):
            raise CollisionSetupError(f"finger opening must be a finite width >= 0 m, got {width}")
        if len(self._fingers):
            self._q_template[self._fingers] = 0.5 * float(width)

    @contextlib.contextmanager
    def fingers_at(self, width: float) -> Iterator[None]:
        """Hold the fingers at ``width`` [m] inside the ``with`` block, then restore."""
        previous = self.finger_opening
        self.set_finger_opening(width)
        try:
            yield
        finally:
            self.set_finger_opening(previous)

    def full_q(self, q: np.ndarray) -> np.ndarray:
        """The plant configuration for arm joints ``q`` (6,)."""
        out = self._q_template.copy()
        out[self._arm] = q
        return out

    def in_limits(self, q: np.ndarray) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - 1e-12) and np.all(q <= self.upper + 1e-12))

    def config_free(self, q: np.ndarray) -> bool:
        """True if ``q`` (6,) is inside the joint limits and collision-free."""
        return self.in_limits(q) and bool(self._checker.CheckConfigCollisionFree(self.full_q(q)))

    def configs_free(self, Q: np.ndarray) -> np.ndarray:
        """(N,) bools for configurations Q (N,6), checked in parallel where Drake can."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        full = [self.full_q(q) for q in Q]
        free = np.asarray(self._checker.CheckConfigsCollisionFree(full), dtype=bool)
        inside = np.all((Q >= self.lower - 1e-12) & (Q <= self.upper + 1e-12), axis=1)
        return free & inside

    def edge_free(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        """True if the straight joint-space segment qa -> qb is free at ``edge_step``
        (both ends and interpolated states at most ``edge_step`` apart)."""
        return bool(self._checker.CheckEdgeCollisionFree(self.full_q(qa), self.full_q(qb)))

    def edges_free(self, pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """(N,) bools for several edges, in parallel where Drake can."""
        edges = [(self.full_q(a), self.full_q(b)) for a, b in pairs]
        return np.asarray(self._checker.CheckEdgesCollisionFree(edges), dtype=bool)

    def _pairs(self, q: np.ndarray, influence: float) -> list[Contact]:
        """Every unfiltered pair within ``influence`` [m] of q (6,), geometric distances."""
        c = self._checker.CalcRobotClearance(self.full_q(q), float(influence))
        pad = self._checker.GetPaddingMatrix()
        out = []
        for a, b, d in zip(c.robot_indices(), c.other_indices(), c.distances(), strict=True):
            p = float(pad[int(a), int(b)])
            name_a, name_b = self._plant.get_body(a).name(), self._plant.get_body(b).name()
            # Drake's distances have the pair's padding subtracted: add it back.
            out.append(Contact(name_a, name_b, float(d) + p, p, int(a), int(b)))
        return sorted(out, key=lambda k: k.distance - k.padding)

    def clearance(self, q: np.ndarray) -> float:
        """Smallest geometric signed distance [m] from the robot (and a carried object) to
        anything it is checked against, padding not subtracted (inf if nothing within 1 m)."""
        pairs = self._pairs(q, 1.0 + self._checker.GetLargestPadding())
        return min((p.distance for p in pairs), default=float("inf"))

    def contacts(self, q: np.ndarray) -> list[Contact]:
        """The pairs that make ``q`` (6,) collide: closer than their padding, most violated
        first (empty when q is collision-free)."""
        margin = max(self._checker.GetLargestPadding(), 0.0) + 0.01
        return [p for p in self._pairs(q, margin) if p.distance < p.padding]

    def first_collision_on_edge(
        self, qa: np.ndarray, qb: np.ndarray
    ) -> tuple[float, list[Contact]]:
        """Where the edge qa -> qb first collides, as a fraction of it, and the pairs there;
        (1.0, []) when the edge is free (states at most ``edge_step`` apart)."""
        qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
        n = max(2, int(np.ceil(np.linalg.norm(qb - qa) / self.edge_step)) + 1)
        s = np.linspace(0.0, 1.0, n)
        Q = qa + s[:, None] * (qb - qa)
        bad = np.flatnonzero(~self.configs_free(Q))
        if len(bad) == 0:
            return 1.0, []
        return float(s[bad[0]]), self.contacts(Q[bad[0]])

    # Environment from perception.
    def set_perceived_boxes(self, centres: np.ndarray, sizes: np.ndarray) -> int:
        """Replace the perceived obstacles by axis-aligned boxes in W; returns the count."""
        self._checker.RemoveAllAddedCollisionShapes(PERCEIVED)
        centres = np.asarray(centres, dtype=float).reshape(-1, 3)
        sizes = np.asarray(sizes, dtype=float).reshape(-1, 3)
        if len(centres) != len(sizes):
            raise CollisionSetupError(f"{len(centres)} box centres but {len(sizes)} sizes")
        world = self._plant.world_body()
        for c, s in zip(centres, sizes, strict=True):
            self._checker.AddCollisionShapeToBody(PERCEIVED, world, Box(*s), RigidTransform(c))
        return len(centres)

    def set_perceived_points(
        self,
        points_W: np.ndarray,
        voxel: float = 0.02,
        exclude: np.ndarray | None = None,
        min_points: int = 2,
    ) -> int:
        """Perceived obstacles from a point cloud (N,3) in W: voxels of ``voxel`` m with at least
        ``min_points`` points. ``exclude`` (N,) bool drops points (the object to be grasped).
        Returns the number of boxes."""
        P = np.asarray(points_W, dtype=float).reshape(-1, 3)
        if exclude is not None:
            ex = np.asarray(exclude, dtype=bool)
            if ex.shape != (len(P),):
                raise CollisionSetupError(f"exclude must have shape ({len(P)},), got {ex.shape}")
            P = P[~ex]
        return self.set_perceived_boxes(*voxelize(P, voxel, min_points))

    def set_perceived_hulls(
        self,
        point_sets: Sequence[np.ndarray],
        loose_points: np.ndarray | None = None,
        voxel: float = 0.02,
        min_points: int = 2,
    ) -> int:
        """Replace the perceived obstacles by the convex hull of each point set (N_i, 3) in W
        (one per perceived object: a few shapes instead of hundreds of voxels; a set that
        spans no volume becomes voxels) plus ``loose_points`` (M, 3) as voxels of ``voxel``
        [m]. Returns the number of shapes."""
        self._checker.RemoveAllAddedCollisionShapes(PERCEIVED)
        world = self._plant.world_body()
        loose = [np.asarray(loose_points, float).reshape(-1, 3)] if loose_points is not None else []
        n = 0
        for k, P in enumerate(point_sets):
            P = np.asarray(P, dtype=float).reshape(-1, 3)
            try:
                shape = convex_from_points(P, f"perceived_{k}")
            except CollisionSetupError:
                loose.append(P)
                continue
            self._checker.AddCollisionShapeToBody(PERCEIVED, world, shape, RigidTransform())
            n += 1
        if loose:
            centres, sizes = voxelize(np.concatenate(loose), voxel, min_points)
            for c, sz in zip(centres, sizes, strict=True):
                self._checker.AddCollisionShapeToBody(PERCEIVED, world, Box(*sz), RigidTransform(c))
            n += len(centres)
        return n

    def clear_perceived(self) -> None:
        self._checker.RemoveAllAddedCollisionShapes(PERCEIVED)

    # A grasped object.
    @property
    def carry_body(self) -> str:
        """Name of the body a carried object is attached to."""
        return self._carry_body.name()

    def attach(self, shape: Shape, X_CO: RigidTransform) -> None:
        """Carry ``shape`` rigidly on ``carry_body`` (pose X_CO in that body's frame); the
        touch bodies (fingers) may touch it. It replaces an attached shape."""
        self._checker.RemoveAllAddedCollisionShapes(ATTACHED)
        if not self._checker.AddCollisionShapeToBody(ATTACHED, self._carry_body, shape, X_CO):
            raise CollisionSetupError(f"could not attach a shape to {self.carry_body!r}")
        for body in self._touch:
            if not self._checker.IsCollisionFilteredBetween(self._carry_body, body):
                self._checker.SetCollisionFilteredBetween(self._carry_body, body, True)
                self._unfilter_on_detach.append(body)

    def detach(self) -> None:
        """Remove the carried shape (and the touch filters ``attach`` added)."""
        self._checker.RemoveAllAddedCollisionShapes(ATTACHED)
        for body in self._unfilter_on_detach:
            self._checker.SetCollisionFilteredBetween(self._carry_body, body, False)
        self._unfilter_on_detach = []

    @contextlib.contextmanager
    def carrying(
        self,
        shape: Shape,
        X_CO: RigidTransform,
        finger_opening: float,
        q_grasp: np.ndarray | None = None,
        allowance: float = 0.001,
    ) -> Iterator[list[Contact]]:
        """Check with ``shape`` attached (pose X_CO on ``carry_body``) and the fingers at
        ``finger_opening`` [m] inside the ``with`` block; restore paddings, fingers and the
        attachment afterwards.

        With ``q_grasp`` (6,), pairs of the carried object that are closer than their padding
        there (its support, a neighbour leaning on it, both at the grasp by definition) get
        the padding ``distance at q_grasp - allowance`` [m]: moves from the grasp may keep or
        end such a contact but not push ``allowance`` deeper into it. Yields those contacts.
        """
        if not allowance >= 0:
            raise CollisionSetupError(f"allowance must be >= 0 m, got {allowance}")
        if self._carrying:
            raise CollisionSetupError("already carrying an object; leave that block first")
        pads = self._checker.GetPaddingMatrix().copy()
        opening = self.finger_opening
        self._carrying = True
        try:
            self.set_finger_opening(finger_opening)
            self.attach(shape, X_CO)
            relaxed: list[Contact] = []
            if q_grasp is not None:
                carried = int(self._carry_body.index())
                closest: dict[int, Contact] = {}  # per body: its closest geometry pair
                for c in self.contacts(np.asarray(q_grasp, dtype=float)):
                    if carried not in (c.index_a, c.index_b):
                        continue
                    other = c.index_b if c.index_a == carried else c.index_a
                    if other not in closest or c.distance < closest[other].distance:
                        closest[other] = c
                for other, c in closest.items():
                    self._checker.SetPaddingBetween(
                        self._carry_body.index(),
                        BodyIndex(other),
                        min(c.padding, c.distance - allowance),
                    )
                    relaxed.append(c)
            yield relaxed
        finally:
            self.detach()
            self._checker.SetPaddingMatrix(pads)
            self.set_finger_opening(opening)
            self._carrying = False
