"""User meshes (OBJ, STL, PLY) as objects: collision pieces, mass properties and a scale.

Collision geometry is the convex hull, or for concave shapes (mugs, bowls) a convex
decomposition by CoACD; ``auto`` decomposes when the hull is more than ``concavity_ratio``
times the mesh's volume. Mass properties come from the (closed) mesh and a density.
Vertices split at texture seams are merged before a mesh is judged closed, decomposition
pieces are cleaned and bounded (``station.objects.mesh_cleaning``), and flat or non-finite
meshes are refused when read (``station.objects.mesh_validation``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from station.errors import MeshImportError
from station.objects.geometry import ObjectGeometry, Piece
from station.objects.mesh_cleaning import MAX_PIECES, clean_pieces, solid_mesh
from station.objects.mesh_validation import check_mesh_arrays

MESH_SUFFIXES = (".obj", ".stl", ".ply")
COLLISION_MODES = ("auto", "convex_hull", "decomposition")


def load_mesh_file(path: str | Path, scale: float = 1.0) -> trimesh.Trimesh:
    """Read one mesh file as a single triangle mesh, scaled uniformly [m]. A mesh with
    non-finite coordinates or no thickness is refused (:class:`MeshImportError`)."""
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
        # Unprocessed first: processing would silently drop non-finite vertices.
        loaded = trimesh.load(str(p), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types on bad files
        raise MeshImportError(f"could not read mesh {str(p)!r}: {e}") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshImportError(f"mesh {str(p)!r} holds no triangles")
    check_mesh_arrays(np.asarray(loaded.vertices) * float(scale), loaded.faces, repr(str(p)))
    loaded.process()
    loaded.apply_scale(float(scale))
    return loaded


def decompose(
    mesh: trimesh.Trimesh, threshold: float = 0.05, seed: int = 0, closed: bool = False
) -> list[np.ndarray]:
    """Convex pieces (each an (V,3) vertex array) of ``mesh`` by CoACD, deterministic by seed.
    ``closed`` (a watertight mesh) skips CoACD's remeshing preprocess, which took 100-150 s
    of a mug's decomposition; the search is bounded for the same reason (15 s for a mug)."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=threshold,
        seed=int(seed),
        max_convex_hull=MAX_PIECES,
        preprocess_mode="off" if closed else "auto",
        resolution=1000,
        mcts_iterations=60,
        mcts_nodes=10,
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
    # Closed as written, or closed once seams are merged and defects dropped.
    closed = mesh if (mesh.is_watertight and mesh.volume > 0) else solid_mesh(mesh)
    watertight = closed.is_watertight and closed.volume > 0
    solid = closed if watertight else hull
    concave = watertight and hull.volume > concavity_ratio * closed.volume
    use_decomp = collision == "decomposition" or (collision == "auto" and concave)
    vertex_sets = []
    if use_decomp:
        try:
            vertex_sets = decompose(closed if watertight else mesh, seed=seed, closed=watertight)
        except Exception as e:
            raise MeshImportError(f"convex decomposition of {str(path)!r} failed: {e}") from e
        vertex_sets = clean_pieces(vertex_sets, size=float(mesh.extents.max()))
    if not vertex_sets:  # the hull, asked for or because no decomposition piece was fit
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
