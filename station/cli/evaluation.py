"""``pickstation eval grasps``: score a grasp file on a scene.

```
pickstation eval grasps (--grasps FILE.npy [--frame world|camera --camera-pose FILE]
                         | --detector NAME [--detector-config F --detector-config-text Y])
                        (--scenario-file F --scenario-name N --scenario-text YAML
                         | --dataset DIR --scene I)
                        [--json OUT] [--png OUT] [--no-sim] [--per-grasp] [--max-grasps M]
                        [--box-model spec|graspnet]
```
Grasps are graspnetAPI ``GraspGroup.save_npy`` arrays (N, 17). ``--camera-pose`` is a JSON
file with an ``X_WC`` 4x4 (the ``<camera>_camera.json`` that ``pickstation scene`` writes)
or a ``.npy`` 4x4; camera-frame grasps on a scenario default to the scenario camera's pose.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from station.errors import StationError
from station.output_paths import check_output_file

EXIT_BAD_INPUT = 2


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``eval grasps`` to a ``pickstation`` subparsers object; returns the ``eval`` parser."""
    ev = subparsers.add_parser("eval", help="evaluate grasps (success, coverage, AP, collisions)")
    targets = ev.add_subparsers(dest="eval_target", required=True)
    p = targets.add_parser(
        "grasps",
        help="score a graspnetAPI .npy grasp file on a scenario or dataset scene",
        description=(
            "Score graspnetAPI grasps on a settled scenario or a dataset scene: simulated "
            "success@k%, GPNet rule success and coverage@k%, graspnetAPI force-closure AP "
            "(AP0.4, AP0.8) and the collision rate (definitions: perception/evaluation/metrics.py)."
        ),
    )
    p.add_argument("--grasps", type=Path, default=None, help="graspnetAPI (N, 17) .npy file")
    p.add_argument(
        "--detector",
        default=None,
        help="run this registered detector on the scene's camera view instead of --grasps "
        "(e.g. antipodal)",
    )
    p.add_argument("--detector-config", type=Path, default=None, help="detector config YAML")
    p.add_argument(
        "--detector-config-text", default=None, help="inline detector config YAML overrides"
    )
    p.add_argument(
        "--frame",
        choices=["world", "camera"],
        default="world",
        help="frame of the grasp poses (default: world)",
    )
    p.add_argument(
        "--camera-pose",
        type=Path,
        default=None,
        help="camera pose for --frame camera: JSON with X_WC (4x4) or a 4x4 .npy",
    )
    p.add_argument("--scenario-file", type=Path, default=None, help="scenario YAML")
    p.add_argument("--scenario-name", default=None, help="named scenario (default: clutter)")
    p.add_argument("--scenario-text", default=None, help="inline YAML overrides")
    p.add_argument("--camera", default=None, help="scenario camera to render (default: first)")
    p.add_argument("--dataset", type=Path, default=None, help="scene dataset folder")
    p.add_argument("--scene", type=int, default=None, help="scene index in --dataset")
    p.add_argument("--json", type=Path, default=None, help="write the report JSON here")
    p.add_argument("--png", type=Path, default=None, help="write a picture of the grasps here")
    p.add_argument("--no-sim", action="store_true", help="skip the simulated trials")
    p.add_argument("--per-grasp", action="store_true", help="per-grasp outcomes in the JSON")
    p.add_argument("--max-grasps", type=int, default=None, help="keep the best M after NMS")
    p.add_argument(
        "--box-model",
        choices=["spec", "graspnet"],
        default="spec",
        help="gripper boxes of the labels and the collision metric: spec (the simulated "
        "gripper, swept over the trial's approach; default) or graspnet (graspnetAPI's "
        "evaluator boxes, for comparison with published numbers)",
    )
    p.set_defaults(func=cmd_eval_grasps)
    return ev


def _camera_pose(path: Path) -> np.ndarray:
    if not path.is_file():
        raise StationError(f"camera pose file {str(path)!r} does not exist")
    try:
        if path.suffix == ".npy":
            X = np.load(path, allow_pickle=False)
        else:
            data = json.loads(path.read_text())
            X = data["X_WC"] if isinstance(data, dict) else data
        X = np.asarray(X, dtype=np.float64)
    except (ValueError, KeyError, TypeError) as e:
        raise StationError(
            f"camera pose file {str(path)!r} must be JSON with 'X_WC': a 4x4 list, or a 4x4 "
            f".npy ({type(e).__name__}: {e})"
        ) from e
    if X.shape != (4, 4):
        raise StationError(f"camera pose in {str(path)!r} must be 4x4, got shape {X.shape}")
    return X


def cmd_eval_grasps(args: argparse.Namespace) -> int:
    """Run ``eval grasps``; print the summary; write JSON and PNG when asked."""
    from perception.grasps.grasp_set import GraspSet
    from station.evaluation import scenes as eg

    scenario_given = any(
        v is not None for v in (args.scenario_file, args.scenario_name, args.scenario_text)
    )
    if args.dataset is not None and scenario_given:
        raise StationError("give either --scenario-... or --dataset DIR --scene I, not both")
    if (args.dataset is None) != (args.scene is None):
        raise StationError("--dataset DIR and --scene I go together")
    if args.dataset is not None and args.png is not None:
        raise StationError("--png needs a rendered camera view; dataset scenes have none yet")
    if (args.grasps is None) == (args.detector is None):
        raise StationError("give either --grasps FILE.npy or --detector NAME (one of them)")
    if args.grasps is not None and not args.grasps.is_file():
        raise StationError(f"grasp file {str(args.grasps)!r} does not exist")
    if args.detector is not None:
        from perception.detectors import detector_entry

        detector_entry(args.detector)  # an unknown name: one line with the valid ones
        if args.dataset is not None:
            raise StationError("--detector needs a rendered camera view; dataset scenes have none")
        if args.frame != "world" or args.camera_pose is not None:
            raise StationError("--frame and --camera-pose describe --grasps, not --detector")
        if args.detector_config is not None and not args.detector_config.is_file():
            raise StationError(
                f"--detector-config file {str(args.detector_config)!r} does not exist"
            )
    if args.max_grasps is not None and args.max_grasps < 1:
        raise StationError(f"--max-grasps must be >= 1, got {args.max_grasps}")
    for flag, path in (("--json", args.json), ("--png", args.png)):
        if path is not None:
            check_output_file(path, flag)
    grasps = GraspSet.load_npy(args.grasps, args.frame) if args.grasps is not None else None
    X_WC = _camera_pose(args.camera_pose) if args.camera_pose is not None else None

    if args.dataset is not None:
        scene = eg.scene_from_dataset(
            eg.open_dataset(args.dataset), args.scene, box_model=args.box_model
        )
    else:
        from station.scenario import load_scenario

        scenario = load_scenario(args.scenario_file, args.scenario_name, args.scenario_text or "{}")
        base = args.scenario_file.parent if args.scenario_file else Path.cwd()
        want_view = (
            args.png is not None
            or args.detector is not None
            or (args.frame == "camera" and X_WC is None)
        )
        scene = eg.scene_from_scenario(
            scenario,
            base_dir=base,
            camera=args.camera,
            render=want_view,
            box_model=args.box_model,
        )
    source = str(args.grasps)
    if args.detector is not None:
        from station.detection import scenario_detector

        if scene.camera is None:
            raise StationError("--detector needs a camera; the scenario has none")
        detector = scenario_detector(
            scenario,
            args.detector,
            config_file=args.detector_config,
            config_text=args.detector_config_text,
        )
        grasps = detector.detect(scene.camera, rng=np.random.default_rng(scenario.random_seed))
        ms = detector.last_timings.as_ms()["total"]
        source = f"detector {args.detector} ({len(grasps)} grasps in {ms:.0f} ms)"
        args.frame = "camera"
    if args.frame == "camera" and X_WC is None:
        if scene.camera is None:
            raise StationError("--frame camera needs --camera-pose FILE (the scene has no camera)")
        X_WC = scene.camera.X_WC
    world = eg.grasps_in_world(grasps, X_WC)
    config = scene.eval_config(max_grasps=args.max_grasps)
    report = eg.evaluate_scene_grasps(world, scene, config, run_sim=not args.no_sim)
    print(
        f"{scene.source}; grasps from {source} (frame {args.frame}); {args.box_model} gripper boxes"
    )
    print(report.summary())
    if args.json is not None:
        data = report.to_json(include_per_grasp=args.per_grasp)
        data["scene"] = scene.source
        data["grasps_file"] = str(args.grasps) if args.grasps is not None else None
        data["detector"] = args.detector
        data["box_model"] = args.box_model
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(data, indent=2) + "\n")
        print(f"report: {args.json}")
    if args.png is not None:
        if scene.camera is None:
            raise StationError("--png needs a rendered camera view; this scene has no camera")
        from station.evaluation.picture import evaluation_picture
        from station.images import write_png

        write_png(args.png, evaluation_picture(scene.camera, report))
        print(f"picture: {args.png}")
    return 0
