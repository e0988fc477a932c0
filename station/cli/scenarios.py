"""``pickstation scenarios``: list the named scenarios in a scenario file."""

from __future__ import annotations

import argparse
from pathlib import Path

from station.errors import StationError


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from station.paths import scenarios_file
    from station.scenario import scenario_names

    path = args.scenario_file or scenarios_file()
    if not Path(path).is_file():
        raise StationError(f"scenario file {str(path)!r} does not exist")
    for name in scenario_names(path):
        print(name)
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation scenarios`` to the sub-command parsers."""
    scen = sub.add_parser("scenarios", help="list the named scenarios in a scenario file")
    scen.add_argument("--scenario-file", type=Path, default=None)
    scen.set_defaults(func=_cmd_scenarios)
    return scen
