"""The ``pickstation`` command line. Arguments are parsed in :func:`main` only."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from perception.errors import PerceptionError
from station.errors import StationError

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), as for every other bad input."""

    def error(self, message: str) -> None:  # noqa: D401
        sys.stderr.write(f"pickstation: error: {message} (see '{self.prog} --help')\n")
        sys.exit(EXIT_BAD_INPUT)


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario-file",
        type=Path,
        default=None,
        help="scenario YAML (default: the shipped scenarios)",
    )
    p.add_argument(
        "--scenario-name", default=None, help="named scenario in the file (default: clutter)"
    )
    p.add_argument(
        "--scenario-text", default="{}", help="inline YAML overrides, e.g. '{random_seed: 3}'"
    )


def _load(args: argparse.Namespace):  # noqa: ANN202
    from station.scenario import load_scenario

    return load_scenario(args.scenario_file, args.scenario_name, args.scenario_text)


def _cmd_scene(args: argparse.Namespace) -> int:
    from station.scene_job import run_scene

    scenario = _load(args)
    base = args.scenario_file.parent if args.scenario_file else Path.cwd()
    result = run_scene(
        scenario,
        args.out,
        replay=not args.no_replay,
        meshcat_port=args.meshcat_port,
        show_progress=not args.quiet,
        base_dir=base,
    )
    print(result.summary())
    if args.meshcat_port is not None and sys.stdin.isatty():
        input("Meshcat is live; press Enter to quit. ")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from station.paths import scenarios_file
    from station.scenario import scenario_names

    path = args.scenario_file or scenarios_file()
    if not Path(path).is_file():
        raise StationError(f"scenario file {str(path)!r} does not exist")
    for name in scenario_names(path):
        print(name)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "station":
        from station.bench_station import bench_station

        result = bench_station(
            _load(args), log=lambda m: print(m, file=sys.stderr), quick=args.quick
        )
    elif args.target == "data":
        from station.bench_data import bench_data

        result = bench_data(quick=args.quick, log=lambda m: print(m, file=sys.stderr))
    elif args.target == "trials":
        from station.grasp_trial_bench import benchmark_trials

        result = benchmark_trials(9 if args.quick else 90, log=lambda m: print(m, file=sys.stderr))
    elif args.target == "planning":
        from station.bench_planning import bench_planning

        scenes, per_scene = (1, 10) if args.quick else (5, 40)
        result = bench_planning(scenes, per_scene, log=lambda m: print(m, file=sys.stderr))
    else:  # argparse restricts the choices
        raise StationError(
            f"unknown benchmark {args.target!r}; valid: station, planning, data, trials"
        )
    text = json.dumps(result, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pickstation", description="A simulated UR5e pick cell in Drake.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    scene = sub.add_parser(
        "scene", help="settle a clutter scene; write camera PNGs and an HTML replay"
    )
    _add_scenario_args(scene)
    scene.add_argument(
        "--out", type=Path, default=Path("out/scene"), help="output folder (default: out/scene)"
    )
    scene.add_argument("--no-replay", action="store_true", help="skip the HTML replay")
    scene.add_argument(
        "--meshcat-port", type=int, default=None, help="serve live Meshcat on this port"
    )
    scene.add_argument("--quiet", action="store_true", help="no progress bar")
    scene.set_defaults(func=_cmd_scene)

    scen = sub.add_parser("scenarios", help="list the named scenarios in a scenario file")
    scen.add_argument("--scenario-file", type=Path, default=None)
    scen.set_defaults(func=_cmd_scenarios)

    bench = sub.add_parser("bench", help="benchmarks with JSON output")
    bench.add_argument(
        "target",
        choices=["station", "planning", "data", "trials"],
        help="what to measure (trials: grasp trials only, also part of data)",
    )
    _add_scenario_args(bench)
    bench.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    bench.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    bench.set_defaults(func=_cmd_bench)

    from station.cli_datagen import register as register_datagen
    from station.cli_eval import register as register_eval

    register_datagen(sub)
    register_eval(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pickstation`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (StationError, PerceptionError) as e:
        sys.stderr.write(f"pickstation: error: {e}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("pickstation: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
