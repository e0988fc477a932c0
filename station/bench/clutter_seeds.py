"""How often the default clutter drop goes wrong over many seeds.

Each seed builds the scenario's station (no cameras: they do not touch the physics), drops
its objects with ``place_clutter`` and settles them with ``settle`` (``drop_and_settle``, the
path of the ``scene`` job) and is counted as ``unstable`` (``settle`` raised
:class:`SimulationError`: an object faster than ``EXPLODED_SPEED``) or ``unsettled`` (not at
rest within ``clutter.settle_time``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable

from station.clutter import drop_and_settle
from station.errors import SimulationError
from station.scenario import Scenario


@dataclasses.dataclass
class SettleSurvey:
    """Seeds tried and those that ended unstable or unsettled, with the reasons."""

    seeds: list[int]
    unstable: list[int]
    unsettled: list[int]
    messages: dict[int, str]

    def to_json(self) -> dict:
        return {
            "clutter_seeds": len(self.seeds),
            "clutter_seeds_unstable": len(self.unstable),
            "clutter_seeds_unsettled": len(self.unsettled),
            "clutter_unstable_seeds": self.unstable,
            "clutter_unsettled_seeds": self.unsettled,
        }


def survey_seeds(
    scenario: Scenario,
    seeds: Iterable[int],
    log: Callable[[str], None] | None = None,
) -> SettleSurvey:
    """Drop and settle ``scenario`` once per ``random_seed`` in ``seeds``."""
    seeds = [int(s) for s in seeds]
    unstable, unsettled, messages = [], [], {}
    for s in seeds:
        sc = dataclasses.replace(scenario, random_seed=s)
        try:
            report = drop_and_settle(sc, cameras=False).report
        except SimulationError as e:
            unstable.append(s)
            messages[s] = str(e)
        else:
            if not report.settled:
                unsettled.append(s)
                messages[s] = f"max speed {report.max_speed:.4f} m/s after {report.time:.2f} s"
        if log is not None and s in messages:
            log(f"clutter seed {s}: {messages[s]}")
    return SettleSurvey(seeds, unstable, unsettled, messages)
