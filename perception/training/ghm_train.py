"""Training the Grasp Heatmap Model (``perception.detectors.ngs.heatmap``): resumable, CPU by
default, deterministic for a seed on CPU.

``train_ghm(config, data_dir, out_dir)`` reads every view of a scene dataset once (inputs at
the GHM's resolution and the heatmap targets of the view's visible label grasp points), holds
out the last ``val_share`` of the scenes, and trains with AdamW and a cosine learning rate.
Augmentation per draw: Gaussian depth noise (sigma uniform in [0, ``max_depth_noise``]) on
valid pixels and a random horizontal flip (image and target together). After every epoch it
writes into ``out_dir``: ``last.safetensors`` + ``last.json`` (weights and the state to
resume), ``last_optimizer.safetensors``, ``metrics.json`` and ``loss.png``; at the end
``ghm.safetensors`` + ``ghm.json`` (the checkpoint and its card).

Validation metric ``peak_precision``: of the ``num_peaks`` best heatmap peaks per view
(``heatmap_peaks``), the share whose surface point has a label grasp point within
``LABEL_RADIUS`` x w_ref (a patch there has a grasp to learn from, the NGS targets' rule);
``fps_precision`` is the same share for farthest-point centres on the object pixels, the
no-heatmap alternative, for comparison.
"""

import dataclasses
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from perception.dataset import SceneDataset
from perception.detectors.checkpoints import jsonable, save_checkpoint
from perception.detectors.ngs.heatmap import (
    DEPTH_SCALE,
    GHMNet,
    GHMNetConfig,
    ghm_input,
    heatmap_loss,
    heatmap_peaks,
    heatmap_target,
)
from perception.detectors.ngs.targets import LABEL_RADIUS
from perception.errors import InvalidParameterError
from perception.grasps.gripper import GRIPPER_PRESETS
from perception.training.ngs_data import visible_label_pixels
from perception.training.optim_state import resolve_device, resume, save_epoch

DETECTOR = "ghm"


@dataclasses.dataclass
class GHMTrainConfig:
    """What a GHM training run does (module docstring).

    Attributes:
      net: the architecture.
      gripper: the preset whose opening sets w_ref for ``peak_precision``.
      epochs, batch_size: passes over the training views; views per step.
      lr, weight_decay, final_lr_share: AdamW with a cosine to ``lr * final_lr_share``.
      sigma_px: the targets' Gaussian [input pixels].
      max_depth_noise: largest sigma of the added depth noise [m].
      flip: random horizontal flips.
      val_share: share of the scenes (the last ones) kept for validation.
      scenes: use the dataset's first this many scenes (0 = all).
      num_peaks, min_distance_px: the validation peaks (as the detector takes them).
      seed, device, threads: as the NGS training.
    """

    net: GHMNetConfig = dataclasses.field(default_factory=GHMNetConfig)
    gripper: str = "robotiq_2f85"
    epochs: int = 12
    batch_size: int = 8
    lr: float = 3e-3
    weight_decay: float = 1e-2
    final_lr_share: float = 0.05
    sigma_px: float = 1.5
    max_depth_noise: float = 0.003
    flip: bool = True
    val_share: float = 0.1
    scenes: int = 0
    num_peaks: int = 48
    min_distance_px: float = 12.0
    seed: int = 0
    device: str = "cpu"
    threads: int = 0

    def __post_init__(self) -> None:
        if self.gripper not in GRIPPER_PRESETS:
            raise InvalidParameterError(
                f"GHMTrainConfig.gripper {self.gripper!r} is not a preset; valid: "
                f"{', '.join(GRIPPER_PRESETS)}"
            )
        for name, lo in (("epochs", 1), ("batch_size", 1), ("num_peaks", 1), ("scenes", 0)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                raise InvalidParameterError(
                    f"GHMTrainConfig.{name} must be an integer >= {lo}, got {v!r}"
                )
        for name in ("seed", "threads"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise InvalidParameterError(
                    f"GHMTrainConfig.{name} must be an integer >= 0, got {v!r}"
                )
        for name in ("lr", "sigma_px", "min_distance_px"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidParameterError(f"GHMTrainConfig.{name} must be positive, got {v!r}")
        for name in ("weight_decay", "final_lr_share"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise InvalidParameterError(f"GHMTrainConfig.{name} must be in [0, 1], got {v!r}")
        v = self.val_share
        if not (isinstance(v, (int, float)) and 0 < v < 1):
            raise InvalidParameterError(f"GHMTrainConfig.val_share must be in (0, 1), got {v!r}")
        v = self.max_depth_noise
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InvalidParameterError(
                f"GHMTrainConfig.max_depth_noise must be a length >= 0 [m], got {v!r}"
            )
        if self.device not in ("cpu", "cuda", "auto"):
            raise InvalidParameterError(
                f"GHMTrainConfig.device must be cpu, cuda or auto, got {self.device!r}"
            )


@dataclasses.dataclass
class GHMViews:
    """Views held in memory: inputs (V, 5, h, w), targets (V, 1, h, w), and per view the
    full-resolution point map (for validation) and its label grasp points (camera frame)."""

    inputs: torch.Tensor
    targets: torch.Tensor
    xyz: list[np.ndarray]
    label_points: list[np.ndarray]
    object_pixels: list[np.ndarray]


def load_views(
    data: SceneDataset,
    scenes: range,
    config: GHMTrainConfig,
    *,
    keep_geometry: bool,
    progress: bool = True,
) -> GHMViews:
    """Inputs and targets of every view of ``scenes``."""
    from tqdm import tqdm

    from perception.detectors.ngs.patches import xyz_map

    ds = config.net.downsample
    xs, ts, xyz, lab, obj = [], [], [], [], []
    items = [(i, v) for i in scenes for v in range(len(data.scene(i).views))]
    for i, v in tqdm(items, desc="views", disable=not progress, unit="view"):
        frame = data.frame(i, v)
        labels = data.labels_in_camera(i, v)
        px = visible_label_pixels(labels, frame.depth, frame.K)
        xs.append(ghm_input(frame, ds))
        ts.append(torch.from_numpy(heatmap_target(px, frame.depth.shape, ds, config.sigma_px)))
        if keep_geometry:
            xyz.append(xyz_map(frame.depth, frame.K).astype(np.float32))
            keep = labels.rotations[:, 2, 0] > 0 if len(labels) else np.zeros(0, bool)
            lab.append(labels.translations[keep])
            m = frame.labels >= 0 if frame.labels is not None else frame.valid_depth()
            obj.append(np.argwhere(m & frame.valid_depth()))
    if not xs:
        raise InvalidParameterError(f"no views in scenes {scenes.start}..{scenes.stop - 1}")
    return GHMViews(torch.stack(xs), torch.stack(ts)[:, None], xyz, lab, obj)


def _augment(x: torch.Tensor, t: torch.Tensor, cfg: GHMTrainConfig, g: torch.Generator):
    x, t = x.clone(), t.clone()
    b = x.shape[0]
    sigma = torch.rand(b, 1, 1, generator=g) * cfg.max_depth_noise / DEPTH_SCALE
    valid = x[:, 4] > 0.5
    x[:, 3] += torch.randn(x[:, 3].shape, generator=g) * sigma * valid
    if cfg.flip:
        f = torch.rand(b, generator=g) < 0.5
        x[f] = x[f].flip(-1)
        t[f] = t[f].flip(-1)
    return x, t


def peak_precision(
    net: GHMNet, views: GHMViews, cfg: GHMTrainConfig, w_ref: float, rng: np.random.Generator
) -> dict[str, float]:
    """The validation metric and its farthest-point baseline (module docstring)."""
    from perception.detectors.ngs.detector import farthest_points

    radius = LABEL_RADIUS * w_ref
    hits = total = fps_hits = fps_total = 0
    net.eval()
    with torch.no_grad():
        prob = torch.sigmoid(net(views.inputs)).numpy()[:, 0]
    net.train()
    for k in range(len(prob)):
        px, _ = heatmap_peaks(
            prob[k],
            cfg.net.downsample,
            cfg.num_peaks,
            min_distance_px=cfg.min_distance_px,
        )
        xyz = views.xyz[k]
        h, w = xyz.shape[:2]
        px = np.clip(px, 0, [h - 1, w - 1])
        tree = cKDTree(views.label_points[k]) if len(views.label_points[k]) else None
        for pts, is_fps in ((xyz[px[:, 0], px[:, 1]], False), (None, True)):
            if is_fps:
                obj = views.object_pixels[k]
                cand = xyz[obj[:, 0], obj[:, 1]] if len(obj) else np.zeros((0, 3))
                pts = cand[farthest_points(cand, cfg.num_peaks, rng)]
            pts = pts[pts[:, 2] > 0]
            n = len(pts)
            got = 0
            if tree is not None and n:
                got = int(np.sum([len(x) > 0 for x in tree.query_ball_point(pts, radius)]))
            if is_fps:
                fps_hits, fps_total = fps_hits + got, fps_total + n
            else:
                hits, total = hits + got, total + n
    return {
        "peak_precision": hits / total if total else 0.0,
        "peaks_per_view": total / max(len(prob), 1),
        "fps_precision": fps_hits / fps_total if fps_total else 0.0,
    }


def train_ghm(
    config: GHMTrainConfig,
    data_dir: str | Path,
    out_dir: str | Path,
    *,
    progress: bool = True,
    git_commit: str | None = None,
    log: Callable[[str], None] = print,
) -> Path:
    """Train (or resume) into ``out_dir``; returns the final checkpoint's path."""
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.device)
    if config.threads:
        torch.set_num_threads(config.threads)
    cfg_json = jsonable(config)
    w_ref = 2.0 * GRIPPER_PRESETS[config.gripper]().max_opening
    data = SceneDataset(str(data_dir))
    n = len(data)
    if config.scenes:
        if n < config.scenes:
            raise InvalidParameterError(
                f"{data_dir} holds {n} finished scenes, fewer than scenes = {config.scenes}"
            )
        n = config.scenes
    n_val = max(1, int(round(config.val_share * n)))
    if n - n_val < 1:
        raise InvalidParameterError(f"{data_dir}: {n} scenes leave none to train on")
    torch.manual_seed(config.seed)
    model = GHMNet(config.net).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    start_epoch, step, history = resume(out, DETECTOR, cfg_json, model, opt, log)
    if start_epoch < config.epochs:
        train = load_views(data, range(n - n_val), config, keep_geometry=False, progress=progress)
        val = load_views(data, range(n - n_val, n), config, keep_geometry=True, progress=progress)
    steps_per_epoch = (
        math.ceil(len(train.inputs) / config.batch_size) if start_epoch < config.epochs else 0
    )
    total = max(1, steps_per_epoch * config.epochs)

    def lr_at(s: int) -> float:
        c = 0.5 * (1 + math.cos(math.pi * min(s, total) / total))
        return config.lr * (config.final_lr_share + (1 - config.final_lr_share) * c)

    dataset_info = json.loads((Path(data_dir) / "dataset.json").read_text())
    base_card = {
        "detector": DETECTOR,
        "architecture": {"network": "GHMNet", **jsonable(config.net)},
        "training": cfg_json,
        "data": {
            "dir": str(data_dir),
            "format": dataset_info.get("format"),
            "format_version": dataset_info.get("format_version"),
            "seed": dataset_info.get("seed"),
            "num_scenes": dataset_info.get("num_scenes"),
            "train_scenes": n - n_val,
            "val_scenes": n_val,
        },
        "git_commit": git_commit,
        "torch": torch.__version__,
        "device": str(device),
    }
    for epoch in range(start_epoch, config.epochs):
        t0 = time.perf_counter()
        g = torch.Generator().manual_seed(config.seed * 1000 + epoch)
        order = torch.randperm(len(train.inputs), generator=g)
        model.train()
        sums, count = 0.0, 0
        bar = tqdm(
            total=steps_per_epoch,
            desc=f"ghm epoch {epoch + 1}/{config.epochs}",
            disable=not progress,
            unit="step",
        )
        for s in range(0, len(order), config.batch_size):
            idx = order[s : s + config.batch_size]
            x, t = _augment(train.inputs[idx], train.targets[idx], config, g)
            for group in opt.param_groups:
                group["lr"] = lr_at(step)
            loss = heatmap_loss(model(x.to(device)), t.to(device))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sums += float(loss.detach())
            count += 1
            step += 1
            bar.set_postfix(loss=f"{sums / count:.3f}")
            bar.update(1)
        bar.close()
        model.eval()
        with torch.no_grad():
            val_loss = float(heatmap_loss(model(val.inputs.to(device)), val.targets.to(device)))
        metrics = peak_precision(model.cpu(), val, config, w_ref, np.random.default_rng(epoch))
        model.to(device)
        row = {
            "epoch": epoch + 1,
            "train_loss": sums / max(count, 1),
            "val_loss": val_loss,
            **metrics,
            "lr": lr_at(step),
            "seconds": time.perf_counter() - t0,
        }
        history.append(row)
        log(
            f"ghm epoch {epoch + 1}: train {row['train_loss']:.3f}, val {val_loss:.3f}, peak "
            f"precision {metrics['peak_precision']:.3f} (fps {metrics['fps_precision']:.3f}), "
            f"{row['seconds']:.0f} s"
        )
        curves = {
            "train": [h["train_loss"] for h in history],
            "val": [h["val_loss"] for h in history],
        }
        save_epoch(out, DETECTOR, model, opt, base_card, epoch, step, history, curves,
                   "GHM loss")  # fmt: skip
    final = history[-1] if history else {}
    card = {
        **base_card,
        "metrics": {k: final.get(k) for k in ("val_loss", "peak_precision", "fps_precision")}
        | {"epochs": len(history)},
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    return save_checkpoint(out / "ghm.safetensors", model.state_dict(), card)
