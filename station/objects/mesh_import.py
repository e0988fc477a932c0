"""User meshes (OBJ, STL, PLY) as objects: collision pieces, mass properties and a scale.

Collision geometry is the convex hull, or for concave shapes (mugs, bowls) a convex
decomposition by CoACD; ``auto`` decomposes when the hull is more than ``concavity_ratio``
times the mesh's volume. Mass properties come from the (closed) mesh and a density.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from station.errors import MeshImportError
from station.objects.geometry import ObjectGeometry, Piece

MESH_SUFFIXES = (".obj", ".stl", ".ply")
COLLISION_MODES = ("auto", "convex_hull", "decomposition")


def load_mesh_file(path: str | Path, scale: float = 1.0) -> trimesh.Trimesh:
    """Read one mesh file as a single triangle mesh, scaled uniformly [m]."""
    p = Path(path)
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise MeshImportError(
            f"mesh {str(p)!r} has an unsupported type; valid: {', '.join(MESH_SUFFIXES)}"
        )
    if not p.is_file():
        raise MeshImportError(f"mesh file {str(p)!r} does not exist")
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise MeshImportError(f"mesh scale must be a positive number, got {scale!r}")
    try:
        loaded = trimesh.load(str(p), force="mesh", process=True)
    except Exception as e:  # trimesh raises many types on bad files
        raise MeshImportError(f"could not read mesh {str(p)!r}: {e}") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshImportError(f"mesh {str(p)!r} holds no triangles")
    loaded.apply_scale(float(scale))
    return loaded


def decompose(mesh: trimesh.Trimesh, threshold: float = 0.05, seed: int = 0) -> list[np.ndarray]:
    """Convex pieces (each an (V,3) vertex array) of ``mesh`` by CoACD, deterministic by seed."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=threshold,
        seed=int(seed),
        max_convex_hull=32,
    )
    return [np.asarray(v, dtype=float) for v, _ in parts]


def mesh_object(
    name: str,
    path: str | Path,
    scale: float = 1.0,
    density: float = 600.0,
    collision: str = "auto",
    concavity_ratio: float = 1.15,
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0),
    friction: float = 0.6,
    seed: int = 0,
) -> ObjectGeometry:
    """An :class:`ObjectGeometry` from a mesh file; O is the file's own frame, scaled."""
    if collision not in COLLISION_MODES:
        raise MeshImportError(
            f"collision mode {collision!r} is not known; valid: {', '.join(COLLISION_MODES)}"
        )
    if not (density > 0 and math.isfinite(density)):
        raise MeshImportError(f"density must be a positive number of kg/m^3, got {density!r}")
    mesh = load_mesh_file(path, scale)
    hull = mesh.convex_hull
    watertight = mesh.is_watertight and mesh.volume > 0
    solid = mesh if watertight else hull
    concave = watertight and hull.volume > concavity_ratio * mesh.volume
    use_decomp = collision == "decomposition" or (collision == "auto" and concave)
    if use_decomp:
        try:
            vertex_sets = decompose(mesh, seed=seed)
        except Exception as e:
            raise MeshImportError(f"convex decomposition of {str(path)!r} failed: {e}") from e
    else:
        vertex_sets = [np.asarray(hull.vertices)]
    pieces = [Piece("convex", vertices=v, rgba=rgba) for v in vertex_sets if len(v) >= 4]
    if not pieces:
        raise MeshImportError(f"mesh {str(path)!r} gave no collision piece with volume")
    mp = solid.mass_properties
    mass = float(density * abs(mp["volume"]))
    com = np.asarray(mp["center_mass"], dtype=float)
    inertia = np.asarray(mp["inertia"], dtype=float) * density
    return ObjectGeometry(
        name=name,
        category="mesh",
        pieces=pieces,
        mass=mass,
        com=com,
        inertia=0.5 * (inertia + inertia.T),
        visual_mesh=mesh,
        visual_rgba=rgba,
        friction=friction,
        dimensions={"pieces": float(len(pieces)), "watertight": float(watertight)},
    )
