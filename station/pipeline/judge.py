"""Ground truth for the record: where each object is (in the bin, on the table, neither),
which one an attempt lifted, what it knocked off and how a transport ended.

The supervisor judges from the simulation's body positions (W, metres) and nothing of the
pipeline's decisions uses them, except ending the episode once the table is clear. Objects
are judged with the arm at home, so an object over the bin lies in it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from station.pipeline.records import Outcome

#: Half the bin's inside width [m]: an object within this of the drop point (x, y), not above
#: it, is in the bin.
BIN_HALF_WIDTH = 0.15
#: The table's top outline in W [m] (x, y), as the shipped table model.
TABLE_X = (0.15, 0.95)
TABLE_Y = (-0.40, 0.40)
#: Below this height [m] an object has left the table top (it fell to the floor).
OFF_TABLE_Z = -0.05


def knocked_off(
    at_capture: tuple[str, ...] | list[str],
    target: str | None,
    on_table: list[str],
    in_bin: list[str],
) -> list[str]:
    """Of the objects on the table when the attempt captured (``at_capture``), those other
    than the one it lifted (``target``) that are now neither on the table nor in the bin,
    in capture order."""
    gone = set(on_table) | set(in_bin)
    return [n for n in at_capture if n != target and n not in gone]


@dataclasses.dataclass(frozen=True)
class Whereabouts:
    """Names of the objects in the bin and on the table (each in object order)."""

    in_bin: list[str]
    on_table: list[str]


@dataclasses.dataclass(frozen=True)
class Judge:
    """Judges objects ``names`` for a bin whose drop point is ``drop_W`` (3,) [m]."""

    names: tuple[str, ...]
    drop_W: np.ndarray

    def in_bin(self, p: np.ndarray) -> bool:
        """Inside the bin's walls and not above the drop point (on the floor, or on what
        lies there: a pile can rise over the walls)."""
        d = self.drop_W
        return bool(np.all(np.abs(p[:2] - d[:2]) < BIN_HALF_WIDTH) and p[2] < d[2] + 0.05)

    def whereabouts(self, positions: list[np.ndarray]) -> Whereabouts:
        """Where the objects at ``positions`` (one (3,) per name) are."""
        in_bin, on_table = [], []
        for name, p in zip(self.names, positions, strict=True):
            if self.in_bin(p):
                in_bin.append(name)
            elif TABLE_X[0] < p[0] < TABLE_X[1] and TABLE_Y[0] < p[1] < TABLE_Y[1]:
                if p[2] > OFF_TABLE_Z:
                    on_table.append(name)
        return Whereabouts(in_bin, on_table)

    def lifted(
        self, positions: list[np.ndarray], start_z: tuple[float, ...], lift_height: float
    ) -> str | None:
        """The object that rose most since ``start_z`` (its height at the capture), when it
        rose more than half of ``lift_height`` [m]; else None."""
        rise = [p[2] - z0 for p, z0 in zip(positions, start_z, strict=True)]
        best = int(np.argmax(rise)) if rise else -1
        if best >= 0 and rise[best] > 0.5 * lift_height:
            return self.names[best]
        return None


def transport_outcome(
    target: str | None, where: Whereabouts, held_over_bin: bool | None = None
) -> tuple[Outcome, str]:
    """How a transport of ``target`` (the lifted object; None: nothing rose) ended, and why
    when it failed. ``held_over_bin``: whether the gripper still held something when it
    began to open over the bin (None: not read); an object lost before that slipped in
    transport, wherever it came to rest."""
    if target is None:  # held something (width, force) that did not rise with the lift
        return Outcome.MISSED, "nothing rose with the lift"
    if target in where.in_bin:
        return Outcome.SUCCESS, ""
    if target in where.on_table:
        return Outcome.SLIPPED_TRANSPORT, f"{target} fell back onto the table"
    if held_over_bin is False:
        return (
            Outcome.SLIPPED_TRANSPORT,
            f"{target} left the gripper on the way to the bin and is neither in the bin nor "
            "on the table",
        )
    return Outcome.DROPPED_OUTSIDE, f"{target} is neither in the bin nor on the table"
