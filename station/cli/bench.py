"""``pickstation bench TARGET``: the benchmarks (station/bench/), JSON on stdout and to a file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from station.cli.args import add_scenario_args, load_scenario_args
from station.errors import StationError
from station.output_paths import check_output_file

TARGETS = ("station", "planning", "data", "trials", "detect", "pick", "segment")


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.json is not None:
        check_output_file(args.json, "--json")  # before the benchmark runs
    if args.target == "station":
        from station.bench.station import bench_station

        result = bench_station(
            load_scenario_args(args), log=lambda m: print(m, file=sys.stderr), quick=args.quick
        )
    elif args.target == "data":
        from station.bench.data import bench_data

        result = bench_data(quick=args.quick, log=lambda m: print(m, file=sys.stderr))
    elif args.target == "trials":
        from station.bench.trials import benchmark_trials

        result = benchmark_trials(9 if args.quick else 90, log=lambda m: print(m, file=sys.stderr))
    elif args.target == "detect":
        from perception.detectors import detector_entry
        from station.bench.detect import bench_detect

        for name in args.detector or []:
            detector_entry(name)  # an unknown name: one line with the valid ones
        if args.card and args.no_trials:
            raise StationError("--card needs the simulated trials: drop --no-trials")
        for card in args.card or []:
            if not card.is_file():
                raise StationError(f"--card {str(card)!r} is not a checkpoint card (JSON file)")
        if args.detector_config_text is not None and len(args.detector or []) != 1:
            raise StationError("--detector-config-text needs exactly one --detector")
        result = bench_detect(
            load_scenario_args(args),
            args.detector,
            quick=args.quick,
            config_text=args.detector_config_text,
            trials=not args.no_trials,
            log=lambda m: print(m, file=sys.stderr),
        )
        for card in args.card or []:
            from station.bench.detect import write_card

            write_card(card, result)
            print(f"card: held-out figures written into {card}", file=sys.stderr)
    elif args.target == "pick":
        from perception.detectors import detector_entry
        from station.bench.pick import bench_pick

        for name in args.detector or []:
            detector_entry(name)
        if args.scenes is not None and args.scenes < 1:
            raise StationError(f"--scenes must be >= 1, got {args.scenes}")
        if args.workers < 1:
            raise StationError(f"--workers must be >= 1, got {args.workers}")
        result = bench_pick(
            load_scenario_args(args),
            args.detector,
            scenes=args.scenes,
            quick=args.quick,
            workers=args.workers,
            log=lambda m: print(m, file=sys.stderr),
        )
    elif args.target == "segment":
        from station.bench.segment import bench_segment

        if args.scenes is not None and args.scenes < 1:
            raise StationError(f"--scenes must be >= 1, got {args.scenes}")
        result = bench_segment(
            load_scenario_args(args),
            scenes=args.scenes,
            quick=args.quick,
            log=lambda m: print(m, file=sys.stderr),
        )
    elif args.target == "planning":
        from station.bench.planning import bench_planning

        scenes, per_scene = (1, 10) if args.quick else (5, 40)
        result = bench_planning(scenes, per_scene, log=lambda m: print(m, file=sys.stderr))
    else:  # argparse restricts the choices
        raise StationError(f"unknown benchmark {args.target!r}; valid: {', '.join(TARGETS)}")
    text = json.dumps(result, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation bench`` to the sub-command parsers."""
    bench = sub.add_parser("bench", help="benchmarks with JSON output")
    bench.add_argument(
        "target",
        choices=list(TARGETS),
        help="what to measure (trials: grasp trials only, also part of data)",
    )
    add_scenario_args(bench)
    bench.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    bench.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    bench.add_argument(
        "--detector",
        action="append",
        default=None,
        help="detect, pick: a registered detector to measure (repeatable; default: all for "
        "detect, ngs and antipodal for pick)",
    )
    bench.add_argument(
        "--card",
        type=Path,
        action="append",
        default=None,
        help="detect: write the held-out figures into this checkpoint card (its .json; "
        "repeatable, one per detector measured)",
    )
    bench.add_argument(
        "--no-trials",
        action="store_true",
        help="detect: no simulated trials (rule success, coverage, AP, collisions only)",
    )
    bench.add_argument(
        "--detector-config-text",
        default=None,
        help="detect: YAML over the defaults of the one --detector (e.g. '{checkpoint: FILE}')",
    )
    bench.add_argument(
        "--scenes", type=int, default=None, help="pick: scenes (default 10); segment: (16)"
    )
    bench.add_argument("--workers", type=int, default=1, help="pick: episodes at once")
    bench.set_defaults(func=_cmd_bench)
    return bench
