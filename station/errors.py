"""Exception types raised by the station package.

Every message says what was wrong and what is valid, so the CLI can print it as one line.
"""


class StationError(Exception):
    """Base class of every error the station package raises."""


class ScenarioError(StationError, ValueError):
    """A scenario file, name, override or field value is invalid."""


class ObjectSpecError(StationError, ValueError):
    """An object description (category, dimensions, scale, density, file) is invalid."""


class MeshImportError(ObjectSpecError):
    """A user mesh could not be found, read or turned into collision geometry."""


class SimulationError(StationError, RuntimeError):
    """A simulation went wrong (for example, an object left the scene at high speed)."""
