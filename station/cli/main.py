"""The ``pickstation`` command line: one module per command in this package, wired here.
Arguments are parsed in :func:`main` only."""

from __future__ import annotations

import argparse
import sys

from perception.errors import PerceptionError
from station.cli import (
    bench,
    clear,
    datagen,
    detect,
    evaluation,
    scenarios,
    scene,
    track,
    train,
)
from station.cli.args import EXIT_BAD_INPUT, OneLineErrorParser
from station.errors import StationError


def build_parser() -> argparse.ArgumentParser:
    """The ``pickstation`` parser with every sub-command."""
    parser = OneLineErrorParser(
        prog="pickstation", description="A simulated UR5e pick cell in Drake."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineErrorParser)
    for command in (scene, scenarios, detect, clear, track, bench, datagen, evaluation, train):
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pickstation`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (StationError, PerceptionError) as e:
        sys.stderr.write(f"pickstation: error: {' '.join(str(e).split())}\n")
        return EXIT_BAD_INPUT
    except OSError as e:  # a file that could not be written or read (disk full, permissions)
        where = f": {e.filename}" if e.filename else ""
        sys.stderr.write(f"pickstation: error: {e.strerror or e}{where}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("pickstation: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
