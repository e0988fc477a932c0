"""``pickstation track``: closed-loop grasping of a moving object (conveyor or handover).

```
pickstation track [--scenario conveyor|handover | --scenario-file F --scenario-name N]
                  [--scenario-text YAML] [--speed M_PER_S] [--trials N] [--seed S]
                  [--detector NAME] [--perception-period S] [--keep-object]
                  [--track-config FILE] [--track-config-text YAML] [--workers N]
                  [--json PATH] [--out DIR] [--no-replay] [--quiet]
```
``--track-config`` / ``--track-config-text`` load a :class:`TrackConfig` (YAML, the text
over the file; ``--perception-period`` over both).
Runs ``--trials`` seeded trials (seeds ``--seed``, ``--seed + 1``, ...; each picks the
carried object and jitters the start); prints one line per trial and the totals
(``success_rate``, ``perception_hz``, latency); ``--json`` / ``--out`` (``track.json`` and the
first trial's ``replay.html``) get every trial's outcome, reason and timings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from station.cli.args import add_scenario_args, load_scenario_args

SCENARIOS = ("conveyor", "handover")


def _cmd_track(args: argparse.Namespace) -> int:
    from perception.config_io import rebuilt
    from station.config_io import load_typed
    from station.errors import StationError
    from station.output_paths import check_output_dir, check_output_file
    from station.pipeline.track_config import TrackConfig
    from station.pipeline.track_episode import (
        TRACK_CATEGORIES,
        run_track_trials,
        summarize_track,
    )

    if args.json is not None:
        check_output_file(args.json, "--json")
    if args.out is not None:
        check_output_dir(
            args.out,
            "--out",
            replaceable=lambda p: (Path(p) / "track.json").is_file(),
            what="a previous track output (with track.json)",
        )
    if args.trials < 1:
        raise StationError(f"--trials must be >= 1, got {args.trials}")
    if args.seed < 0:
        raise StationError(f"--seed must be >= 0, got {args.seed}")
    if args.workers < 1:
        raise StationError(f"--workers must be >= 1, got {args.workers}")
    if args.speed is not None and not args.speed >= 0:
        raise StationError(f"--speed must be >= 0 m/s, got {args.speed}")
    if args.detector is not None:
        from perception.detectors import detector_entry

        detector_entry(args.detector)
    if args.scenario is not None:
        if args.scenario_name is not None:
            raise StationError("give --scenario or --scenario-name, not both")
        args.scenario_name = args.scenario
    elif args.scenario_name is None and args.scenario_file is None:
        args.scenario_name = "conveyor"
    scenario = load_scenario_args(args)
    if not scenario.mover.kind:
        raise StationError(
            "this scenario has no mover; track needs a moving object: --scenario "
            f"{' or '.join(SCENARIOS)}, or a scenario with a mover"
        )
    if args.speed is not None:
        scenario.mover.speed = float(args.speed)
    config = TrackConfig()
    what = "track config"
    if args.track_config is not None:
        config = load_typed(TrackConfig, what, filename=args.track_config, defaults=config)
    if args.track_config_text:
        config = load_typed(TrackConfig, what, data=args.track_config_text, defaults=config)
    if args.perception_period is not None:
        config = dataclasses.replace(config, perception_period=args.perception_period)
    config = rebuilt(config)  # every field's checks on the loaded values
    replay = None
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        if not args.no_replay:
            replay = args.out / "replay.html"
    seeds = list(range(args.seed, args.seed + args.trials))
    detector = args.detector or "antipodal"
    if not args.quiet:
        print(
            f"tracking: {args.trials} {scenario.mover.kind} trial(s) at "
            f"{scenario.mover.speed:.3f} m/s, detector {detector}",
            file=sys.stderr,
        )
    results = run_track_trials(
        scenario,
        seeds,
        config,
        detector=detector,
        replay_first=replay,
        workers=args.workers,
        progress=not args.quiet,
        categories=None if args.keep_object else TRACK_CATEGORIES,
    )
    totals = summarize_track(results)
    report = {
        "totals": totals,
        "scenario": scenario.mover.kind,
        "speed": scenario.mover.speed,
        "config": dataclasses.asdict(config),
        "trials": [r.to_json() for r in results],
    }
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    if args.out is not None:
        (args.out / "track.json").write_text(text + "\n")
    for r in results:
        grasp = "-" if r.t_grasp is None else f"{r.t_grasp:.1f} s"
        head = f"seed {r.seed:>4} {r.object:<12} {r.outcome.value:<20}"
        print(f"{head} closed at {grasp:>7}  {r.message}")
    print(
        f"success rate {totals['success_rate']:.2f} over {totals['trials']} trials; perception "
        f"{totals['perception_hz']:.1f} Hz simulated, latency {totals['latency_s']:.2f} s, "
        f"detection {totals['detect_ms'] or 0:.0f} ms wall per frame"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation track`` to the sub-command parsers."""
    p = sub.add_parser(
        "track",
        help="closed-loop grasping of a moving object (conveyor, handover)",
        description="Track the best grasp at the perception rate, servo to it, grasp, lift.",
    )
    add_scenario_args(p)
    p.add_argument(
        "--scenario", choices=list(SCENARIOS), default=None, help="named closed-loop scenario"
    )
    p.add_argument("--speed", type=float, default=None, help="belt / hand speed [m/s]")
    p.add_argument("--trials", type=int, default=1, help="seeded trials")
    p.add_argument("--seed", type=int, default=0, help="first trial seed")
    p.add_argument("--detector", default=None, help="registered detector (default antipodal)")
    p.add_argument("--perception-period", type=float, default=None, help="seconds per frame")
    p.add_argument(
        "--keep-object",
        action="store_true",
        help="carry the scenario's own object (default: cycle cuboid, soda_can, bottle, mug, "
        "cylinder by seed)",
    )
    p.add_argument(
        "--track-config", type=Path, default=None, help="TrackConfig YAML (the closed loop's)"
    )
    p.add_argument(
        "--track-config-text", default=None, help="inline TrackConfig YAML, over --track-config"
    )
    p.add_argument("--workers", type=int, default=1, help="trials at once")
    p.add_argument("--json", type=Path, default=None, help="write the report here")
    p.add_argument("--out", type=Path, default=None, help="track.json and replay.html here")
    p.add_argument("--no-replay", action="store_true", help="no replay.html")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=_cmd_track)
    return p
