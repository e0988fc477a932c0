"""``pickstation train ngs|ghm|gpnet``: train the NGS detector's network, its grasp heatmap
model, or GPNet, on engine scenes.

```
pickstation train ngs --data DIR --out DIR [--config FILE] [--config-text YAML] [--quiet]
pickstation train ghm --data DIR --out DIR [--config FILE] [--config-text YAML] [--quiet]
pickstation train gpnet --data DIR --out DIR [--config FILE] [--config-text YAML] [--quiet]
```
``--data`` is a ``pickstation datagen`` output; ``--out`` receives the checkpoint
(``ngs.safetensors`` + ``ngs.json``, or ``ghm.*``, ``gpnet.*``), ``metrics.json``,
``loss.png`` and the resume state. A rerun with the same ``--out`` and config resumes after
the last finished epoch.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path


def _git_commit() -> str | None:
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() or None if proc.returncode == 0 else None


def _cmd_train(args: argparse.Namespace) -> int:
    from perception.config_io import load_typed, rebuilt
    from perception.errors import InvalidParameterError
    from perception.training.ghm_train import GHMTrainConfig, train_ghm
    from perception.training.gpnet_train import GPNetTrainConfig, train_gpnet
    from perception.training.ngs_train import NGSTrainConfig, train_ngs
    from station.output_paths import check_output_dir

    kind, train = {
        "ngs": (NGSTrainConfig, train_ngs),
        "ghm": (GHMTrainConfig, train_ghm),
        "gpnet": (GPNetTrainConfig, train_gpnet),
    }[args.train_target]

    if not (args.data / "dataset.json").is_file():
        raise InvalidParameterError(
            f"--data {str(args.data)!r} is not a datagen output (no dataset.json)"
        )
    check_output_dir(
        args.out,
        "--out",
        replaceable=lambda p: (Path(p) / "last.json").is_file(),
        what="a previous training output (with last.json), which is resumed",
    )
    what = f"{args.train_target} training config"
    config = kind()
    if args.config is not None:
        config = load_typed(kind, what, filename=args.config, defaults=config)
    if args.config_text:
        config = load_typed(kind, what, data=args.config_text, defaults=config)
    config = rebuilt(config)
    path = train(config, args.data, args.out, progress=not args.quiet, git_commit=_git_commit())
    print(
        f"checkpoint: {path} (card {path.with_suffix('.json').name}); metrics: "
        f"{args.out / 'metrics.json'}; curve: {args.out / 'loss.png'}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``pickstation train`` to the sub-command parsers."""
    p = sub.add_parser("train", help="train a learned detector on engine scenes")
    targets = p.add_subparsers(dest="train_target", required=True)
    for name, what, description in (
        (
            "ngs",
            "the region-aware Normalized Grasp Space network (RNGNet)",
            "Train the ngs network on a datagen output; resumable; CPU by default.",
        ),
        (
            "ghm",
            "the ngs detector's grasp heatmap model (patch centres)",
            "Train the grasp heatmap model on a datagen output; resumable; CPU by default.",
        ),
        (
            "gpnet",
            "the Grasp Proposal Network (per-object grid-anchor proposals)",
            "Train GPNet on a datagen output with simulated outcomes (docs/datagen_gpnet.yaml); "
            "resumable; CPU by default.",
        ),
    ):
        t = targets.add_parser(name, help=what, description=description)
        t.add_argument("--data", type=Path, required=True, help="a pickstation datagen output")
        t.add_argument("--out", type=Path, required=True, help="checkpoint and metrics folder")
        t.add_argument("--config", type=Path, default=None, help="training config YAML")
        t.add_argument("--config-text", default=None, help="inline YAML overrides")
        t.add_argument("--quiet", action="store_true", help="no progress bars")
        t.set_defaults(func=_cmd_train)
    return p
