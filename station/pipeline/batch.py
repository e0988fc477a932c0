"""Many clutter-clearance episodes through the batch runner (``station.runner``): one task per
scene seed, each a pure function of (scenario text, pipeline config, seed), so a local pool,
Ray or one process give the same episodes for the same seeds."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from pathlib import Path

from station.errors import StationError
from station.pipeline.config import PipelineConfig
from station.pipeline.records import EpisodeResult
from station.scenario import Scenario, dump_scenario, load_scenario_text


@dataclasses.dataclass(frozen=True)
class EpisodeJob:
    """What every episode task shares (picklable): the scenario as YAML text, the pipeline
    config, the scene seeds (task i runs ``seeds[i]``), an optional grasp-file source
    (path, frame), where the first scene's replay goes, and the base for relative meshes."""

    scenario_yaml: str
    config: PipelineConfig
    seeds: tuple[int, ...]
    grasps: tuple[str, str] | None = None
    replay_first: str | None = None
    base_dir: str | None = None
    progress: bool = False


def episode_task(job: EpisodeJob, index: int) -> EpisodeResult:
    """Task ``index``: the episode on scene seed ``job.seeds[index]`` (runs in a worker)."""
    from station.pipeline.episode import run_episode
    from station.pipeline.sources import FileSource

    scenario = load_scenario_text(job.scenario_yaml)
    scenario.random_seed = job.seeds[index]
    source = FileSource(Path(job.grasps[0]), job.grasps[1]) if job.grasps else None
    replay = job.replay_first if index == 0 else None
    base = Path(job.base_dir) if job.base_dir else None
    if not job.progress:
        return run_episode(scenario, job.config, source=source, replay=replay, base_dir=base)
    from tqdm import tqdm

    with tqdm(
        total=job.config.max_attempts, desc=f"seed {scenario.random_seed}", unit="attempt"
    ) as bar:

        def show(s, t: float) -> None:
            done = len(s.records)
            if done > bar.n:
                bar.update(done - bar.n)
            ok = sum(r.success for r in s.records)
            bar.set_postfix_str(f"{ok} picked, {s.phase.name.lower()}, sim {t:.0f} s")

        return run_episode(
            scenario, job.config, source=source, replay=replay, base_dir=base, progress=show
        )


def run_episodes(
    scenario: Scenario,
    config: PipelineConfig,
    seeds: Sequence[int],
    *,
    grasps: tuple[str | Path, str] | None = None,
    replay_first: str | Path | None = None,
    base_dir: Path | None = None,
    workers: int | None = 1,
    backend: str = "local",
    progress: bool = True,
) -> list[EpisodeResult]:
    """One episode per seed in ``seeds`` (the scenario's clutter seed), in seed order.

    ``grasps``: (path, frame) of graspnetAPI files instead of ``config.detector``;
    ``workers``: processes (1 = this process; None = the CPU count). An episode that
    raises (a bug, not a simulation error: those end the episode with a reason)
    comes back as an episode with no attempts whose ``ended`` gives the error, after the
    others ran (nothing is lost). ``progress``: a bar over the episodes (and over each
    episode's attempts when they run in this process). Several seeds run each in a new
    worker process (one BLAS thread), whatever ``workers``: an episode in a process that ran
    another before could come out differently (its numerics depend on the process's
    history), so a seed's episode is the same in any batch; one seed with one worker runs in
    this process.
    """
    from station.runner import run_batch

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise StationError("run_episodes needs at least one seed")
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise StationError(f"seeds must be distinct integers >= 0, got {seeds}")
    job = EpisodeJob(
        dump_scenario(copy.deepcopy(scenario)),
        config,
        tuple(seeds),
        (str(Path(grasps[0]).resolve()), grasps[1]) if grasps else None,
        str(Path(replay_first).resolve()) if replay_first else None,
        str(Path(base_dir).resolve()) if base_dir else None,
        progress=progress and workers == 1 and len(seeds) == 1,
    )
    batch = run_batch(
        episode_task,
        job,
        len(seeds),
        backend=backend,
        workers=workers,
        progress=progress and len(seeds) > 1,
        desc="episodes",
        fresh_process=len(seeds) > 1,
    )
    out = []
    for r, seed in zip(batch.results, seeds, strict=True):
        if r.ok:
            out.append(r.value)
        else:
            failed = f"task failed: {r.error}"
            out.append(EpisodeResult(seed, [], failed, False, 0, [], [], r.wall_s, 0.0))
    return out
