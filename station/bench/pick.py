"""``pickstation bench pick``: clutter clearance on seeded default scenes, per detector.

Each detector clears the same scenes (the scenario's clutter dropped with seeds
``BENCH_SEEDS``: seeds that no pipeline setting was tuned on) through the batch runner; the
report gives the issue's totals per detector (``attempt_success_rate``, ``completion_rate``,
``attempts``, ``scenes``, ``stage_ms``, ``wall_s_per_attempt``, ``wall_s_per_sim_s``,
failures), every scene's line (the objects left on the table, every attempt's record:
outcome, reason, grasp, stage times), which detector did best, and the targets met or not.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Callable, Sequence

from station.pipeline.batch import run_episodes
from station.pipeline.config import PipelineConfig
from station.pipeline.records import summarize
from station.scenario import Scenario

#: The scene seeds of the benchmark (ten; the pipeline was developed on seeds 0-9).
BENCH_SEEDS = tuple(range(100, 110))
#: The detectors compared by default: the learned one against the analytic baseline.
DEFAULT_DETECTORS = ("ngs", "antipodal")
#: Targets on a 2-core machine (the issue's; the paper's real-robot figures are 0.90 / 1.00).
TARGETS = {"attempt_success_rate": 0.90, "completion_rate": 1.0, "wall_s_per_attempt": 10.0}


def bench_pick(
    scenario: Scenario,
    detectors: Sequence[str] | None = None,
    *,
    scenes: int | None = None,
    quick: bool = False,
    workers: int = 1,
    log: Callable[[str], None] = lambda m: None,
) -> dict:
    """Clear ``scenes`` seeded scenes (default 10; ``quick``: 1 scene, 2 attempts, antipodal
    only) with each detector; returns the JSON-ready report."""
    names = list(detectors or (("antipodal",) if quick else DEFAULT_DETECTORS))
    n = 1 if quick else (scenes or len(BENCH_SEEDS))
    seeds = [BENCH_SEEDS[0] + k for k in range(n)]
    out: dict = {
        "scenes": seeds,
        "objects_per_scene": len(scenario.objects),
        "workers": workers,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "detectors": {},
    }
    for name in names:
        cfg = PipelineConfig(detector=name, max_attempts=2 if quick else 15)
        log(f"bench pick: {name} on {n} scene(s), seeds {seeds[0]}..{seeds[-1]}")
        episodes = run_episodes(scenario, cfg, seeds, workers=workers, progress=False)
        totals = summarize(episodes)
        totals["per_scene"] = [
            {
                "seed": e.seed,
                "objects": e.objects,
                "in_bin": len(e.in_bin),
                "left_on_table": list(e.on_table),
                "attempts": len(e.attempts),
                "successes": e.successes,
                "cleared": e.cleared,
                "ended": e.ended,
                "wall_s": round(e.wall_s, 1),
                "sim_time": round(e.sim_time, 2),
                "outcomes": [a.outcome.value for a in e.attempts],
                "attempt_records": [a.to_json() for a in e.attempts],
            }
            for e in episodes
        ]
        out["detectors"][name] = totals
        log(
            f"  {name}: attempt success {totals['attempt_success_rate']}, completion "
            f"{totals['completion_rate']}, {totals['attempts']} attempts, "
            f"{totals['wall_s_per_attempt']} s/attempt ({totals['wall_s_per_sim_s']} wall s per "
            "simulated s)"
        )
    ranked = sorted(
        out["detectors"].items(),
        key=lambda kv: (kv[1]["completion_rate"] or 0.0, kv[1]["attempt_success_rate"] or 0.0),
        reverse=True,
    )
    best, bt = ranked[0]
    out["best"] = best
    base = out["detectors"].get("antipodal")
    out["targets"] = {
        "attempt_success_rate": _met(bt["attempt_success_rate"], TARGETS["attempt_success_rate"]),
        "completion_rate": _met(bt["completion_rate"], TARGETS["completion_rate"]),
        "wall_s_per_attempt": _met(
            bt["wall_s_per_attempt"], TARGETS["wall_s_per_attempt"], below=True
        ),
        "better_than_antipodal": (
            None
            if base is None or best == "antipodal"
            else (bt["attempt_success_rate"] or 0.0) > (base["attempt_success_rate"] or 0.0)
        ),
    }
    return out


def _met(value: float | None, target: float, below: bool = False) -> dict:
    ok = value is not None and (value <= target if below else value >= target)
    return {"value": value, "target": target, "met": bool(ok)}
