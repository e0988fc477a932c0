"""Training the NGS network: resumable, CPU by default, deterministic for a seed on CPU.

``train_ngs(config, data_dir, out_dir)`` runs ``config.epochs`` epochs over the views of a
scene dataset (``NGSViewDataset``; the last ``data.val_share`` of the scenes validate) with
AdamW and a cosine learning rate, Anchor Shifting during the first ``shift_epochs`` epochs.
After every epoch it writes into ``out_dir``:

* ``last.safetensors`` + ``last.json`` (weights with anchors, and the state to resume:
  epoch, step, history) and ``last_optimizer.safetensors`` (AdamW's moments);
* ``metrics.json``: per epoch the training and validation loss terms, the validation theta
  accuracy (the best theta bin is a positive one) and anchor precision (the best anchor is a
  positive one), on patches with labels;
* ``loss.png``: the training and validation loss curves;

and at the end ``ngs.safetensors`` + ``ngs.json`` (the checkpoint and its card). A rerun with
the same ``out_dir`` resumes after the last finished epoch; another config there is refused.
"""

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from perception.detectors.checkpoints import jsonable, save_checkpoint
from perception.detectors.ngs.network import NGSNet, NGSNetConfig
from perception.detectors.ngs.rotations import shift_anchors
from perception.detectors.ngs.targets import ngs_loss
from perception.errors import InvalidParameterError
from perception.grasps.gripper import GRIPPER_PRESETS
from perception.training.ngs_data import NGSDataConfig, NGSViewDataset, collate
from perception.training.optim_state import (
    cosine_lr,
    dataset_card,
    resolve_device,
    resume,
    save_epoch,
)

DETECTOR = "ngs"


@dataclasses.dataclass
class NGSTrainConfig:
    """What a training run does (module docstring).

    Attributes:
      net: the architecture. data: the patch dataset.
      gripper: the preset whose opening sets w_ref (``robotiq_2f85``, ``robotiq_2f140``).
      epochs: passes over the training views.
      views_per_batch: views per step (each ``data.patches_per_view`` patches).
      lr, weight_decay: AdamW; the learning rate follows a cosine to ``lr * final_lr_share``.
      final_lr_share: the cosine's end.
      shift_epochs: epochs of Anchor Shifting (0 = keep the initial anchors).
      grad_clip: gradient norm clip.
      seed: seeds the weights, the order and every draw of the data.
      device: ``cpu``, ``cuda`` or ``auto`` (CUDA when present).
      threads: torch CPU threads (0 = torch's default).
      loader_workers: data-loading processes (0 = in the training process).
      max_steps_per_epoch: 0 = every view; else at most this many steps per epoch.
    """

    net: NGSNetConfig = dataclasses.field(default_factory=NGSNetConfig)
    data: NGSDataConfig = dataclasses.field(default_factory=NGSDataConfig)
    gripper: str = "robotiq_2f85"
    epochs: int = 6
    views_per_batch: int = 4
    lr: float = 2e-3
    weight_decay: float = 1e-2
    final_lr_share: float = 0.05
    shift_epochs: int = 2
    grad_clip: float = 5.0
    seed: int = 0
    device: str = "cpu"
    threads: int = 0
    loader_workers: int = 1
    max_steps_per_epoch: int = 0

    def __post_init__(self) -> None:
        if self.gripper not in GRIPPER_PRESETS:
            raise InvalidParameterError(
                f"NGSTrainConfig.gripper {self.gripper!r} is not a preset; valid: "
                f"{', '.join(GRIPPER_PRESETS)}"
            )
        for name in ("epochs", "views_per_batch"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"NGSTrainConfig.{name} must be an integer >= 1, got {v!r}"
                )
        for name in ("shift_epochs", "threads", "loader_workers", "max_steps_per_epoch", "seed"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise InvalidParameterError(
                    f"NGSTrainConfig.{name} must be an integer >= 0, got {v!r}"
                )
        for name in ("lr", "grad_clip"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidParameterError(f"NGSTrainConfig.{name} must be positive, got {v!r}")
        for name in ("weight_decay", "final_lr_share"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise InvalidParameterError(f"NGSTrainConfig.{name} must be in [0, 1], got {v!r}")
        if self.device not in ("cpu", "cuda", "auto"):
            raise InvalidParameterError(
                f"NGSTrainConfig.device must be cpu, cuda or auto, got {self.device!r}"
            )


def _validate(model: NGSNet, data: NGSViewDataset, device: torch.device, bs: int) -> dict:
    model.eval()
    sums: dict[str, float] = {}
    hits_theta = hits_anchor = labelled = batches = 0
    with torch.no_grad():
        for start in range(0, len(data), bs):
            b = collate([data[k] for k in range(start, min(len(data), start + bs))])
            tg = _to(b.targets, device)
            out = model(b.patches.to(device), theta_bin=tg.theta_bin)
            for k, v in ngs_loss(out, tg).items():
                sums[k] = sums.get(k, 0.0) + float(v)
            has = tg.has_label
            if has.any():
                best_t = out.theta_logits[has].argmax(1)
                hits_theta += int(tg.theta_pos[has].gather(1, best_t[:, None]).sum())
                best_a = out.anchor_logits[has].argmax(1)
                hits_anchor += int(tg.anchor_pos[has].gather(1, best_a[:, None]).sum())
                labelled += int(has.sum())
            batches += 1
    model.train()
    out = {k: v / max(batches, 1) for k, v in sums.items()}
    out["theta_accuracy"] = hits_theta / labelled if labelled else None
    out["anchor_precision"] = hits_anchor / labelled if labelled else None
    out["labelled_patches"] = labelled
    return out


def _to(tg, device):
    return dataclasses.replace(
        tg, **{f.name: getattr(tg, f.name).to(device) for f in dataclasses.fields(tg)}
    )


def train_ngs(
    config: NGSTrainConfig,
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
    spec = GRIPPER_PRESETS[config.gripper]()
    torch.manual_seed(config.seed)
    model = NGSNet(config.net).to(device)
    train = NGSViewDataset(
        str(data_dir), config.data, split="train", gripper=spec, seed=config.seed
    )
    val = NGSViewDataset(
        str(data_dir), config.data, split="val", gripper=spec, seed=config.seed + 1
    )
    steps_per_epoch = math.ceil(len(train) / config.views_per_batch)
    if config.max_steps_per_epoch:
        steps_per_epoch = min(steps_per_epoch, config.max_steps_per_epoch)
    total = steps_per_epoch * config.epochs
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)

    lr_at = cosine_lr(config.lr, config.final_lr_share, total)

    start_epoch, step, history = resume(out, DETECTOR, cfg_json, model, opt, log)
    base_card = {
        "detector": DETECTOR,
        "architecture": {"network": "NGSNet", **jsonable(config.net)},
        "training": cfg_json,
        "data": dataset_card(data_dir, train_views=len(train), val_views=len(val)),
        "gripper": config.gripper,
        "w_ref": config.data.w_ref_factor * spec.max_opening,
        "git_commit": git_commit,
        "torch": torch.__version__,
        "device": str(device),
    }
    for epoch in range(start_epoch, config.epochs):
        t0 = time.perf_counter()
        torch.manual_seed(config.seed * 1000 + epoch + 1)  # dropout: the same on a resume
        g_np = model.gamma_anchors.cpu().numpy()
        b_np = model.beta_anchors.cpu().numpy()
        train.set_epoch(epoch, g_np, b_np)
        gen = torch.Generator().manual_seed(config.seed * 1000 + epoch)
        loader = torch.utils.data.DataLoader(
            train,
            batch_size=config.views_per_batch,
            shuffle=True,
            generator=gen,
            collate_fn=collate,
            num_workers=config.loader_workers,
        )
        sums: dict[str, float] = {}
        seen_g, seen_b = [], []
        n = 0
        bar = tqdm(
            total=steps_per_epoch,
            desc=f"epoch {epoch + 1}/{config.epochs}",
            disable=not progress,
            unit="step",
        )
        for batch in loader:
            if n >= steps_per_epoch:
                break
            for group in opt.param_groups:
                group["lr"] = lr_at(step)
            tg = _to(batch.targets, device)
            res = model(batch.patches.to(device), theta_bin=tg.theta_bin)
            terms = ngs_loss(res, tg)
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            opt.step()
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            if epoch < config.shift_epochs:
                seen_g.append(batch.gammas)
                seen_b.append(batch.betas)
            n += 1
            step += 1
            bar.set_postfix(loss=f"{sums['total'] / n:.3f}")
            bar.update(1)
        bar.close()
        if epoch < config.shift_epochs and seen_g:
            g_all, b_all = np.concatenate(seen_g), np.concatenate(seen_b)
            if len(g_all):
                model.gamma_anchors.copy_(torch.from_numpy(shift_anchors(g_np, g_all)))
                model.beta_anchors.copy_(torch.from_numpy(shift_anchors(b_np, b_all)))
        val.set_epoch(0, model.gamma_anchors.cpu().numpy(), model.beta_anchors.cpu().numpy())
        v = _validate(model, val, device, config.views_per_batch)
        row = {
            "epoch": epoch + 1,
            "train": {k: s / max(n, 1) for k, s in sums.items()},
            "val": v,
            "lr": lr_at(step),
            "seconds": time.perf_counter() - t0,
            "patches_per_s": n
            * config.views_per_batch
            * config.data.patches_per_view
            / (time.perf_counter() - t0),
        }
        history.append(row)
        log(
            f"epoch {epoch + 1}: train {row['train'].get('total', float('nan')):.3f}, val "
            f"{v.get('total', float('nan')):.3f}, theta acc {v['theta_accuracy']}, anchor "
            f"precision {v['anchor_precision']} ({row['seconds']:.0f} s)"
        )
        curves = {
            "train": [h["train"]["total"] for h in history],
            "val": [h["val"]["total"] for h in history],
        }
        save_epoch(out, DETECTOR, model, opt, base_card, epoch, step, history, curves,
                   "NGS loss (total)")  # fmt: skip
    final = history[-1] if history else {}
    card = {
        **base_card,
        "anchors": {
            "gamma": model.gamma_anchors.cpu().tolist(),
            "beta": model.beta_anchors.cpu().tolist(),
        },
        "metrics": {"val": final.get("val"), "epochs": len(history)},
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    return save_checkpoint(out / "ngs.safetensors", model.state_dict(), card)
