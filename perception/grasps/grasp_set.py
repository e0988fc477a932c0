"""A set of parallel-jaw grasps as arrays, in graspnetAPI's convention.

Convention (graspnetAPI, see DESIGN.md): for grasp i, ``rotations[i]`` has columns
x = approach direction, y = closing direction (finger axis), z = x cross y, and
``translations[i]`` is the grasp point t; the fingers reach from about t - depth_base * x to
t + depth * x and the jaws close along the line through t + depth * x. All poses are
expressed in the frame named by ``frame`` (e.g. "camera", "world", "object"):
``rotations[i], translations[i]`` is X_FG_i, the grasp frame G_i in frame F. Units are SI:
metres for widths, heights, depths and translations.

A set converts losslessly to and from graspnetAPI's ``GraspGroup`` arrays: float64 rows of
17 values ``[score, width, height, depth, R (9, row-major), t (3), object_id]``.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from perception.errors import FrameMismatchError, InvalidGraspSetError

GRASPNET_ROW_LENGTH = 17
"""Number of floats in one graspnetAPI grasp row."""

ROTATION_TOLERANCE = 1e-4
"""Largest accepted entry of |R^T R - I| and |det R - 1| (float32 detector outputs pass)."""

UNKNOWN_OBJECT_ID = -1
"""Object id of grasps not tied to a known object (graspnetAPI's default)."""

if TYPE_CHECKING:
    from perception.grasps.gripper import GripperSpec


def _as_float_array(name: str, value: Any, shape_tail: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(N" + "".join(f", {d}" for d in shape_tail) + ")"
        raise InvalidGraspSetError(f"GraspSet.{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr.reshape(len(arr), -1)))[0, 0])
        raise InvalidGraspSetError(
            f"GraspSet.{name} must be finite; grasp {bad} has a NaN or infinite value"
        )
    return arr


def _check_rotations(R: np.ndarray, tol: float = ROTATION_TOLERANCE) -> None:
    if len(R) == 0:
        return
    err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > tol) | (np.abs(det - 1.0) > tol))
    if len(bad):
        i = int(bad[0])
        raise InvalidGraspSetError(
            f"GraspSet.rotations must be proper rotations (R^T R = I, det R = +1, within {tol}); "
            f"grasp {i} has max|R^T R - I| = {err[i]:.3g} and det = {det[i]:.6g} "
            f"({len(bad)} invalid in total)"
        )


def rigid_matrix(X: Any, name: str) -> np.ndarray:
    """A 4x4 float array from a 4x4 array or anything with ``GetAsMatrix4`` (RigidTransform)."""
    if hasattr(X, "GetAsMatrix4"):
        X = X.GetAsMatrix4()
    M = np.asarray(X, dtype=np.float64)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise InvalidGraspSetError(f"{name} must be a finite 4x4 rigid transform, got {M.shape}")
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise InvalidGraspSetError(f"{name} must have last row [0, 0, 0, 1], got {M[3]}")
    _check_rotations(M[None, :3, :3])
    return M


@dataclasses.dataclass(frozen=True, eq=False)
class GraspSet:
    """N parallel-jaw grasps expressed in frame ``frame`` (graspnetAPI convention, SI units).

    Attributes:
      rotations: (N, 3, 3) R_FG, columns = approach x, closing y, z = x cross y.
      translations: (N, 3) p_FG, the grasp points [m].
      widths: (N,) jaw opening [m], >= 0.
      heights: (N,) finger height along z [m], >= 0.
      depths: (N,) how far the fingertips reach past t along x [m].
      scores: (N,) quality; higher is better.
      object_ids: (N,) int64 object index, ``UNKNOWN_OBJECT_ID`` (-1) when unknown.
      frame: name of the frame F the poses are expressed in.

    Arrays are converted to float64 (int64 for ids) and validated at construction; a
    violation raises ``InvalidGraspSetError`` saying which field and what is valid. Treat
    the arrays as read-only (they are marked non-writeable).
    """

    rotations: np.ndarray
    translations: np.ndarray
    widths: np.ndarray
    heights: np.ndarray
    depths: np.ndarray
    scores: np.ndarray
    object_ids: np.ndarray
    frame: str

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise InvalidGraspSetError(
                f"GraspSet.frame must be a non-empty string, got {self.frame!r}"
            )
        R = _as_float_array("rotations", self.rotations, (3, 3))
        n = len(R)
        fields: dict[str, np.ndarray] = {"rotations": R}
        fields["translations"] = _as_float_array("translations", self.translations, (3,))
        for name in ("widths", "heights", "depths", "scores"):
            fields[name] = _as_float_array(name, getattr(self, name), ())
        ids_in = np.asarray(self.object_ids)
        if ids_in.ndim != 1:
            raise InvalidGraspSetError(
                f"GraspSet.object_ids must have shape (N,), got {ids_in.shape}"
            )
        if ids_in.dtype.kind == "f":
            if not np.all(np.isfinite(ids_in)) or np.any(ids_in != np.round(ids_in)):
                raise InvalidGraspSetError("GraspSet.object_ids must be integers")
        elif ids_in.dtype.kind not in "iub" and len(ids_in):
            raise InvalidGraspSetError(
                f"GraspSet.object_ids must be integers, got dtype {ids_in.dtype}"
            )
        fields["object_ids"] = ids_in.astype(np.int64)
        for name, arr in fields.items():
            if len(arr) != n:
                raise InvalidGraspSetError(
                    f"GraspSet fields must all have length N = len(rotations) = {n}; "
                    f"{name} has length {len(arr)}"
                )
        _check_rotations(R)
        for name in ("widths", "heights"):
            neg = np.flatnonzero(fields[name] < 0)
            if len(neg):
                raise InvalidGraspSetError(
                    f"GraspSet.{name} must be >= 0 [m]; grasp {int(neg[0])} has "
                    f"{fields[name][neg[0]]}"
                )
        for name, arr in fields.items():
            if arr is getattr(self, name) and arr.flags.writeable:
                arr = arr.copy()  # do not freeze the caller's array
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def empty(cls, frame: str) -> GraspSet:
        """A set of zero grasps in ``frame``."""
        z = np.zeros(0)
        return cls(np.zeros((0, 3, 3)), np.zeros((0, 3)), z, z, z, z, np.zeros(0, int), frame)

    @classmethod
    def from_matrices(
        cls,
        X_FG: np.ndarray,
        widths: np.ndarray | float,
        *,
        frame: str,
        heights: np.ndarray | float = 0.02,
        depths: np.ndarray | float = 0.02,
        scores: np.ndarray | float = 0.0,
        object_ids: np.ndarray | int = UNKNOWN_OBJECT_ID,
    ) -> GraspSet:
        """Grasps from (N, 4, 4) poses X_FG; scalar fields broadcast to (N,)."""
        X = np.asarray(X_FG, dtype=np.float64)
        if X.ndim != 3 or X.shape[1:] != (4, 4):
            raise InvalidGraspSetError(f"X_FG must have shape (N, 4, 4), got {X.shape}")
        n = len(X)

        def b(v: Any) -> np.ndarray:
            return np.broadcast_to(np.asarray(v), (n,)).copy()

        return cls(
            X[:, :3, :3],
            X[:, :3, 3],
            b(widths),
            b(heights),
            b(depths),
            b(scores),
            b(object_ids),
            frame,
        )

    @classmethod
    def from_graspnet_array(cls, arr: np.ndarray, frame: str) -> GraspSet:
        """Grasps from graspnetAPI rows (N, 17) ``[score, width, height, depth, R, t, id]``."""
        a = np.asarray(arr)
        if a.ndim == 1 and a.shape[0] == GRASPNET_ROW_LENGTH:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != GRASPNET_ROW_LENGTH:
            raise InvalidGraspSetError(
                f"a graspnetAPI grasp array must have shape (N, {GRASPNET_ROW_LENGTH}), got "
                f"{a.shape}"
            )
        if a.dtype.kind not in "fiu":
            raise InvalidGraspSetError(
                f"a graspnetAPI grasp array must be numeric (float64), got dtype {a.dtype}"
            )
        a = a.astype(np.float64)
        ids = a[:, 16]
        if not np.all(np.isfinite(ids)) or np.any(ids != np.round(ids)):
            raise InvalidGraspSetError(
                "column 16 (object_id) of a graspnetAPI array must hold integers"
            )
        return cls(
            rotations=a[:, 4:13].reshape(-1, 3, 3),
            translations=a[:, 13:16],
            widths=a[:, 1],
            heights=a[:, 2],
            depths=a[:, 3],
            scores=a[:, 0],
            object_ids=ids.astype(np.int64),
            frame=frame,
        )

    @classmethod
    def load_npy(cls, path: str | os.PathLike[str], frame: str) -> GraspSet:
        """Load a graspnetAPI ``GraspGroup.save_npy`` file (float (N, 17); never unpickles)."""
        try:
            arr = np.load(path, allow_pickle=False)
        except ValueError as e:  # object arrays need pickle: refuse them
            raise InvalidGraspSetError(
                f"{os.fspath(path)!r} is not a plain numeric .npy grasp array: {e}"
            ) from e
        if not isinstance(arr, np.ndarray):
            raise InvalidGraspSetError(
                f"{os.fspath(path)!r} must hold one (N, 17) array saved with numpy.save, "
                "not an .npz archive"
            )
        return cls.from_graspnet_array(arr, frame)

    # ------------------------------------------------------------------ conversions
    def to_graspnet_array(self) -> np.ndarray:
        """(N, 17) float64 rows ``[score, width, height, depth, R (row-major), t, id]``."""
        n = len(self)
        out = np.empty((n, GRASPNET_ROW_LENGTH), dtype=np.float64)
        out[:, 0] = self.scores
        out[:, 1] = self.widths
        out[:, 2] = self.heights
        out[:, 3] = self.depths
        out[:, 4:13] = self.rotations.reshape(n, 9)
        out[:, 13:16] = self.translations
        out[:, 16] = self.object_ids
        return out

    def save_npy(self, path: str | os.PathLike[str]) -> None:
        """Save as graspnetAPI does (``numpy.save`` of the (N, 17) float64 array)."""
        np.save(path, self.to_graspnet_array(), allow_pickle=False)

    def as_matrices(self) -> np.ndarray:
        """(N, 4, 4) homogeneous poses X_FG."""
        X = np.zeros((len(self), 4, 4))
        X[:, :3, :3] = self.rotations
        X[:, :3, 3] = self.translations
        X[:, 3, 3] = 1.0
        return X

    @property
    def approaches(self) -> np.ndarray:
        """(N, 3) approach directions (rotation column x), unit, in ``frame``."""
        return self.rotations[:, :, 0]

    @property
    def closing_axes(self) -> np.ndarray:
        """(N, 3) closing directions (rotation column y), unit, in ``frame``."""
        return self.rotations[:, :, 1]

    # ------------------------------------------------------------------ container protocol
    def __len__(self) -> int:
        return len(self.scores)

    def __getitem__(self, index: int | slice | np.ndarray | Sequence[int]) -> GraspSet:
        """A sub-set: an int gives a set of one grasp; slices, index arrays and masks work."""
        if isinstance(index, (int, np.integer)):
            n = len(self)
            if not -n <= int(index) < n:
                raise IndexError(f"grasp index {index} out of range for a GraspSet of {n}")
            index = slice(int(index), int(index) + 1 if int(index) != -1 else None)
        elif not isinstance(index, slice):
            idx = np.asarray(index)
            if idx.dtype == bool:
                if idx.shape != (len(self),):
                    raise IndexError(
                        f"a boolean mask must have shape ({len(self)},), got {idx.shape}"
                    )
            elif idx.size == 0:
                idx = idx.astype(np.int64)
            elif idx.dtype.kind not in "iu":
                raise IndexError(f"grasp indices must be integers or booleans, got {idx.dtype}")
            index = idx
        return GraspSet(
            self.rotations[index],
            self.translations[index],
            self.widths[index],
            self.heights[index],
            self.depths[index],
            self.scores[index],
            self.object_ids[index],
            self.frame,
        )

    def __repr__(self) -> str:
        return f"GraspSet(n={len(self)}, frame={self.frame!r})"

    # ------------------------------------------------------------------ operations
    @staticmethod
    def concatenate(sets: Sequence[GraspSet], frame: str | None = None) -> GraspSet:
        """Join sets in order; all share one frame (``frame`` names it when ``sets`` is empty)."""
        sets = list(sets)
        if not sets:
            if frame is None:
                raise InvalidGraspSetError(
                    "GraspSet.concatenate needs at least one set or an explicit frame"
                )
            return GraspSet.empty(frame)
        frames = {s.frame for s in sets}
        if frame is not None:
            frames.add(frame)
        if len(frames) != 1:
            raise FrameMismatchError(
                f"cannot concatenate grasp sets in different frames {sorted(frames)}; "
                "transform them into one frame first (GraspSet.transformed)"
            )
        return GraspSet(
            np.concatenate([s.rotations for s in sets]),
            np.concatenate([s.translations for s in sets]),
            np.concatenate([s.widths for s in sets]),
            np.concatenate([s.heights for s in sets]),
            np.concatenate([s.depths for s in sets]),
            np.concatenate([s.scores for s in sets]),
            np.concatenate([s.object_ids for s in sets]),
            sets[0].frame,
        )

    def tcp_poses(self, spec: GripperSpec) -> np.ndarray:
        """(N, 4, 4) poses of ``spec``'s TCP (the pad centre) in this set's frame: where the
        gripper must be for each grasp (the fingertips ``depth`` past the closing line;
        ``perception.grasps.gripper_geometry.tcp_poses``). Give them to a planner."""
        from perception.grasps.gripper_geometry import tcp_poses

        return tcp_poses(self, spec)

    def sorted_by_score(self, descending: bool = True) -> GraspSet:
        """The grasps ordered by score (stable: ties keep their order)."""
        key = -self.scores if descending else self.scores
        return self[np.argsort(key, kind="stable")]

    def top_k(self, k: int) -> GraspSet:
        """The ``k`` highest-scoring grasps, best first (all of them when k >= N)."""
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise InvalidGraspSetError(f"top_k needs an integer k >= 0, got {k!r}")
        return self.sorted_by_score()[: int(k)]

    def transformed(self, X_AF: Any, new_frame: str) -> GraspSet:
        """The same grasps expressed in frame A: X_AG = X_AF @ X_FG.

        Args:
          X_AF: 4x4 rigid transform (or a pydrake RigidTransform), the pose of this set's
            frame F in the new frame A.
          new_frame: name of A.
        """
        M = rigid_matrix(X_AF, "X_AF")
        R_AF, p_AF = M[:3, :3], M[:3, 3]
        return dataclasses.replace(
            self,
            rotations=np.einsum("ij,njk->nik", R_AF, self.rotations),
            translations=self.translations @ R_AF.T + p_AF,
            frame=new_frame,
        )

    def with_scores(self, scores: np.ndarray) -> GraspSet:
        """A copy with new (N,) scores."""
        return dataclasses.replace(self, scores=scores)

    def allclose(self, other: GraspSet, atol: float = 1e-9) -> bool:
        """True when ``other`` has the same frame, length, ids and fields within ``atol``."""
        return (
            self.frame == other.frame
            and len(self) == len(other)
            and bool(np.array_equal(self.object_ids, other.object_ids))
            and bool(
                np.allclose(self.to_graspnet_array(), other.to_graspnet_array(), rtol=0, atol=atol)
            )
        )
