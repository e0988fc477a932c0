"""What every ``pickstation`` command shares: the one-line-error parser, the scenario
arguments and how they load."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from station.scenario import Scenario

#: Exit code of every bad input (argparse uses it too).
EXIT_BAD_INPUT = 2


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), as for every other bad input."""

    def error(self, message: str) -> None:
        sys.stderr.write(f"pickstation: error: {message} (see '{self.prog} --help')\n")
        sys.exit(EXIT_BAD_INPUT)


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The three scenario layers: a file, a named scenario in it, inline YAML overrides."""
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


def meshcat_port(text: str) -> int:
    """argparse type of ``--meshcat-port``: 0 (any free port) or 1024..65535."""
    from station.errors import StationError
    from station.replay import check_meshcat_port

    try:
        return check_meshcat_port(int(text))
    except (ValueError, StationError):
        raise argparse.ArgumentTypeError(
            f"must be 0 (any free port) or 1024..65535, got {text!r}"
        ) from None


def load_scenario_args(args: argparse.Namespace) -> Scenario:
    """The scenario named by ``--scenario-file``, ``--scenario-name`` and ``--scenario-text``."""
    from station.scenario import load_scenario

    return load_scenario(args.scenario_file, args.scenario_name, args.scenario_text)
