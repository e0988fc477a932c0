"""Rigid objects as a set of convex pieces, registered into a Drake plant.

An :class:`ObjectGeometry` is what the station needs to add an object: its convex collision
pieces (boxes, cylinders, spheres or convex meshes, each posed in the object frame O), the
visual geometry, mass properties about O, and a triangle mesh of the whole object for
perception's label generation and evaluation (never for the detectors themselves).
"""

from __future__ import annotations

import dataclasses
import functools
import io

import numpy as np
import trimesh
from pydrake.common import MemoryFile
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    Convex,
    Cylinder,
    InMemoryMesh,
    Mesh,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import RigidBody, SpatialInertia, UnitInertia

from station.errors import ObjectSpecError

CYLINDER_FACETS = 20
# Compliant hydroelastic contact for objects: a hard plastic/wood-like contact patch.
OBJECT_HYDRO_MODULUS = 1.0e7  # Pa
HUNT_CROSSLEY_DISSIPATION = 5.0  # s/m


@dataclasses.dataclass(frozen=True)
class Piece:
    """One convex part of an object, posed in the object frame O.

    ``kind`` is one of ``box`` (params: size x, y, z), ``cylinder`` (radius, length along
    the piece's z), ``sphere`` (radius) or ``convex`` (``vertices`` (V,3) whose hull is the
    piece). ``collision`` False makes it visual only (a label, a decoration).
    """

    kind: str
    params: tuple[float, ...] = ()
    X_OP: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    vertices: np.ndarray | None = None
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    collision: bool = True

    def to_trimesh(self) -> trimesh.Trimesh:
        """The piece as a closed triangle mesh in frame O [m]."""
        if self.kind == "box":
            m = trimesh.creation.box(extents=self.params)
        elif self.kind == "cylinder":
            m = trimesh.creation.cylinder(radius=self.params[0], height=self.params[1], sections=32)
        elif self.kind == "sphere":
            m = trimesh.creation.icosphere(subdivisions=2, radius=self.params[0])
        elif self.kind == "convex":
            m = trimesh.convex.convex_hull(np.asarray(self.vertices, dtype=float))
        else:
            raise ObjectSpecError(
                f"unknown piece kind {self.kind!r}; valid: box, cylinder, sphere, convex"
            )
        m.apply_transform(self.X_OP)
        return m

    @functools.cached_property
    def vertices_O(self) -> np.ndarray:
        """(V,3) read-only vertices of :meth:`to_trimesh` in O [m], built once per piece."""
        v = np.array(self.to_trimesh().vertices, dtype=float)
        v.setflags(write=False)
        return v

    def drake_collision_shape(self):
        """The collision shape: as :meth:`drake_shape`, except that a cylinder becomes a
        prism of ``CYLINDER_FACETS`` sides. Drake models no rolling resistance, so an exact
        cylinder lying on the table rolls forever once nudged; a faceted one comes to rest
        like a real can does."""
        if self.kind != "cylinder":
            return self.drake_shape()
        r, h = self.params
        a = np.linspace(0.0, 2 * np.pi, CYLINDER_FACETS, endpoint=False)
        # Circumscribe the circle so the prism's faces touch the true radius.
        rc = r / np.cos(np.pi / CYLINDER_FACETS)
        ring = np.c_[rc * np.cos(a), rc * np.sin(a)]
        verts = np.vstack(
            [np.c_[ring, np.full(len(a), -h / 2)], np.c_[ring, np.full(len(a), h / 2)]]
        )
        hull = trimesh.convex.convex_hull(verts)
        return Convex(InMemoryMesh(mesh_file=_obj_memory_file(hull, "cylinder")))

    def drake_shape(self):
        """The Drake shape of the piece (in its own frame P)."""
        if self.kind == "box":
            return Box(*self.params)
        if self.kind == "cylinder":
            return Cylinder(self.params[0], self.params[1])
        if self.kind == "sphere":
            return Sphere(self.params[0])
        if self.kind == "convex":
            hull = trimesh.convex.convex_hull(np.asarray(self.vertices, dtype=float))
            return Convex(InMemoryMesh(mesh_file=_obj_memory_file(hull, "piece")))
        raise ObjectSpecError(
            f"unknown piece kind {self.kind!r}; valid: box, cylinder, sphere, convex"
        )


def _obj_memory_file(mesh: trimesh.Trimesh, hint: str) -> MemoryFile:
    buf = io.StringIO()
    for v in mesh.vertices:
        buf.write(f"v {v[0]:.7g} {v[1]:.7g} {v[2]:.7g}\n")
    # Renderers need normals; per-face normals keep flat facets flat.
    for n in mesh.face_normals:
        buf.write(f"vn {n[0]:.6g} {n[1]:.6g} {n[2]:.6g}\n")
    for i, f in enumerate(mesh.faces):
        buf.write(f"f {f[0] + 1}//{i + 1} {f[1] + 1}//{i + 1} {f[2] + 1}//{i + 1}\n")
    return MemoryFile(buf.getvalue(), ".obj", hint.replace("\n", " "))


@dataclasses.dataclass
class ObjectGeometry:
    """Everything needed to add one rigid object to a plant.

    Attributes:
      name: unique body name in the plant.
      category: library category (``mug``, ``box``...) or ``mesh``/``model``.
      pieces: convex pieces in frame O.
      mass: [kg]; com: centre of mass in O [m]; inertia: 3x3 rotational inertia about the
        com, expressed in O [kg m^2].
      visual_mesh: optional (vertices, faces) of a non-convex visual replacing the pieces'
        visuals (user meshes).
      friction: Coulomb coefficient of the object's surface.
    """

    name: str
    category: str
    pieces: list[Piece]
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    visual_mesh: trimesh.Trimesh | None = None
    visual_rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    friction: float = 0.6
    dimensions: dict[str, float] = dataclasses.field(default_factory=dict)

    def surface_mesh(self) -> trimesh.Trimesh:
        """One triangle mesh of the object in O: the visual mesh, else the collision pieces."""
        if self.visual_mesh is not None:
            return self.visual_mesh.copy()
        parts = [p.to_trimesh() for p in self.pieces if p.collision]
        return trimesh.util.concatenate(parts)

    def collision_surface_mesh(self) -> trimesh.Trimesh:
        """The simulated shape in O: the union of the collision pieces' surfaces (one
        triangle mesh, pieces concatenated), whatever the visual. Labels, evaluation and
        trials use it; ``surface_mesh`` (the visual, when there is one) is for rendering."""
        parts = [p.to_trimesh() for p in self.pieces if p.collision]
        return trimesh.util.concatenate(parts)

    def bounding_radius(self) -> float:
        """Radius of a sphere about O that contains every piece [m]."""
        verts = np.vstack([p.vertices_O for p in self.pieces])
        return float(np.linalg.norm(verts, axis=1).max())

    def aabb(self) -> np.ndarray:
        """(2,3) axis-aligned bounds of the collision pieces in O [m]."""
        verts = np.vstack([p.vertices_O for p in self.pieces if p.collision])
        return np.vstack([verts.min(axis=0), verts.max(axis=0)])


def mass_properties_of_pieces(
    pieces: list[Piece], density: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], com (3,) and inertia about the com (3,3) of disjoint solid pieces."""
    if density <= 0:
        raise ObjectSpecError(f"density must be > 0 kg/m^3, got {density}")
    meshes = [p.to_trimesh() for p in pieces if p.collision]
    mass = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))
    for m in meshes:
        mp = m.mass_properties
        vol = abs(float(mp["volume"]))
        mi = density * vol
        c = np.asarray(mp["center_mass"], dtype=float)
        # trimesh's inertia is per unit density about the piece's com.
        Ic = np.asarray(mp["inertia"], dtype=float) * density * np.sign(mp["volume"])
        mass += mi
        first += mi * c
        # Parallel axis to the origin.
        second += Ic + mi * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    if mass <= 0:
        raise ObjectSpecError("an object needs at least one collision piece with volume")
    com = first / mass
    inertia = second - mass * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
    return mass, com, 0.5 * (inertia + inertia.T)


def add_object_to_plant(
    plant: MultibodyPlant, geometry: ObjectGeometry, model_instance
) -> RigidBody:
    """Add ``geometry`` as a free rigid body with its collision and visual geometry."""
    I = geometry.inertia
    G = UnitInertia(
        I[0, 0] / geometry.mass,
        I[1, 1] / geometry.mass,
        I[2, 2] / geometry.mass,
        I[0, 1] / geometry.mass,
        I[0, 2] / geometry.mass,
        I[1, 2] / geometry.mass,
    )
    # SpatialInertia about O: shift the unit inertia from the com to O.
    M_Bcm = SpatialInertia(geometry.mass, np.zeros(3), G)
    M_BO = M_Bcm.Shift(-np.asarray(geometry.com, dtype=float))
    body = plant.AddRigidBody(geometry.name, model_instance, M_BO)
    friction = CoulombFriction(geometry.friction, geometry.friction)
    for i, piece in enumerate(geometry.pieces):
        X = RigidTransform(piece.X_OP)
        if piece.collision:
            collision_shape = piece.drake_collision_shape()
            props = ProximityProperties()
            AddContactMaterial(
                dissipation=HUNT_CROSSLEY_DISSIPATION, friction=friction, properties=props
            )
            if not isinstance(collision_shape, Sphere):
                AddCompliantHydroelasticProperties(
                    resolution_hint=0.01,
                    hydroelastic_modulus=OBJECT_HYDRO_MODULUS,
                    properties=props,
                )
            plant.RegisterCollisionGeometry(
                body, X, collision_shape, f"{geometry.name}_c{i}", props
            )
        if geometry.visual_mesh is None:
            plant.RegisterVisualGeometry(
                body,
                X,
                piece.drake_shape(),
                f"{geometry.name}_v{i}",
                np.asarray(piece.rgba, dtype=float),
            )
    if geometry.visual_mesh is not None:
        mesh = Mesh(InMemoryMesh(mesh_file=_obj_memory_file(geometry.visual_mesh, geometry.name)))
        plant.RegisterVisualGeometry(
            body,
            RigidTransform(),
            mesh,
            f"{geometry.name}_visual",
            np.asarray(geometry.visual_rgba, dtype=float),
        )
    return body


def pose_matrix(rpy: tuple[float, float, float] = (0, 0, 0), xyz=(0, 0, 0)) -> np.ndarray:
    """4x4 pose from roll-pitch-yaw [rad] and a translation [m]."""
    from pydrake.math import RollPitchYaw

    X = np.eye(4)
    X[:3, :3] = RotationMatrix(RollPitchYaw(*rpy)).matrix()
    X[:3, 3] = xyz
    return X
