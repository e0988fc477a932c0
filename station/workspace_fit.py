"""Does the clutter fit the drop region? Checked before anything is simulated.

Objects dropped over ``clutter.region`` come to rest mostly lying on their largest face, so an
object's resting footprint is taken as the product of its two largest bounding-box extents
[m^2]. A pile whose summed footprints cover the region more than :data:`MAX_LAYERS` times
cannot settle there: objects are dropped from ever higher stacks, slide off onto the robot or
the floor, or hit the pile fast enough to make the simulation unstable. A single object whose
smallest two extents do not fit within the region's sides cannot lie in it at all.

Two checks: :func:`check_object_count` from the scenario alone (a lower bound per object, so it
is cheap and runs in scenario validation, before a single object is made: a count of 10000 is
refused at once), and :func:`check_workspace_fit` with the objects' actual geometry (in
``make_station``, before the plant is built).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from station.errors import ScenarioError

#: The summed resting footprints of the dropped objects may cover the region this many times.
MAX_LAYERS = 2.0
#: The smallest resting footprint a library object can have [m^2]: a 3 cm cube, the lower
#: bound of every dimension of ``station.objects.library.make_cuboid``; every other category
#: is larger. A lower bound, so :func:`check_object_count` never refuses a pile that fits.
SMALLEST_LIBRARY_FOOTPRINT_M2 = 0.03 * 0.03


def region_area(region: Sequence[float]) -> float:
    """Area of ``[x_min, x_max, y_min, y_max]`` [m^2]."""
    return (region[1] - region[0]) * (region[3] - region[2])


def _region_text(region: Sequence[float]) -> str:
    x0, x1, y0, y1 = region
    return f"clutter.region {[float(v) for v in region]} ({x1 - x0:.2f} m x {y1 - y0:.2f} m)"


def check_region(region: Sequence[float]) -> None:
    """Refuse a drop region off the table top (objects dropped there are lost at once)."""
    from station.clutter import TABLE_X, TABLE_Y

    x0, x1, y0, y1 = region
    if not (TABLE_X[0] <= x0 and x1 <= TABLE_X[1] and TABLE_Y[0] <= y0 and y1 <= TABLE_Y[1]):
        raise ScenarioError(
            f"clutter.region {[float(v) for v in region]} is off the table: it must lie within "
            f"x {list(TABLE_X)}, y {list(TABLE_Y)} m"
        )


def max_library_objects(region: Sequence[float]) -> int:
    """The most library objects that could fit the region (all of the smallest size)."""
    return int(MAX_LAYERS * region_area(region) / SMALLEST_LIBRARY_FOOTPRINT_M2)


def check_object_count(n_unplaced: int, region: Sequence[float]) -> None:
    """Refuse more unplaced library objects than the region could hold even if every one
    were of the smallest size (raises :class:`ScenarioError` giving the limit)."""
    limit = max_library_objects(region)
    if n_unplaced > limit:
        raise ScenarioError(
            f"{n_unplaced} objects to drop cannot fit {_region_text(region)}: even the "
            f"smallest library objects fit at most {limit} there ({MAX_LAYERS:g} layers of "
            f"3 cm cubes); use fewer objects (objects[].count, clutter.random_objects) or a "
            "larger clutter.region"
        )


def resting_footprint(extents: Sequence[float]) -> float:
    """The footprint of a box of these extents lying on its largest face [m^2]."""
    e = np.sort(np.asarray(extents, dtype=float))
    return float(e[1] * e[2])


def check_workspace_fit(
    region: Sequence[float], objects: Sequence[tuple[str, Sequence[float]]]
) -> None:
    """Refuse unplaced objects (name, bounding-box extents [m]) that cannot settle in the
    region: one too large to lie in it, or all together more than :data:`MAX_LAYERS` layers
    of footprints. Raises :class:`ScenarioError` saying the limit."""
    x0, x1, y0, y1 = region
    sides = sorted((x1 - x0, y1 - y0))
    for name, extents in objects:
        e = sorted(float(v) for v in extents)
        if not all(math.isfinite(v) for v in e):
            raise ScenarioError(f"object {name} has a non-finite size {list(extents)}")
        if e[0] > sides[0] or e[1] > sides[1]:
            raise ScenarioError(
                f"object {name} ({e[2]:.3f} x {e[1]:.3f} x {e[0]:.3f} m) is larger than "
                f"{_region_text(region)}: it cannot lie in the drop region; scale it down "
                "(scale of a !MeshObject), place it with X_WO, or enlarge clutter.region"
            )
    if not objects:
        return
    footprints = [resting_footprint(ext) for _, ext in objects]
    capacity = MAX_LAYERS * region_area(region)
    total = sum(footprints)
    if total > capacity:
        fitting = int(capacity / (total / len(footprints)))
        raise ScenarioError(
            f"{len(objects)} objects to drop cannot settle in {_region_text(region)}: their "
            f"resting footprints add up to {total:.3f} m^2, more than the {capacity:.3f} m^2 "
            f"of {MAX_LAYERS:g} layers over the region; about {fitting} objects of these "
            "sizes fit: use fewer objects or a larger clutter.region"
        )
