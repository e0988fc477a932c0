"""A failed simulation step as one :class:`SimulationError` that names the objects involved.

Drake reports a failed contact computation (for example ``Cannot instantiate plane from
normal ...`` from a degenerate hydroelastic element) as a bare ``RuntimeError`` with no body
names. The state before the failed step is still in the context, so the objects touching
something there are the candidates; the message names them and keeps Drake's first line.
"""

from __future__ import annotations

from pydrake.systems.framework import Context

from station.errors import SimulationError


def objects_in_contact(station, root: Context) -> list[str]:
    """Names of the station's objects whose collision geometry penetrates anything in the
    state of ``root`` (point-pair queries; pairs Drake cannot query are skipped)."""
    plant = station.plant
    pc = station.plant_context(root)
    query = plant.get_geometry_query_input_port().Eval(pc)
    owner = {}
    for o in station.objects:
        for gid in plant.GetCollisionGeometriesForBody(o.body):
            owner[gid] = o.name
    try:
        pairs = query.ComputePointPairPenetration()
    except RuntimeError:
        return []
    names: list[str] = []
    for p in pairs:
        for gid in (p.id_A, p.id_B):
            n = owner.get(gid)
            if n is not None and n not in names:
                names.append(n)
    return names


def simulation_failure(
    station,
    root: Context,
    error: Exception,
    elapsed: float,
) -> SimulationError:
    """The :class:`SimulationError` for ``error`` raised by a step ``elapsed`` seconds into a
    settle: one line naming the objects in contact (user meshes first) and Drake's reason."""
    names = objects_in_contact(station, root)
    meshes = {
        o.name for o in station.objects if o.geometry is not None and o.geometry.category == "mesh"
    }
    names.sort(key=lambda n: n not in meshes)
    drake_line = (str(error).strip().splitlines() or [type(error).__name__])[0]
    where = f"with {', '.join(names)} in contact" if names else "with no object in contact"
    first = names[0] if names else "the scene"
    return SimulationError(
        f"{first}: the simulation failed after {elapsed:.3f} s {where} (Drake: {drake_line}); "
        "a user mesh's collision pieces may be degenerate: try collision: convex_hull"
    )
