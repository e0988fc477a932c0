"""Named regression scenes: small, fixed scenarios a pick stack's systems tests run against.

Each is a shipped named scenario with overrides (``models/scenarios/scenarios.yaml``), so a
failing test can be replayed with ``pickstation clear --scenario-name ... --scenario-text``.
"""

from __future__ import annotations

import dataclasses

from station.errors import ScenarioError
from station.scenario import Scenario, load_scenario


@dataclasses.dataclass(frozen=True)
class RegressionScene:
    """A named scene: the shipped scenario it builds on, YAML overrides, what it exercises."""

    name: str
    scenario_name: str
    overrides: str
    about: str

    def scenario(self, seed: int | None = None) -> Scenario:
        """The scene as a :class:`Scenario` (``seed`` overrides its random seed)."""
        s = load_scenario(scenario_name=self.scenario_name, scenario_text=self.overrides)
        if seed is not None:
            if not (isinstance(seed, int) and seed >= 0):
                raise ScenarioError(
                    f"a regression scene's seed must be an integer >= 0, got {seed!r}"
                )
            s.random_seed = seed
        return s


_SETTLE = "clutter: {settle_time: 2.0}"

SCENES: dict[str, RegressionScene] = {
    s.name: s
    for s in (
        RegressionScene(
            "two_objects",
            "clutter",
            "{objects: [{category: cuboid}, {category: soda_can}], " + _SETTLE + "}",
            "a box and a can, apart: the quickest clear (two attempts)",
        ),
        RegressionScene(
            "single_box",
            "single_box",
            "{}",
            "one box at a known pose in front of the robot",
        ),
        RegressionScene(
            "tall_and_flat",
            "clutter",
            "{objects: [{category: bottle}, {category: tissue_box}], " + _SETTLE + "}",
            "a tall bottle beside a flat box: grasps that must avoid the neighbour",
        ),
        RegressionScene(
            "clutter",
            "clutter",
            "{}",
            "the default six-object clutter (the README's main job)",
        ),
        RegressionScene(
            "empty_table", "empty", "{}", "nothing to pick: the episode ends with no grasp"
        ),
        RegressionScene("conveyor", "conveyor", "{}", "one object on a belt at 0.05 m/s"),
        RegressionScene("handover", "handover", "{}", "one object in a wandering hand"),
    )
}


def regression_scene(name: str, seed: int | None = None) -> Scenario:
    """The named regression scene's scenario; an unknown name lists the valid ones."""
    if name not in SCENES:
        raise ScenarioError(f"no regression scene {name!r}; valid: {', '.join(sorted(SCENES))}")
    return SCENES[name].scenario(seed)
