"""Drop tests of the station's contact physics (``station.drop_test``).

Every procedural category and two user meshes (a convex ellipsoid and a concave bracket that
goes through the convex decomposition), dropped from 0.05-0.5 m flat, on an edge and on a
corner, onto the table and into the bin: no NaN, no energy made (total energy never more
than 1% above the start), rebound at most 15% of the drop height, at rest at most 1 mm
inside the support. A representative subset runs by default (the cases that failed with the
rigid table and bin); the full 240-drop matrix is ``slow`` (CI runs it; ``pickstation bench
station`` reports its figures).
"""

import itertools

import numpy as np
import pytest

from station.drop_test import ORIENTATIONS, TARGETS, drop_object, write_test_meshes
from station.objects.library import CATEGORIES, make_object
from station.objects.mesh_import import mesh_object

MAX_ENERGY_GAIN = 0.01
MAX_REBOUND_RATIO = 0.15
MAX_REST_PENETRATION = 1e-3  # m
HEIGHTS = (0.05, 0.15, 0.3, 0.5)
MESHES = ("ellipsoid", "bracket")
OBJECTS = tuple(sorted(CATEGORIES)) + MESHES


@pytest.fixture(scope="module")
def geometries(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drop_meshes")
    out = {c: make_object(c, c, np.random.default_rng(0)) for c in sorted(CATEGORIES)}
    for path in write_test_meshes(folder):
        out[path.stem] = mesh_object(path.stem, path, density=600.0, seed=0)
    return out


def _check(r):
    where = f"{r.name} from {r.height} m, {r.orientation}, onto the {r.target}"
    assert r.finite, f"{where}: NaN state"
    assert r.energy_gain <= MAX_ENERGY_GAIN, f"{where}: energy rose by {r.energy_gain:.3g} x E0"
    assert r.rebound_ratio <= MAX_REBOUND_RATIO, f"{where}: rebound {r.rebound_ratio:.3f} x h"
    assert r.rest_penetration_m <= MAX_REST_PENETRATION, (
        f"{where}: rests {1000 * r.rest_penetration_m:.2f} mm inside the support"
    )


def test_the_user_meshes_take_both_import_paths(geometries):
    assert len(geometries["ellipsoid"].pieces) == 1, "the convex mesh is its hull"
    assert len(geometries["bracket"].pieces) > 1, "the concave mesh is decomposed"


# The failures of the issue under a rigid table and bin (flat faces and thin walls at impact
# speed: energy made, objects pushed into the support), and one case of each other kind.
REPRESENTATIVE = [
    ("cuboid", 0.3, "flat", "table"),
    ("cuboid", 0.15, "flat", "bin"),
    ("bowl", 0.5, "flat", "table"),
    ("bowl", 0.05, "edge", "bin"),
    ("mug", 0.3, "corner", "table"),
    ("soda_can", 0.3, "flat", "table"),
    ("bottle", 0.5, "edge", "bin"),
    ("cylinder", 0.15, "flat", "table"),
    ("tissue_box", 0.5, "corner", "bin"),
    ("toy_car", 0.3, "edge", "table"),
    ("ellipsoid", 0.3, "flat", "bin"),
    ("bracket", 0.5, "corner", "table"),
]


@pytest.mark.parametrize("name,height,orientation,target", REPRESENTATIVE)
def test_drop_representative(geometries, name, height, orientation, target):
    _check(drop_object(geometries[name], height, orientation, target))


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,height,orientation,target",
    list(itertools.product(OBJECTS, HEIGHTS, ORIENTATIONS, TARGETS)),
)
def test_drop_matrix(geometries, name, height, orientation, target):
    _check(drop_object(geometries[name], height, orientation, target))
