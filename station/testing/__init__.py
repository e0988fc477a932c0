"""What users' own systems tests import: named regression scenes, one-call episodes and
trials with their own parts, assertions with readable failures, and pytest fixtures (the
``pickstation`` pytest plugin: ``pick_scene``, ``pick_episode``, ``track_trial``)."""

from station.testing.episodes import (
    assert_attempt_success_at_least,
    assert_cleared,
    assert_no_outcome,
    run_pick,
    run_track,
)
from station.testing.scenes import SCENES, RegressionScene, regression_scene

__all__ = [
    "SCENES",
    "RegressionScene",
    "assert_attempt_success_at_least",
    "assert_cleared",
    "assert_no_outcome",
    "regression_scene",
    "run_pick",
    "run_track",
]
