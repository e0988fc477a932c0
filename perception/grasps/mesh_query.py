"""Ray casts, inside tests and surface sampling on triangle meshes, in pure numpy.

trimesh's own ray and ``contains`` queries need ``rtree`` or ``embree``, which this project
does not depend on, so these are brute force over all triangles, vectorised and chunked to
bound memory: cost is O(rays x faces). That is fast for the few-hundred-face meshes of
grasp labelling; decimate large meshes first.

All quantities are in the mesh's frame and units (metres). Face normals are the outward
normals of a consistently wound closed mesh.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh

from perception.errors import InvalidMeshError

_CHUNK = 1 << 18  # rays x faces (or points x faces) per vectorised block


@dataclasses.dataclass(frozen=True)
class RayHits:
    """First hits of R rays.

    Attributes:
      hit: (R,) bool, whether the ray met a triangle within its distance range.
      distance: (R,) distance along the (unit) ray to the hit [m], inf where no hit.
      face: (R,) index of the triangle hit, -1 where no hit.
      points: (R, 3) hit points, NaN where no hit.
      normals: (R, 3) outward unit normals of the faces hit, NaN where no hit.
    """

    hit: np.ndarray
    distance: np.ndarray
    face: np.ndarray
    points: np.ndarray
    normals: np.ndarray


class MeshQuery:
    """Geometric queries on one triangle mesh (copied at construction; frame = mesh frame)."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        if not isinstance(mesh, trimesh.Trimesh):
            raise InvalidMeshError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
        faces = np.asarray(mesh.faces)
        if len(faces) == 0:
            raise InvalidMeshError("the mesh has no faces; a closed triangle mesh is needed")
        tri = np.asarray(mesh.vertices, dtype=np.float64)[faces]
        self.vertices = np.asarray(mesh.vertices, dtype=np.float64).copy()
        self.v0 = tri[:, 0].copy()
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]
        cross = np.cross(self.e1, self.e2)
        dbl_area = np.linalg.norm(cross, axis=1)
        if not np.any(dbl_area > 0):
            raise InvalidMeshError("the mesh has zero surface area")
        self.face_areas = 0.5 * dbl_area
        with np.errstate(invalid="ignore", divide="ignore"):
            self.face_normals = np.where(dbl_area[:, None] > 0, cross / dbl_area[:, None], 0.0)
        self.triangles = tri
        # Moller-Trumbore's per ray-triangle cross products, rewritten as scalar triple
        # products of per-ray and per-face vectors so first_hits is three matrix products.
        self._n = cross  # e1 x e2 (unnormalised)
        self._e2_x_v0 = np.cross(self.e2, self.v0)
        self._v0_x_e1 = np.cross(self.v0, self.e1)
        self._v0_dot_n = np.einsum("fk,fk->f", self.v0, cross)
        self.area = float(self.face_areas.sum())
        self.watertight = bool(mesh.is_watertight)
        self.bounds = np.array([self.vertices.min(axis=0), self.vertices.max(axis=0)])
        self.centroid = (
            np.asarray(mesh.center_mass, dtype=np.float64)
            if self.watertight and mesh.volume > 0
            else self.bounds.mean(axis=0)
        )

    @property
    def num_faces(self) -> int:
        return len(self.v0)

    def bounding_radius(self, centre: np.ndarray | None = None) -> float:
        """Largest distance from ``centre`` (default: the centroid) to a vertex [m]."""
        c = self.centroid if centre is None else np.asarray(centre, dtype=np.float64)
        return float(np.linalg.norm(self.vertices - c, axis=1).max())

    def first_hits(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        min_distance: float = 0.0,
        max_distance: float | np.ndarray = np.inf,
        tol: float = 1e-9,
    ) -> RayHits:
        """Nearest triangle hit of each ray with distance in (min_distance, max_distance].

        Args:
          origins: (R, 3) ray origins; directions: (R, 3) unit directions (mesh frame).
          min_distance: hits at or before this distance are ignored (skips the start surface).
          max_distance: scalar or (R,) farthest accepted distance [m].
          tol: barycentric slack so rays through shared edges are not lost.
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        r = len(o)
        dmax = np.broadcast_to(np.asarray(max_distance, dtype=np.float64), (r,))
        best_t = np.full(r, np.inf)
        best_f = np.full(r, -1, dtype=np.int64)
        f = self.num_faces
        step = max(1, _CHUNK // f)
        m_all = np.cross(o, d)  # o x d per ray
        for s in range(0, r, step):
            oo, dd, m = o[s : s + step], d[s : s + step], m_all[s : s + step]
            # det = e1 . (d x e2) = -d . n;  u det = (o - v0) . (d x e2)
            # = m . e2 - d . (e2 x v0);  v det = d . ((o - v0) x e1) = -m . e1 - d . (v0 x e1);
            # t det = e2 . ((o - v0) x e1) = o . n - v0 . n.
            det = -(dd @ self._n.T)
            ok = np.abs(det) > 1e-15
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            u = (m @ self.e2.T - dd @ self._e2_x_v0.T) * inv
            v = (-(m @ self.e1.T) - dd @ self._v0_x_e1.T) * inv
            t = (oo @ self._n.T - self._v0_dot_n[None]) * inv
            valid = (
                ok
                & (u >= -tol)
                & (v >= -tol)
                & (u + v <= 1.0 + tol)
                & (t > min_distance)
                & (t <= dmax[s : s + step, None])
            )
            t = np.where(valid, t, np.inf)
            j = np.argmin(t, axis=1)
            tj = t[np.arange(len(j)), j]
            best_t[s : s + step] = tj
            best_f[s : s + step] = np.where(np.isfinite(tj), j, -1)
        hit = best_f >= 0
        pts = np.where(hit[:, None], o + np.where(hit, best_t, 0.0)[:, None] * d, np.nan)
        nrm = np.where(hit[:, None], self.face_normals[np.maximum(best_f, 0)], np.nan)
        return RayHits(hit, best_t, best_f, pts, nrm)

    def winding_number(self, points: np.ndarray) -> np.ndarray:
        """(P,) generalised winding number of the surface about each point (1 inside, 0 out)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(p))
        tri = self.triangles
        step = max(1, _CHUNK // self.num_faces)
        for s in range(0, len(p), step):
            a = tri[None, :, 0] - p[s : s + step, None]
            b = tri[None, :, 1] - p[s : s + step, None]
            c = tri[None, :, 2] - p[s : s + step, None]
            la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
            num = np.einsum("pfk,pfk->pf", a, np.cross(b, c))
            den = (
                la * lb * lc
                + np.einsum("pfk,pfk->pf", a, b) * lc
                + np.einsum("pfk,pfk->pf", b, c) * la
                + np.einsum("pfk,pfk->pf", c, a) * lb
            )
            out[s : s + step] = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
        return out

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool, True for points inside the closed surface (winding number > 1/2)."""
        return self.winding_number(points) > 0.5

    def sample_surface(
        self, count: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Area-weighted uniform surface samples.

        Returns:
          points (count, 3), face indices (count,), outward face normals (count, 3).
        """
        faces = rng.choice(self.num_faces, size=int(count), p=self.face_areas / self.area)
        r1 = np.sqrt(rng.random(int(count)))
        r2 = rng.random(int(count))
        pts = (
            self.v0[faces]
            + (r1 * (1.0 - r2))[:, None] * self.e1[faces]
            + (r1 * r2)[:, None] * self.e2[faces]
        )
        return pts, faces, self.face_normals[faces]


def as_query(mesh: trimesh.Trimesh | MeshQuery) -> MeshQuery:
    """A ``MeshQuery`` for ``mesh`` (passed through if it already is one)."""
    return mesh if isinstance(mesh, MeshQuery) else MeshQuery(mesh)
