"""Box model of a parallel-jaw gripper in the grasp frame, and collision tests with it.

Grasp frame G (graspnetAPI): x = approach, y = closing, z = x cross y, origin t (the grasp
point). For a grasp of opening ``w`` and depth ``d`` the boxes are, as intervals of
(x, y, z) in G (``h`` = finger height, ``fw`` = finger width, ``x0`` = back of the
fingers, ``-depth_base`` in graspnetAPI's evaluator):

  left finger    x in (x0, d')           y in (-w/2 - fw, -w/2)   z in (-h/2, h/2)
  right finger   x in (x0, d')           y in (w/2, w/2 + fw)     z in (-h/2, h/2)
  palm           x in (x0 - pt, x0)      y in (-pw/2, pw/2)       z in (-ph/2, ph/2)
  closing region x in (x0, d')           y in (-w/2, w/2)         z in (-h/2, h/2)

with the fingertips at d' = d + tip_offset (tip_offset = 0 in graspnetAPI), or, with
``depth_sets_tips`` (the station's gripper, ``from_spec``), at d' = 2 d + tip_offset: the
tips then reach ``depth`` past the closing line x = d, so ``depth`` is how deep the contacts
sit in the pads, measured from the fingertips, and grasps on one closing line that differ
only in depth are different finger placements (``station.trials`` places the fingers
the same way).

Opening: the finger boxes sit at the grasp's width w, or at ``open_width`` when given (the
approach with fingers opened to a fixed width), or at min(w + ``open_width_margin``,
``max_open_width``). Margin: ``padding`` > 0 grows every finger and palm box by that much
on every side (a clearance every collision test then demands); the closing region is not
padded.

Approach sweep: with ``approach_clearance`` a > 0 every finger and palm box reaches a
further a back along -x (its lower x bound becomes x0 - a, resp. x0 - pt - a). A box that
translates along its own x axis from -a to 0 sweeps exactly that longer box, so the boxes
are then the volume the open gripper sweeps on its straight approach from the pre-grasp
pose t - a * x to the grasp (as ``station.trials.run`` moves it), and every collision test
here (points, meshes, the support plane) covers the whole approach. The closing region
stays at the grasp pose (x in (x0, d')).

``GripperBoxModel.graspnet()`` gives graspnetAPI's evaluator numbers (fw = 0.01, h = 0.02,
depth_base = 0.02, palm thickness fw spanning both fingers, no approach sweep);
``GripperBoxModel.from_spec`` models the station's gripper (``station.gripper_model``): each
finger a box of pad + finger thickness, pad width high, ``finger_length`` long, ending at the
tips ``depth`` past the closing line (conservative: the real pad covers only the last
``pad_length`` of the finger; the pad centre, the TCP, is then ``depth - pad_length / 2``
past the closing line), and the palm is the housing, ``body_length`` x ``body_width`` x
``body_depth`` right behind the fingers.

Collision with a point cloud is exact for the boxes: a point strictly inside a finger or
the palm is a collision. Collision with a mesh uses sampled surface points (see
``MeshCollisionChecker``).
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
import trimesh

from perception.errors import FrameMismatchError, InvalidParameterError
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from perception.grasps.mesh_query import MeshQuery, as_query

BOX_NAMES = ("left_finger", "right_finger", "palm")
"""Order of the boxes in the arrays returned here."""

_POINT_BLOCK = 1 << 21  # grasps x points per vectorised block


@dataclasses.dataclass(frozen=True)
class GripperBoxModel:
    """Dimensions of the gripper's finger and palm boxes [m] (see the module docstring).

    Attributes:
      finger_width: finger extent along the closing axis y.
      height: finger extent along z; None uses each grasp's ``heights``.
      depth_base: fingers reach back to x = -depth_base (graspnetAPI); exclusive with
        ``finger_length``.
      finger_length: fingers reach back to x = depth - finger_length (a rigid finger of
        this length whose tip is at the grasp depth).
      palm_thickness: palm extent along x behind the fingers; None means finger_width.
      palm_width: palm extent along y; None spans both fingers (w + 2 finger_width).
      palm_height: palm extent along z; None means the finger height.
      tip_offset: fingertips at x = depth + tip_offset (0 in graspnetAPI, where the tips are
        on the closing line; half the pad length for a real gripper whose pad centre, the
        TCP, is placed on the closing line t + depth * x).
      approach_clearance: every box also covers the volume it sweeps on a straight
        approach along x from this far back (the pre-grasp distance) [m]; 0 = the gripper
        at the grasp pose only.
      depth_sets_tips: the fingertips reach ``depth`` past the closing line (x = 2 depth +
        tip_offset in G) instead of ``tip_offset`` past it (x = depth + tip_offset).
      open_width: the fingers' opening for every grasp [m]; None = per grasp, below.
      open_width_margin: added to each grasp's width when ``open_width`` is None [m].
      max_open_width: the per-grasp opening is clipped to this [m]; None = no clip.
      padding: every finger and palm box grows by this on each side [m] (a margin).
    """

    finger_width: float = 0.01
    height: float | None = 0.02
    depth_base: float | None = 0.02
    finger_length: float | None = None
    palm_thickness: float | None = None
    palm_width: float | None = None
    palm_height: float | None = None
    tip_offset: float = 0.0
    approach_clearance: float = 0.0
    depth_sets_tips: bool = False
    open_width: float | None = None
    open_width_margin: float = 0.0
    max_open_width: float | None = None
    padding: float = 0.0

    def __post_init__(self) -> None:
        if (self.depth_base is None) == (self.finger_length is None):
            raise InvalidParameterError(
                "GripperBoxModel needs exactly one of depth_base and finger_length, got "
                f"depth_base={self.depth_base}, finger_length={self.finger_length}"
            )
        for name in (
            "finger_width",
            "height",
            "finger_length",
            "palm_thickness",
            "palm_width",
            "palm_height",
            "open_width",
            "max_open_width",
        ):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InvalidParameterError(
                    f"GripperBoxModel.{name} must be a positive length [m] or None, got {v}"
                )
        for name in ("tip_offset", "approach_clearance", "open_width_margin", "padding"):
            v = getattr(self, name)
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and v >= 0):
                raise InvalidParameterError(
                    f"GripperBoxModel.{name} must be a finite length >= 0 [m], got {v!r}"
                )
        if not isinstance(self.depth_sets_tips, bool):
            raise InvalidParameterError(
                f"GripperBoxModel.depth_sets_tips must be a bool, got {self.depth_sets_tips!r}"
            )
        if self.depth_base is not None and not (
            math.isfinite(self.depth_base) and self.depth_base >= 0
        ):
            raise InvalidParameterError(
                f"GripperBoxModel.depth_base must be a length >= 0 [m], got {self.depth_base}"
            )

    @classmethod
    def graspnet(cls) -> GripperBoxModel:
        """graspnetAPI's evaluator: finger width 0.01, height 0.02, depth_base 0.02."""
        return cls()

    @classmethod
    def from_spec(
        cls,
        spec: GripperSpec,
        approach_clearance: float = 0.0,
        *,
        open_width: float | None = None,
        open_width_margin: float = 0.0,
        padding: float = 0.0,
    ) -> GripperBoxModel:
        """The station gripper of ``spec``: fingers of its length and pad size, the housing
        as the palm, optionally swept over a straight approach of ``approach_clearance`` [m],
        opened to ``open_width`` (None: each grasp's width + ``open_width_margin``, clipped
        to ``spec.max_opening``) and grown by ``padding`` [m].

        The fingertips reach ``depth`` past the closing line (``depth_sets_tips``): the pads
        hold the contacts ``depth`` in from their tips, and the TCP (pad centre) is
        ``depth - pad_length / 2`` past the closing line, as ``station.trials`` places
        it. The housing spans x in (-tcp_offset, -tcp_offset + body_length) of the TCP, as
        ``station.gripper_model.gripper_sdf`` places it (flange at x = -``spec.tcp_offset``,
        see ``GripperSpec.X_BT``). Pass the trial's
        ``TrialProtocol.approach_distance`` as ``approach_clearance`` for labels whose whole
        approach from the pre-grasp pose is collision free.
        """
        if not isinstance(spec, GripperSpec):
            raise InvalidParameterError(
                f"GripperBoxModel.from_spec needs a GripperSpec, got {type(spec).__name__}"
            )
        return cls(
            finger_width=spec.finger_thickness + spec.pad_thickness,
            height=spec.pad_width,
            depth_base=None,
            finger_length=spec.finger_length,
            palm_thickness=spec.body_length,
            palm_width=spec.body_width,
            palm_height=spec.body_depth,
            tip_offset=0.0,
            approach_clearance=approach_clearance,
            depth_sets_tips=True,
            open_width=open_width,
            open_width_margin=open_width_margin,
            max_open_width=spec.max_opening,
            padding=padding,
        )

    def with_approach_clearance(self, approach_clearance: float) -> GripperBoxModel:
        """This model swept over a straight approach of ``approach_clearance`` [m]."""
        return dataclasses.replace(self, approach_clearance=approach_clearance)

    def opening(self, widths: np.ndarray) -> np.ndarray:
        """(N,) distance between the finger boxes' inner faces for grasps of ``widths`` [m]."""
        widths = np.asarray(widths, dtype=np.float64)
        if self.open_width is not None:
            return np.full(widths.shape, float(self.open_width))
        w = widths + self.open_width_margin if self.open_width_margin else widths
        return w if self.max_open_width is None else np.minimum(w, self.max_open_width)

    def tip_points(self, grasps: GraspSet) -> np.ndarray:
        """(N, 3) centres of the fingertips' line in ``grasps.frame``: t + d' x, with d' the
        tips' x in G (depth + tip_offset, plus depth again with ``depth_sets_tips``)."""
        d = grasps.depths + self.tip_offset
        if self.depth_sets_tips:
            d = d + grasps.depths
        return grasps.translations + d[:, None] * grasps.rotations[:, :, 0]

    def local_boxes(self, grasps: GraspSet) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds in each grasp's frame G.

        Returns:
          boxes (N, 3, 2, 3): [lower, upper] corners of ``BOX_NAMES`` boxes, swept back by
            ``approach_clearance``.
          closing (N, 2, 3): [lower, upper] corners of the region between the fingers at the
            grasp pose (not swept).
        """
        n = len(grasps)
        w, d = self.opening(grasps.widths), grasps.depths + self.tip_offset
        if self.depth_sets_tips:
            d = d + grasps.depths
        h = grasps.heights if self.height is None else np.full(n, self.height)
        x0 = -np.full(n, self.depth_base) if self.depth_base is not None else d - self.finger_length
        fw = self.finger_width
        pt = fw if self.palm_thickness is None else self.palm_thickness
        pw = w + 2 * fw if self.palm_width is None else np.full(n, self.palm_width)
        ph = h if self.palm_height is None else np.full(n, self.palm_height)
        lo = np.empty((n, 3, 3))
        hi = np.empty((n, 3, 3))
        lo[:, 0] = np.stack([x0, -w / 2 - fw, -h / 2], axis=1)
        hi[:, 0] = np.stack([d, -w / 2, h / 2], axis=1)
        lo[:, 1] = np.stack([x0, w / 2, -h / 2], axis=1)
        hi[:, 1] = np.stack([d, w / 2 + fw, h / 2], axis=1)
        lo[:, 2] = np.stack([x0 - pt, -pw / 2, -ph / 2], axis=1)
        hi[:, 2] = np.stack([x0, pw / 2, ph / 2], axis=1)
        lo[:, :, 0] -= self.approach_clearance  # the approach sweep
        if self.padding:
            lo -= self.padding
            hi += self.padding
        closing = np.stack(
            [np.stack([x0, -w / 2, -h / 2], axis=1), np.stack([d, w / 2, h / 2], axis=1)], axis=1
        )
        return np.stack([lo, hi], axis=2), closing


GRASPNET_BOX_MODEL = GripperBoxModel.graspnet()


@dataclasses.dataclass(frozen=True)
class GripperBoxes:
    """Gripper boxes of N grasps in the grasp set's frame F.

    Attributes:
      X_FB: (N, 3, 4, 4) poses of the box centres (axes = the grasp's axes), ``BOX_NAMES``
        order.
      sizes: (N, 3, 3) full box extents along the grasp's x, y, z [m].
      frame: name of F.
    """

    X_FB: np.ndarray
    sizes: np.ndarray
    frame: str

    def corners(self) -> np.ndarray:
        """(N, 3, 8, 3) box corners in F."""
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, 8).T
        local = 0.5 * self.sizes[:, :, None, :] * signs[None, None]
        R = self.X_FB[:, :, :3, :3]
        return np.einsum("nbij,nbkj->nbki", R, local) + self.X_FB[:, :, None, :3, 3]


def gripper_boxes(grasps: GraspSet, model: GripperBoxModel = GRASPNET_BOX_MODEL) -> GripperBoxes:
    """Poses and sizes of each grasp's finger and palm boxes in ``grasps.frame``."""
    boxes, _ = model.local_boxes(grasps)
    centre_G = boxes.mean(axis=2)  # (N, 3, 3)
    X = np.zeros((len(grasps), 3, 4, 4))
    X[:, :, :3, :3] = grasps.rotations[:, None]
    X[:, :, :3, 3] = (
        np.einsum("nij,nbj->nbi", grasps.rotations, centre_G) + grasps.translations[:, None]
    )
    X[:, :, 3, 3] = 1.0
    return GripperBoxes(X, boxes[:, :, 1] - boxes[:, :, 0], grasps.frame)


@dataclasses.dataclass(frozen=True)
class CollisionCheck:
    """Per-grasp outcome of a collision test.

    Attributes:
      collision: (N,) bool, a finger or the palm intersects the geometry.
      points_in_collision: (N,) int, points strictly inside a finger or palm box.
      points_in_closing_region: (N,) int, points strictly between the fingers.
    """

    collision: np.ndarray
    points_in_collision: np.ndarray
    points_in_closing_region: np.ndarray


def _count_points_in_boxes(
    grasps: GraspSet, points: np.ndarray, model: GripperBoxModel, closing: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) points strictly inside the finger/palm boxes and (N,) inside the closing region.

    Points go to grasp coordinates by three (P, 3) x (3, n) products per block; the box
    structure of ``GripperBoxModel.local_boxes`` (both fingers share their x and z ranges,
    the closing region has their z range and the part x > x0 of their x range, all boxes
    centred in y and z) keeps the per-pair work to a few compares.
    """
    n, p = len(grasps), len(points)
    in_coll = np.zeros(n, dtype=np.int64)
    in_close = np.zeros(n, dtype=np.int64)
    if n == 0 or p == 0:
        return in_coll, in_close
    # float32 halves the memory traffic; coordinates are centred on the points' mean first
    # so the rounding error stays near 1e-8 of the object's size.
    centre = points.mean(axis=0)
    pts = (points - centre).astype(np.float32)
    boxes, closing_box = model.local_boxes(grasps)
    boxes = boxes.astype(np.float32)
    close_x0 = closing_box[:, 0, 0].astype(np.float32)  # the fingers' back at the grasp
    R = grasps.rotations
    off = np.einsum("nk,nkj->nj", grasps.translations - centre, R).astype(np.float32)
    R = R.astype(np.float32)
    step = max(1, _POINT_BLOCK // p)
    for s in range(0, n, step):
        sl = slice(s, s + step)
        X = pts @ R[sl, :, 0].T
        X -= off[sl, 0]
        Y = pts @ R[sl, :, 1].T
        Y -= off[sl, 1]
        np.abs(Y, out=Y)
        Z = pts @ R[sl, :, 2].T
        Z -= off[sl, 2]
        np.abs(Z, out=Z)
        b = boxes[sl]
        fxz = (X > b[:, 0, 0, 0]) & (X < b[:, 0, 1, 0]) & (Z < b[:, 0, 1, 2])
        inner, outer = b[:, 1, 0, 1], b[:, 1, 1, 1]  # fingers span |y| in (w/2, w/2 + fw)
        hit = fxz & (Y > inner) & (Y < outer)
        hit |= (X > b[:, 2, 0, 0]) & (X < b[:, 2, 1, 0]) & (Y < b[:, 2, 1, 1]) & (Z < b[:, 2, 1, 2])
        in_coll[sl] = np.count_nonzero(hit, axis=0)
        if closing:
            in_close[sl] = np.count_nonzero(fxz & (Y < inner) & (X > close_x0[sl]), axis=0)
    return in_coll, in_close


def check_point_cloud(
    grasps: GraspSet,
    points: np.ndarray,
    model: GripperBoxModel = GRASPNET_BOX_MODEL,
    *,
    points_frame: str | None = None,
    min_collision_points: int = 1,
) -> CollisionCheck:
    """Test N grasps against a point cloud (vectorised over grasps and points).

    Args:
      grasps: N grasps in frame F.
      points: (P, 3) points in the same frame F [m].
      model: the gripper's box dimensions.
      points_frame: if given, must equal ``grasps.frame`` (guards against frame mix-ups).
      min_collision_points: a grasp collides when at least this many points lie inside
        its finger or palm boxes (1 = any point; raise it to tolerate sensor noise).
    """
    if points_frame is not None and points_frame != grasps.frame:
        raise FrameMismatchError(
            f"points are in frame {points_frame!r} but the grasps in {grasps.frame!r}; "
            "transform one into the other's frame first"
        )
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidParameterError(f"points must have shape (P, 3), got {pts.shape}")
    pts = pts[np.all(np.isfinite(pts), axis=1)]  # invalid depth gives NaN points: skip them
    if min_collision_points < 1:
        raise InvalidParameterError(
            f"min_collision_points must be >= 1, got {min_collision_points}"
        )
    in_coll, in_close = _count_points_in_boxes(grasps, pts, model)
    return CollisionCheck(in_coll >= min_collision_points, in_coll, in_close)


#: The coarse pass of :func:`points_collide` uses every this-th point.
COARSE_STRIDE = 8


def points_collide(
    grasps: GraspSet,
    points: np.ndarray,
    model: GripperBoxModel = GRASPNET_BOX_MODEL,
    min_collision_points: int = 1,
) -> np.ndarray:
    """(N,) bool, the same answer as ``check_point_cloud(...).collision`` (points in the
    grasps' frame, non-finite ones skipped) without the counts, coarse to fine: every
    ``COARSE_STRIDE``-th point first (enough of them inside settles a collision exactly),
    then all points for the grasps still undecided."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if min_collision_points < 1:
        raise InvalidParameterError(
            f"min_collision_points must be >= 1, got {min_collision_points}"
        )
    hit = np.zeros(len(grasps), dtype=bool)
    if len(pts) == 0 or len(grasps) == 0:
        return hit
    if len(pts) > COARSE_STRIDE * 64:
        n, _ = _count_points_in_boxes(grasps, pts[::COARSE_STRIDE], model, closing=False)
        hit = n >= min_collision_points
    todo = np.flatnonzero(~hit)
    if len(todo):
        n, _ = _count_points_in_boxes(grasps[todo], pts, model, closing=False)
        hit[todo] = n >= min_collision_points
    return hit


class MeshCollisionChecker:
    """Gripper-versus-mesh collision by sampled surface points plus inside tests.

    Approach: the mesh surface is represented by its vertices plus area-weighted random
    surface samples at about one per ``spacing``^2 of area (capped at ``max_points``). A
    grasp collides when a sample lies strictly inside a finger or palm box, or when the
    centre of one of its boxes is inside the (closed) mesh, which catches boxes buried
    entirely in the object. Misses are possible only where the box cuts the surface in a
    patch smaller than about ``spacing`` across (thin edges, sharp tips).
    ``points_in_closing_region`` counts surface samples between the fingers.

    The grasps and the mesh must share one frame (the mesh's frame).
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh | MeshQuery,
        spacing: float = 0.002,
        rng: np.random.Generator | None = None,
        max_points: int = 50_000,
    ) -> None:
        if not (math.isfinite(spacing) and spacing > 0):
            raise InvalidParameterError(f"spacing must be a positive length [m], got {spacing}")
        self.query = as_query(mesh)
        rng = np.random.default_rng(0) if rng is None else rng
        count = int(min(max_points, math.ceil(self.query.area / spacing**2)))
        samples, _, _ = self.query.sample_surface(count, rng)
        self.surface_points = np.concatenate([self.query.vertices, samples])

    def collides(self, grasps: GraspSet, model: GripperBoxModel = GRASPNET_BOX_MODEL) -> np.ndarray:
        """(N,) bool, same answer as ``check(...).collision`` without the point counts.

        Faster: a coarse subset of the surface samples settles most colliding grasps, the
        rest of the samples and the inside test only run on the remaining ones.
        """
        n = len(grasps)
        collision = np.zeros(n, dtype=bool)
        pts = self.surface_points
        split = min(len(pts), max(256, len(pts) // 8))
        for chunk in (pts[:split], pts[split:]):
            todo = np.flatnonzero(~collision)
            if len(todo) == 0 or len(chunk) == 0:
                continue
            hit, _ = _count_points_in_boxes(grasps[todo], chunk, model, closing=False)
            collision[todo[hit > 0]] = True
        todo = np.flatnonzero(~collision)
        if len(todo):
            centres = gripper_boxes(grasps[todo], model).X_FB[:, :, :3, 3].reshape(-1, 3)
            collision[todo] = self.query.contains(centres).reshape(-1, 3).any(axis=1)
        return collision

    def check(
        self, grasps: GraspSet, model: GripperBoxModel = GRASPNET_BOX_MODEL
    ) -> CollisionCheck:
        """Collision of each grasp's gripper with the mesh (see the class docstring)."""
        in_coll, in_close = _count_points_in_boxes(grasps, self.surface_points, model)
        collision = in_coll > 0
        if len(grasps):
            centres = gripper_boxes(grasps, model).X_FB[:, :, :3, 3].reshape(-1, 3)
            todo = np.repeat(~collision, 3)  # only grasps not already known to collide
            inside = np.zeros(len(centres), dtype=bool)
            if todo.any():
                inside[todo] = self.query.contains(centres[todo])
            collision |= inside.reshape(-1, 3).any(axis=1)
        return CollisionCheck(collision, in_coll, in_close)


def check_mesh(
    grasps: GraspSet,
    mesh: trimesh.Trimesh | MeshQuery,
    model: GripperBoxModel = GRASPNET_BOX_MODEL,
    spacing: float = 0.002,
) -> CollisionCheck:
    """One-shot ``MeshCollisionChecker(mesh, spacing).check(grasps, model)``."""
    return MeshCollisionChecker(mesh, spacing).check(grasps, model)


def support_plane_collision(
    grasps: GraspSet,
    model: GripperBoxModel = GRASPNET_BOX_MODEL,
    plane_z: float = 0.0,
) -> np.ndarray:
    """(N,) bool: a finger or palm box reaches below the plane z = plane_z of ``grasps.frame``.

    Exact for boxes (a convex box crosses a plane iff one of its corners is below it).
    """
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    corners = gripper_boxes(grasps, model).corners()
    return (corners[..., 2] < plane_z).any(axis=(1, 2))


def tcp_poses(grasps: GraspSet, spec: GripperSpec) -> np.ndarray:
    """(N, 4, 4) poses of ``spec``'s TCP (the pad centre) in ``grasps.frame`` for each grasp,
    where ``GripperBoxModel.from_spec`` puts the fingers: the grasp's rotation, at
    t + (2 depth - pad_length / 2) x, so the fingertips reach ``depth`` past the closing
    line t + depth * x."""
    X = np.zeros((len(grasps), 4, 4))
    X[:, :3, :3] = grasps.rotations
    reach = 2.0 * grasps.depths - 0.5 * spec.pad_length
    X[:, :3, 3] = grasps.translations + reach[:, None] * grasps.rotations[:, :, 0]
    X[:, 3, 3] = 1.0
    return X
