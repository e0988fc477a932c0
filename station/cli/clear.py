"""``pickstation clear``: clutter clearance with the pick pipeline.

```
pickstation clear [--scenario-...] [--detector NAME | --grasps PATH [--grasps-frame F]]
                  [--detector-config-text YAML] [--pipeline-config-text YAML]
                  [--scenes N] [--seed S] [--max-attempts K]
                  [--workers N] [--backend local|ray] [--json PATH] [--out DIR]
                  [--no-replay] [--quiet]
```
Runs ``--scenes`` episodes on the scenario with seeds ``--seed``, ``--seed + 1``, ...
(``--workers`` processes through the batch runner: the same episodes for the same seeds);
prints a summary table; ``--json`` gets per scene and per attempt the outcome, reason,
chosen grasp and timings, and the totals; ``--out`` (default ``out/clear``) gets
``clear.json``, ``outcomes.png``
(every attempt's outcome per scene and the median stage times) and the first scene's
``replay.html`` (a Meshcat animation of the episode). Without ``--detector`` or
``--grasps`` the detector is ``DEFAULT_DETECTOR``, the best shipped one in ``pickstation
bench pick`` (README, Benchmarks). ``--pipeline-config-text`` is YAML over the
:class:`~station.pipeline.PipelineConfig` defaults (``--detector``,
``--detector-config-text`` and ``--max-attempts`` over it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from station.cli.args import add_scenario_args, load_scenario_args

#: The best shipped detector in ``bench pick`` (code of 9f267f1: ngs 0.84 attempt success and
#: 0.6 completion, antipodal 0.69 and 0.5, on the same ten scenes).
DEFAULT_DETECTOR = "ngs"


def summary_table(episodes, totals: dict) -> str:
    """The run as a small text table: one row per scene, then the totals."""
    rows = [f"{'seed':>6} {'objects':>7} {'in bin':>6} {'attempts':>8} {'cleared':>7}  ended"]
    for e in episodes:
        rows.append(
            f"{e.seed:>6} {e.objects:>7} {len(e.in_bin):>6} {len(e.attempts):>8} "
            f"{'yes' if e.cleared else 'no':>7}  {e.ended}"
        )
    rate = totals["attempt_success_rate"]
    rows.append(
        f"attempt success {rate if rate is None else f'{rate:.2f}'}, completion "
        f"{totals['completion_rate']:.2f} over {totals['scenes']} scenes, "
        f"{totals['attempts']} attempts; failures: "
        + (", ".join(f"{k} {v}" for k, v in totals["failures"].items()) or "none")
    )
    return "\n".join(rows)


def _cmd_clear(args: argparse.Namespace) -> int:
    from station.errors import StationError
    from station.output_paths import check_output_dir, check_output_file
    from station.pipeline import FileSource, PipelineConfig, run_episodes, summarize

    if args.json is not None:
        check_output_file(args.json, "--json")
    if args.out is not None:
        check_output_dir(
            args.out,
            "--out",
            replaceable=lambda p: (Path(p) / "clear.json").is_file(),
            what="a previous clear output (with clear.json)",
        )
    if args.scenes < 1:
        raise StationError(f"--scenes must be >= 1, got {args.scenes}")
    if args.seed is not None and args.seed < 0:
        raise StationError(f"--seed must be >= 0, got {args.seed}")
    if args.grasps is not None and args.detector is not None:
        raise StationError("give either --detector NAME or --grasps PATH, not both")
    if args.workers is not None and args.workers < 1:
        raise StationError(f"--workers must be >= 1, got {args.workers}")
    if args.grasps is not None:
        FileSource(args.grasps, args.grasps_frame)  # a missing or non-.npy path: one line
    if args.detector is not None:
        from perception.detectors import detector_entry

        detector_entry(args.detector)  # an unknown name: one line with the valid ones
    from perception.config_io import rebuilt
    from station.config_io import load_typed

    config = PipelineConfig(detector=DEFAULT_DETECTOR)
    if args.pipeline_config_text:
        config = load_typed(
            PipelineConfig, "pipeline config", data=args.pipeline_config_text, defaults=config
        )
    over = {}
    if args.max_attempts is not None:
        over["max_attempts"] = args.max_attempts
    if args.detector is not None:
        over["detector"] = args.detector
    if args.detector_config_text is not None:
        over["detector_config"] = args.detector_config_text
    config = rebuilt(dataclasses.replace(config, **over))  # every field's checks
    base = load_scenario_args(args)
    first = base.random_seed if args.seed is None else args.seed
    seeds = list(range(first, first + args.scenes))
    replay = None
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        if not args.no_replay:
            replay = args.out / "replay.html"
    if not args.quiet:
        print(
            f"clearing {args.scenes} scene(s), seeds {seeds[0]}..{seeds[-1]}, detector "
            f"{'grasp files' if args.grasps else config.detector}",
            file=sys.stderr,
        )
    episodes = run_episodes(
        base,
        config,
        seeds,
        grasps=(args.grasps, args.grasps_frame) if args.grasps is not None else None,
        replay_first=replay,
        workers=args.workers or 1,
        backend=args.backend,
        progress=not args.quiet,
    )
    totals = summarize(episodes)
    report = {"totals": totals, "scenes": [e.to_json() for e in episodes]}
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "clear.json").write_text(text + "\n")
        from station.images import write_png
        from station.pipeline.picture import outcomes_picture

        write_png(args.out / "outcomes.png", outcomes_picture(episodes))
    print(summary_table(episodes, totals))
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation clear`` to the sub-command parsers."""
    p = sub.add_parser(
        "clear",
        help="clear a cluttered table into the bin with the pick pipeline",
        description="Clutter clearance: capture, detect, select, plan, pick, drop in the bin.",
    )
    add_scenario_args(p)
    p.add_argument(
        "--detector", default=None, help=f"registered detector (default: {DEFAULT_DETECTOR})"
    )
    p.add_argument("--detector-config-text", default=None, help="YAML over its defaults")
    p.add_argument(
        "--pipeline-config-text",
        default=None,
        help="YAML over the PipelineConfig defaults, e.g. '{lift_factor: 0.5}'",
    )
    p.add_argument(
        "--grasps",
        type=Path,
        default=None,
        help="graspnetAPI .npy for every attempt, or a folder of attempt_000.npy, ...",
    )
    p.add_argument(
        "--grasps-frame", default="camera", choices=["camera", "world"], help="their frame"
    )
    p.add_argument("--scenes", type=int, default=1, help="episodes (seeds seed, seed + 1, ...)")
    p.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's)")
    p.add_argument("--max-attempts", type=int, default=None, help="attempts per scene (default 15)")
    p.add_argument(
        "--workers", type=int, default=None, help="episodes at once, one process each (default 1)"
    )
    p.add_argument("--backend", default="local", choices=["local", "ray"], help="batch backend")
    p.add_argument("--json", type=Path, default=None, help="write the report here")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/clear"),
        help="clear.json, outcomes.png, replay.html here (default out/clear)",
    )
    p.add_argument("--no-replay", action="store_true", help="no replay.html")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_clear)
    return p
