"""Run a pick episode or a closed-loop trial on a named regression scene (or any scenario)
with your own detector, grasp source, selector, transit planner or time parameterization,
and assert on the result with messages that say what happened."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from perception.detectors import Detector
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from planning import TimeParameterizer, TransitPlanner
from station.pipeline.config import PipelineConfig
from station.pipeline.episode import run_episode
from station.pipeline.records import EpisodeResult, Outcome
from station.pipeline.selection import GraspSelector
from station.pipeline.sources import CallableSource, FileSource, GraspSource
from station.pipeline.track_episode import TrackResult, run_track_trial
from station.pipeline.track_targets import TrackConfig
from station.scenario import Scenario
from station.testing.scenes import regression_scene

GraspFn = Callable[[RgbdFrame, int], "GraspSet | np.ndarray"]


def _scenario(scene: str | Scenario, seed: int | None) -> Scenario:
    if isinstance(scene, str):
        return regression_scene(scene, seed)
    if seed is not None:
        import copy

        scene = copy.deepcopy(scene)
        scene.random_seed = seed
    return scene


def run_pick(
    scene: str | Scenario = "two_objects",
    *,
    seed: int | None = None,
    config: PipelineConfig | None = None,
    detector: Detector | str | None = None,
    grasps: GraspSource | GraspFn | str | Path | None = None,
    grasps_frame: str = "camera",
    selector: GraspSelector | None = None,
    transit: TransitPlanner | None = None,
    parameterizer: TimeParameterizer | None = None,
    max_attempts: int | None = None,
    replay: str | Path | None = None,
) -> EpisodeResult:
    """One clutter-clearance episode on ``scene`` (a regression scene name or a scenario).

    Grasps from ``grasps`` (a :class:`GraspSource`, a callable ``fn(frame, attempt)``
    returning a GraspSet or graspnetAPI rows in ``grasps_frame``, or a ``.npy`` file/folder),
    else ``detector`` (an instance or a registered name), else the config's detector.
    """
    cfg = config or PipelineConfig()
    if isinstance(detector, str):
        import dataclasses

        cfg = dataclasses.replace(cfg, detector=detector)
        detector = None
    if max_attempts is not None:
        import dataclasses

        cfg = dataclasses.replace(cfg, max_attempts=max_attempts)
    source: GraspSource | None
    if grasps is None or isinstance(grasps, GraspSource):
        source = grasps
    elif isinstance(grasps, (str, Path)):
        source = FileSource(Path(grasps), grasps_frame)
    else:
        source = CallableSource(grasps, frame=grasps_frame)
    return run_episode(
        _scenario(scene, seed), cfg, source=source, detector=detector, selector=selector,
        transit=transit, parameterizer=parameterizer, replay=replay,
    )  # fmt: skip


def run_track(
    scene: str | Scenario = "conveyor",
    *,
    seed: int = 0,
    config: TrackConfig | None = None,
    detector: Detector | str = "antipodal",
    replay: str | Path | None = None,
) -> TrackResult:
    """One closed-loop trial (seeded: the object and the start) on ``scene``."""
    sc = _scenario(scene, None)
    if isinstance(detector, str):
        return run_track_trial(sc, seed, config, detector_name=detector, replay=replay)
    return run_track_trial(sc, seed, config, detector=detector, replay=replay)


def _lines(result: EpisodeResult) -> str:
    return (
        "; ".join(f"attempt {a.attempt}: {a.outcome.value} ({a.message})" for a in result.attempts)
        or "no attempts"
    )


def assert_cleared(result: EpisodeResult) -> None:
    """Fail unless every object that started on the table ended in the bin."""
    if not result.cleared:
        raise AssertionError(
            f"table not cleared ({result.ended}); left on the table: {result.on_table}; "
            + _lines(result)
        )


def assert_attempt_success_at_least(result: EpisodeResult, rate: float) -> None:
    """Fail when the share of successful attempts is below ``rate``."""
    got = result.attempt_success_rate or 0.0
    if got < rate:
        raise AssertionError(f"attempt success {got:.2f} < {rate:.2f}: " + _lines(result))


def assert_no_outcome(result: EpisodeResult, *outcomes: Outcome) -> None:
    """Fail when any attempt ended with one of ``outcomes`` (e.g. ``Outcome.COLLISION``)."""
    bad = [a for a in result.attempts if a.outcome in outcomes]
    if bad:
        raise AssertionError(
            "; ".join(f"attempt {a.attempt}: {a.outcome.value} ({a.message})" for a in bad)
        )
