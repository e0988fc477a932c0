"""``pickstation detect``: settle a scenario, capture a camera, detect grasps, save them.

```
pickstation detect [--scenario-file F --scenario-name N --scenario-text YAML]
                   [--detector NAME] [--config FILE] [--config-text YAML]
                   [--camera NAME] [--out DIR] [--no-html]
```
Writes ``grasps.npy`` (graspnetAPI rows, camera frame), ``camera.json`` (K, X_WC),
``detection.png``, ``grasps.html`` and ``detection.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from station.cli.args import add_scenario_args, load_scenario_args


def _cmd_detect(args: argparse.Namespace) -> int:
    from perception.detectors import detector_entry
    from station.detection import check_detect_out, run_detect, scenario_detector

    check_detect_out(args.out, "--out")  # before anything is loaded or built
    detector_entry(args.detector)  # an unknown name: one line listing the valid ones
    if args.config is not None and not args.config.is_file():
        from perception.errors import InvalidParameterError

        raise InvalidParameterError(f"--config file {str(args.config)!r} does not exist")
    scenario = load_scenario_args(args)
    detector = scenario_detector(
        scenario, args.detector, config_file=args.config, config_text=args.config_text
    )
    base = args.scenario_file.parent if args.scenario_file else Path.cwd()
    result = run_detect(
        scenario, args.out, detector, camera=args.camera, base_dir=base, html=not args.no_html
    )
    print(result.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation detect`` to the sub-command parsers."""
    from perception.detectors import detector_names

    p = sub.add_parser(
        "detect",
        help="settle a scenario, capture a camera and detect grasps",
        description=(
            "Settle the scenario's clutter, capture one camera and run a grasp detector; "
            "writes grasps.npy (graspnetAPI, camera frame), camera.json, detection.png, "
            "grasps.html and detection.json."
        ),
    )
    add_scenario_args(p)
    p.add_argument(
        "--detector",
        default="antipodal",
        help=f"registered detector (default: antipodal; valid: {', '.join(detector_names())})",
    )
    p.add_argument("--config", type=Path, default=None, help="detector config YAML file")
    p.add_argument("--config-text", default=None, help="inline detector config YAML overrides")
    p.add_argument("--camera", default=None, help="scenario camera (default: the first)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/detect"),
        help="output folder (default: out/detect): new, empty or a previous detect output",
    )
    p.add_argument("--no-html", action="store_true", help="skip the Meshcat HTML view")
    p.set_defaults(func=_cmd_detect)
    return p
