"""``pickstation scene``: settle a clutter scene, write camera images and an HTML replay."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from station.cli.args import add_scenario_args, load_scenario_args, meshcat_port


def _cmd_scene(args: argparse.Namespace) -> int:
    from station.scene_job import check_scene_out, run_scene

    check_scene_out(args.out, "--out")  # before anything is loaded or built
    scenario = load_scenario_args(args)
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


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation scene`` to the sub-command parsers."""
    scene = sub.add_parser(
        "scene", help="settle a clutter scene; write camera PNGs and an HTML replay"
    )
    add_scenario_args(scene)
    scene.add_argument(
        "--out",
        type=Path,
        default=Path("out/scene"),
        help="output folder (default: out/scene): new, empty or a previous scene output, "
        "which is replaced as a whole once the new files are written",
    )
    scene.add_argument("--no-replay", action="store_true", help="skip the HTML replay")
    scene.add_argument(
        "--meshcat-port",
        type=meshcat_port,
        default=None,
        help="serve live Meshcat on this port (0: any free port, or 1024..65535)",
    )
    scene.add_argument("--quiet", action="store_true", help="no progress bar")
    scene.set_defaults(func=_cmd_scene)
    return scene
