"""``pickstation datagen``: generate (or resume) a scene dataset from a YAML config.

``register(subparsers)`` adds the sub-command to the ``pickstation`` parser. Bad input raises
the station's error types, which the CLI prints as one line with exit code 2; failed scenes give
exit code 1 after the summary.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_FAILED_TASKS = 1


def _cmd_datagen(args: argparse.Namespace) -> int:
    from station.datagen import generate_dataset, load_datagen_config
    from station.errors import ScenarioError
    from station.output_paths import check_output_dir
    from station.runner import BACKENDS, BatchError

    if args.backend not in BACKENDS:
        raise BatchError(f"--backend {args.backend!r} is not known; valid: {', '.join(BACKENDS)}")
    if args.workers is not None and args.workers < 1:
        raise BatchError(f"--workers must be >= 1, got {args.workers}")
    check_output_dir(args.out, "--out")  # before any scene is simulated
    config = load_datagen_config(args.config, args.config_text)
    if args.scenes is not None:
        if args.scenes < 0:
            raise ScenarioError(f"--scenes must be >= 0, got {args.scenes}")
        config.num_scenes = args.scenes
    if config.scenario_file and not Path(config.scenario_file).is_absolute():
        # Relative scenario files are looked up next to the config file.
        config.scenario_file = str((Path(args.config).parent / config.scenario_file).resolve())
    summary = generate_dataset(
        config,
        args.out,
        backend=args.backend,
        workers=args.workers,
        progress=not args.quiet,
    )
    print(summary.text())
    for _, _, tb in summary.failed[:1]:
        sys.stderr.write(f"first failure's traceback:\n{tb}")
    return EXIT_FAILED_TASKS if summary.failed else 0


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``datagen`` to an ``add_subparsers()`` action; returns its parser."""
    p = subparsers.add_parser(
        "datagen",
        help="generate a scene dataset: clutter, rendered views, filtered grasp labels",
    )
    p.add_argument("--config", type=Path, required=True, help="datagen config YAML")
    p.add_argument(
        "--config-text", default=None, help="inline YAML overrides, e.g. '{num_scenes: 4}'"
    )
    p.add_argument("--out", type=Path, required=True, help="dataset folder (resumed if it exists)")
    p.add_argument("--backend", default="local", help="batch backend: local (default) or ray")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    p.add_argument("--scenes", type=int, default=None, help="number of scenes (overrides config)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_datagen)
    return p
