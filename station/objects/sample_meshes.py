"""Concave meshes like the ones users bring (scans, CAD exports, textured OBJs), generated in
code: for tests of mesh import and for the user-mesh figure of ``bench station``.

Each maker returns a closed triangle mesh in metres, object frame at the bottom (z = 0 is
its lowest point), sized for an 85 mm gripper. ``write_textured_obj`` writes a mesh the way
texturing tools do (per-face UVs, so every vertex is split at the seams), and
``with_defects`` adds what scanned or converted meshes carry: degenerate and sliver faces,
duplicate faces and a speck of loose geometry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh


def _bottom_at_zero(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])
    return mesh


def _tube(path: np.ndarray, radius: float, sections: int = 12) -> trimesh.Trimesh:
    """A closed tube of ``radius`` [m] along the polyline ``path`` (N,3), capped at both ends."""
    n = len(path)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    ref = np.array([0.0, 1.0, 0.0])
    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    verts = []
    for p, t in zip(path, tangents, strict=True):
        u = np.cross(t, ref)
        u /= np.linalg.norm(u)
        v = np.cross(t, u)
        verts.append(p + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v))
    verts = np.vstack(verts + [path[:1], path[-1:]])
    faces = []
    for i in range(n - 1):
        for j in range(sections):
            a0, a1 = i * sections + j, i * sections + (j + 1) % sections
            b0, b1 = a0 + sections, a1 + sections
            faces += [[a0, a1, b1], [a0, b1, b0]]
    c0, c1 = n * sections, n * sections + 1
    for j in range(sections):
        faces.append([c0, (j + 1) % sections, j])
        faces.append([c1, (n - 1) * sections + j, (n - 1) * sections + (j + 1) % sections])
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=True)
    mesh.fix_normals()
    return mesh


def mug(radius: float = 0.04, height: float = 0.095, wall: float = 0.005) -> trimesh.Trimesh:
    """A mug: a revolved cup with a bottom and a tubular handle whose ends sit in the wall
    (two closed shells, as mugs from model libraries often are)."""
    profile = np.array(
        [
            [0.0, 0.0],
            [radius, 0.0],
            [radius, height],
            [radius - wall, height],
            [radius - wall, 0.008],
            [0.0, 0.008],
        ]
    )
    cup = trimesh.creation.revolve(profile, sections=40)
    s = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 14)
    arc = np.c_[radius - 0.5 * wall + 0.028 * np.cos(s), np.zeros_like(s), 0.05 + 0.028 * np.sin(s)]
    handle = _tube(arc, 0.006)
    return _bottom_at_zero(trimesh.util.concatenate([cup, handle]))


def bowl(radius: float = 0.075, depth: float = 0.05, wall: float = 0.004) -> trimesh.Trimesh:
    """A bowl: a revolved spherical shell on a foot ring."""
    a = np.linspace(0.0, 0.5 * np.pi, 16)
    outer = np.c_[radius * np.sin(a), depth * (1 - np.cos(a))]
    inner = np.c_[(radius - wall) * np.sin(a[::-1]), depth * (1 - np.cos(a[::-1])) + wall]
    profile = np.vstack([[0.0, 0.0], outer[1:], inner[:-1], [0.0, wall]])
    return _bottom_at_zero(trimesh.creation.revolve(profile, sections=40))


def torus(major: float = 0.045, minor: float = 0.014) -> trimesh.Trimesh:
    """A ring (a torus lying flat)."""
    return _bottom_at_zero(
        trimesh.creation.torus(major, minor, major_sections=40, minor_sections=16)
    )


def blob(size: float = 0.08, seed: int = 0) -> trimesh.Trimesh:
    """A bunny-like scanned blob: a sphere with two ears, a dent and surface noise."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    d = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    r = np.ones(len(d))
    for axis, gain, width in (
        ([0.35, 0.2, 0.9], 0.9, 0.05),
        ([-0.35, 0.2, 0.9], 0.9, 0.05),
        ([1.0, 0.0, 0.0], -0.35, 0.15),
    ):
        axis = np.asarray(axis) / np.linalg.norm(axis)
        r += gain * np.exp(-((1.0 - d @ axis) ** 2) / (2 * width**2))
    r *= 1.0 + 0.01 * rng.standard_normal(len(d))
    mesh.vertices = d * r[:, None] * (0.5 * size / 1.4)
    return _bottom_at_zero(mesh)


def l_bracket(leg: float = 0.09, width: float = 0.04, thickness: float = 0.012) -> trimesh.Trimesh:
    """An L-shaped bracket: two plates at a right angle, extruded along y."""
    a, t = leg, thickness
    poly = np.array([[0, 0], [a, 0], [a, t], [t, t], [t, a], [0, a]], dtype=float)  # x, z
    n = len(poly)
    front = np.c_[poly[:, 0], np.zeros(n), poly[:, 1]]
    back = front + [0.0, width, 0.0]
    verts = np.vstack([front, back])
    fan = [[0, i, i + 1] for i in range(1, n - 1)]
    faces = fan + [[n + f[0], n + f[2], n + f[1]] for f in fan]
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i]]
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=True)
    mesh.fix_normals()
    return _bottom_at_zero(mesh)


SAMPLES = {"mug": mug, "bowl": bowl, "torus": torus, "blob": blob, "l_bracket": l_bracket}


def with_defects(mesh: trimesh.Trimesh, seed: int = 0) -> trimesh.Trimesh:
    """``mesh`` as converters leave it: every face also written again (duplicates), faces with
    a repeated vertex, zero-area sliver faces along existing edges, and a 0.2 mm speck of
    loose geometry beside the object."""
    rng = np.random.default_rng(seed)
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces)
    pick = rng.choice(len(f), size=min(40, len(f)), replace=False)
    repeated = np.c_[f[pick, 0], f[pick, 0], f[pick, 1]]
    # A sliver: a vertex at an edge's midpoint and a face through the edge's two ends.
    mids = 0.5 * (v[f[pick, 0]] + v[f[pick, 1]])
    k = np.arange(len(v), len(v) + len(pick))
    slivers = np.c_[f[pick, 0], k, f[pick, 1]]
    speck = trimesh.creation.icosphere(subdivisions=0, radius=1e-4)
    offset = v.max(axis=0) + [0.002, 0.0, 0.0]
    speck_v = speck.vertices + offset
    base = len(v) + len(mids)
    verts = np.vstack([v, mids, speck_v])
    faces = np.vstack([f, f[pick], repeated, slivers, speck.faces + base])
    return trimesh.Trimesh(verts, faces, process=False)


def write_textured_obj(mesh: trimesh.Trimesh, path: str | Path) -> Path:
    """Write ``mesh`` as an OBJ with a texture coordinate per face corner (``f v/vt``), the
    way UV-unwrapped exports split every vertex at the seams. The geometry stays closed."""
    p = Path(path)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    uv = np.random.default_rng(0).random((3 * len(mesh.faces), 2))
    lines += [f"vt {u:.6f} {w:.6f}" for u, w in uv]
    for i, (a, b, c) in enumerate(mesh.faces):
        t = 3 * i
        lines.append(f"f {a + 1}/{t + 1} {b + 1}/{t + 2} {c + 1}/{t + 3}")
    p.write_text("\n".join(lines) + "\n")
    return p


def write_samples(out_dir: str | Path, names: list[str] | None = None) -> dict[str, Path]:
    """Write the named samples (default: all) as ``<name>.obj`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for name in names or list(SAMPLES):
        files[name] = out / f"{name}.obj"
        SAMPLES[name]().export(files[name])
    return files
