"""Refuse mesh input that cannot become a rigid object, with one message that says why.

A user mesh must hold finite vertex coordinates and enclose volume: a flat mesh (a plane, a
sheet, a polygon soup with no thickness) has no mass, no inertia and no convex piece Drake
can make a contact volume of, and a NaN anywhere poisons every hull and every step.
:func:`check_mesh_arrays` runs on the file's raw arrays, before any processing that would
hide the problem (trimesh's processing drops non-finite vertices); :func:`check_scenario_meshes`
does the same for every mesh of a scenario up front, so a batch refuses a bad file once instead
of failing every scene in turn.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from station.errors import MeshImportError

# Thinner than this (after scaling) a mesh is taken for flat [m]. Real objects are at least
# some tenths of a millimetre thick; a sheet exported from CAD is exactly 0.
MIN_THICKNESS = 1e-4


def thickness(vertices: np.ndarray) -> float:
    """Smallest width of a point set over all directions [m] (the thinnest slab holding it),
    from its convex hull's facet normals; 0 for fewer than 4 points or a coplanar set."""
    from scipy.spatial import ConvexHull, QhullError

    v = np.unique(np.asarray(vertices, dtype=float), axis=0)
    if len(v) < 4:
        return 0.0
    scale = float(np.ptp(v, axis=0).max())
    if scale <= 0.0:
        return 0.0
    try:
        hull = ConvexHull(v)
    except QhullError:  # coplanar or collinear: no 3D hull
        return 0.0
    heights = v @ hull.equations[:, :3].T  # (V, F): height of each point over each facet
    return float((heights.max(axis=0) - heights.min(axis=0)).min())


def check_mesh_arrays(vertices: np.ndarray, faces: np.ndarray, name: str) -> None:
    """Raise :class:`MeshImportError` unless ``vertices`` (V,3) [m] are finite and the faces
    (F,3) span a solid at least ``MIN_THICKNESS`` thick. ``name`` goes into the message."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or f.ndim != 2 or len(f) == 0:
        raise MeshImportError(f"mesh {name} holds no triangles")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshImportError(
            f"mesh {name} has faces that index vertices that do not exist (valid: 0 to "
            f"{len(v) - 1}, got {int(f.min())} to {int(f.max())})"
        )
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MeshImportError(
            f"mesh {name} has {int(bad.sum())} vertices with NaN or infinite coordinates (the "
            f"first is vertex {first}); valid: finite coordinates only"
        )
    used = v[np.unique(f)]
    t = thickness(used)
    if t < MIN_THICKNESS:
        raise MeshImportError(
            f"mesh {name} is flat: it is {t * 1000:.3g} mm thick and encloses no volume; valid: "
            f"a solid at least {MIN_THICKNESS * 1000:g} mm thick after scaling"
        )


def check_scenario_meshes(scenario, base_dir: Path | None = None) -> None:
    """Read and check every ``MeshObject`` of ``scenario`` (as :func:`mesh_import.load_mesh_file`
    does, without decomposing): one :class:`MeshImportError` for the first bad mesh."""
    from station.objects.mesh_import import load_mesh_file
    from station.scenario import MeshObject

    for spec in scenario.objects:
        if isinstance(spec, MeshObject):
            path = Path(spec.file)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            load_mesh_file(path, spec.scale)
