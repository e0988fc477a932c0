"""Checks and coercions of the kinematics inputs: configurations, poses, tools, joint limits."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planning.errors import InvalidInputError
from planning.kinematics.dh import UR5eDH


def as_q(q: ArrayLike, name: str = "q") -> tuple[NDArray[np.float64], bool]:
    """Return q as (N, 6) float and whether the input was a single (6,) configuration."""
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be an array of joint angles [rad] of shape (6,) or (N, 6); "
            f"got an object of type {type(q).__name__}"
        ) from exc
    if arr.shape == (6,):
        single = True
        arr = arr[None, :]
    elif arr.ndim == 2 and arr.shape[1] == 6:
        single = False
    else:
        raise InvalidInputError(
            f"{name} must have shape (6,) or (N, 6) (joint angles in rad); got shape {arr.shape}"
        )
    bad = ~np.all(np.isfinite(arr), axis=1)
    if np.any(bad):
        idx = np.flatnonzero(bad)
        raise InvalidInputError(
            f"{name} must be finite; rows {idx[:5].tolist()}{' ...' if idx.size > 5 else ''} "
            f"hold NaN or inf"
        )
    return arr, single


def pose_array(X: Any, name: str) -> tuple[NDArray[np.float64], bool]:
    """Return X as (N, 4, 4) float and whether it was one pose; checks shape only.

    Accepts 4x4 arrays, (N, 4, 4) arrays, and objects with ``GetAsMatrix4()`` (pydrake's
    RigidTransform) or a sequence of them.
    """
    if hasattr(X, "GetAsMatrix4"):
        X = X.GetAsMatrix4()
    elif isinstance(X, Sequence) and len(X) > 0 and hasattr(X[0], "GetAsMatrix4"):
        X = np.stack([np.asarray(x.GetAsMatrix4()) for x in X])
    try:
        arr = np.asarray(X, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a 4x4 homogeneous transform, an (N, 4, 4) stack of them or a "
            f"RigidTransform; got an object of type {type(X).__name__}"
        ) from exc
    if arr.shape == (4, 4):
        return arr[None], True
    if arr.ndim == 3 and arr.shape[1:] == (4, 4):
        return arr, False
    raise InvalidInputError(
        f"{name} must have shape (4, 4) or (N, 4, 4) (homogeneous transforms); "
        f"got shape {arr.shape}"
    )


def pose_ok(X: NDArray[np.float64], ortho_tol: float) -> NDArray[np.bool_]:
    """Per pose (N,), whether X[i] is a finite rigid transform with a proper rotation."""
    finite = np.isfinite(X).all(axis=(1, 2))
    Xf = X if finite.all() else np.where(finite[:, None, None], X, np.eye(4))
    R = Xf[:, :3, :3]
    ortho_err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bottom_err = np.abs(Xf[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    det = np.linalg.det(R)
    return finite & (ortho_err <= ortho_tol) & (bottom_err <= ortho_tol) & (det > 0)


def pose_problem(X: NDArray[np.float64], ortho_tol: float) -> str:
    """What is wrong with one 4x4 pose X that failed ``pose_ok``."""
    if not np.all(np.isfinite(X)):
        return "has NaN or inf entries"
    if np.max(np.abs(X[3] - np.array([0.0, 0.0, 0.0, 1.0]))) > ortho_tol:
        return "has a last row other than [0, 0, 0, 1]"
    R = X[:3, :3]
    ortho_err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    return (
        f"has a rotation block that is not a proper rotation "
        f"(max |R^T R - I| = {ortho_err:.2e}, det = {det:.3f}; need "
        f"|R^T R - I| <= {ortho_tol:g} and det = +1)"
    )


def validated_poses(
    X: Any, name: str, ortho_tol: float, on_invalid: str
) -> tuple[NDArray[np.float64], bool, NDArray[np.bool_]]:
    """Shape-check and content-check poses. Returns (X (N,4,4), single, ok mask (N,))."""
    if on_invalid not in ("raise", "flag"):
        raise InvalidInputError(f"on_invalid must be 'raise' or 'flag', got {on_invalid!r}")
    arr, single = pose_array(X, name)
    ok = pose_ok(arr, ortho_tol)
    if on_invalid == "raise" and not np.all(ok):
        idx = np.flatnonzero(~ok)
        shown = "; ".join(f"{name}[{i}] {pose_problem(arr[i], ortho_tol)}" for i in idx[:3])
        more = f" (and {idx.size - 3} more)" if idx.size > 3 else ""
        raise InvalidInputError(
            f"{shown}{more}. Poses must be finite rigid transforms with an orthonormal, "
            f"right-handed rotation block; pass on_invalid='flag' to get INVALID_INPUT "
            f"per pose instead"
        )
    return arr, single, ok


def pose_matrix(X: Any, name: str, ortho_tol: float = 1e-6) -> NDArray[np.float64]:
    """One pose (4x4 array or RigidTransform) as a new (4, 4) float array, checked to be a
    finite rigid transform; raises InvalidInputError naming ``name``. Planning's one pose
    coercion: every function that takes a single pose goes through it."""
    arr, single = pose_array(X, name)
    if not single:
        raise InvalidInputError(f"{name} must be one 4x4 transform; got shape {arr.shape}")
    if not pose_ok(arr, ortho_tol)[0]:
        raise InvalidInputError(
            f"{name} {pose_problem(arr[0], ortho_tol)}; it must be a finite rigid transform"
        )
    return arr[0].copy()


def poses_as_given(X: Any, name: str) -> NDArray[np.float64]:
    """Poses as float arrays of the shape given ((4, 4) or (N, 4, 4)), finite; the rigid
    check is left to the solvers, which flag bad poses one by one."""
    arr, single = pose_array(X, name)
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite (NaN or inf found)")
    return arr[0] if single else arr


def tool_matrix(tool: Any, ortho_tol: float = 1e-6) -> NDArray[np.float64] | None:
    """The tool transform X_6T (4, 4), or None."""
    if tool is None:
        return None
    arr, single = pose_array(tool, "tool")
    if not single:
        raise InvalidInputError(
            f"tool (X_6T) must be one 4x4 transform shared by all poses; got shape {arr.shape}"
        )
    return pose_matrix(arr[0], "tool (X_6T)", ortho_tol)


def limits_array(q_limits: ArrayLike | None, dh: UR5eDH) -> NDArray[np.float64]:
    if q_limits is None:
        return dh.q_limits
    try:
        lim = np.asarray(q_limits, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"q_limits must be a (6, 2) array of [lower, upper] per joint [rad]; "
            f"got an object of type {type(q_limits).__name__}"
        ) from exc
    if lim.shape != (6, 2):
        raise InvalidInputError(
            f"q_limits must have shape (6, 2), [lower, upper] per joint in rad; "
            f"got shape {lim.shape}"
        )
    if not np.all(np.isfinite(lim)) or not np.all(lim[:, 0] < lim[:, 1]):
        raise InvalidInputError(
            f"q_limits must be finite with lower < upper for every joint; got {lim.tolist()}"
        )
    return lim
