"""Objects in the cell: convex-piece geometry and mass, the procedural library, mesh import."""

from station.objects.geometry import ObjectGeometry, Piece, add_object_to_plant
from station.objects.library import CATEGORIES, make_object
from station.objects.mesh_import import mesh_object

__all__ = [
    "CATEGORIES",
    "ObjectGeometry",
    "Piece",
    "add_object_to_plant",
    "make_object",
    "mesh_object",
]
