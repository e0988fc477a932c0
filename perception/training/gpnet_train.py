"""Training GPNet: resumable, CPU by default, deterministic for a seed on CPU.

``train_gpnet(config, data_dir, out_dir)`` runs ``config.epochs`` epochs over the object
samples of a scene dataset (``GPNetDataset``; the last ``data.val_share`` of the scenes
validate) with the loss of equation (7) (``perception.detectors.gpnet.loss``) and the
optimizer named by ``optimizer``: ``sgd`` (the paper's: momentum 0.9, weight decay 1e-4,
learning rate 1e-3) or ``adamw``, the learning rate on a cosine. The confidence header trains
on the grasps regressed from the positive proposals, labelled by the nearest label's trial
(``targets.confidence_labels``). After every epoch it writes into ``out_dir``
``last.safetensors`` + ``last.json`` (weights and the state to resume), the optimizer's
state, ``metrics.json`` (per epoch the loss terms and the validation's validity accuracy,
centre error [mm] and pitch error [deg] of the positives, confidence accuracy) and
``loss.png``; at the end ``gpnet.safetensors`` + ``gpnet.json`` (the checkpoint and its card).
A rerun with the same ``out_dir`` resumes after the last finished epoch; another config there
is refused.
"""

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from perception.detectors.checkpoints import jsonable, save_checkpoint
from perception.detectors.gpnet.config import GPNetConfig
from perception.detectors.gpnet.encoding import rotations_from
from perception.detectors.gpnet.loss import gpnet_loss
from perception.detectors.gpnet.network import GPNet
from perception.detectors.gpnet.targets import confidence_labels
from perception.errors import InvalidParameterError
from perception.grasps.gripper import GRIPPER_PRESETS
from perception.training.gpnet_data import GPNetBatch, GPNetDataConfig, GPNetDataset, collate
from perception.training.optim_state import (
    cosine_lr,
    dataset_card,
    resolve_device,
    resume,
    save_epoch,
)

DETECTOR = "gpnet"
OPTIMIZERS = ("sgd", "adamw")


@dataclasses.dataclass
class GPNetTrainConfig:
    """What a training run does (module docstring).

    Attributes:
      net: the architecture. data: the samples.
      gripper: the preset whose opening bounds the proposals' reach.
      epochs: passes over the training samples.
      clouds_per_batch: samples per step.
      optimizer: ``sgd`` (momentum 0.9) or ``adamw``.
      lr, weight_decay: the optimizer's; the rate follows a cosine to ``lr * final_lr_share``.
      alpha, beta: the weights of the confidence and regression terms (equation 7).
      grad_clip: gradient norm clip.
      seed: seeds the weights, the order and every draw of the data.
      device: ``cpu``, ``cuda`` or ``auto``; threads: torch CPU threads (0 = default).
      max_steps_per_epoch: 0 = every sample; else at most this many steps per epoch.
    """

    net: GPNetConfig = dataclasses.field(default_factory=GPNetConfig)
    data: GPNetDataConfig = dataclasses.field(default_factory=GPNetDataConfig)
    gripper: str = "robotiq_2f85"
    epochs: int = 10
    clouds_per_batch: int = 8
    optimizer: str = "adamw"
    lr: float = 1e-3
    weight_decay: float = 1e-4
    final_lr_share: float = 0.05
    alpha: float = 1.0
    beta: float = 1.0
    grad_clip: float = 5.0
    seed: int = 0
    device: str = "cpu"
    threads: int = 0
    max_steps_per_epoch: int = 0

    def __post_init__(self) -> None:
        if self.gripper not in GRIPPER_PRESETS:
            raise InvalidParameterError(
                f"GPNetTrainConfig.gripper {self.gripper!r} is not a preset; valid: "
                f"{', '.join(GRIPPER_PRESETS)}"
            )
        if self.optimizer not in OPTIMIZERS:
            raise InvalidParameterError(
                f"GPNetTrainConfig.optimizer must be one of {', '.join(OPTIMIZERS)}, got "
                f"{self.optimizer!r}"
            )
        for name in ("epochs", "clouds_per_batch"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"GPNetTrainConfig.{name} must be an integer >= 1, got {v!r}"
                )
        for name in ("threads", "max_steps_per_epoch", "seed"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise InvalidParameterError(
                    f"GPNetTrainConfig.{name} must be an integer >= 0, got {v!r}"
                )
        for name in ("lr", "grad_clip"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidParameterError(f"GPNetTrainConfig.{name} must be > 0, got {v!r}")
        for name in ("alpha", "beta"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidParameterError(f"GPNetTrainConfig.{name} must be >= 0, got {v!r}")
        for name in ("weight_decay", "final_lr_share"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise InvalidParameterError(f"GPNetTrainConfig.{name} must be in [0, 1], got {v!r}")
        if self.device not in ("cpu", "cuda", "auto"):
            raise InvalidParameterError(
                f"GPNetTrainConfig.device must be cpu, cuda or auto, got {self.device!r}"
            )


def _step_outputs(model: GPNet, b: GPNetBatch, device: torch.device, config: GPNetTrainConfig):
    """The forward pass of one batch and its loss terms (and what validation measures)."""
    xyz = b.xyz.to(device)
    bi, ci, ai = b.batch.to(device), b.contact.to(device), b.anchor.to(device)
    pos = b.positive.to(device)
    cf = model.cloud_features(xyz)
    validity, centre, cs = model.proposal_heads(cf, bi, ci, ai)
    offset_pred = centre - model.anchors[ai]
    # the confidence header on the grasps regressed from the positives
    pc, pcs = centre[pos].detach(), cs[pos].detach()
    pb, pcon = bi[pos], ci[pos]
    conf_true = torch.zeros(len(pc), dtype=torch.bool)
    if len(pc):
        c_np = pc.cpu().double().numpy()
        contact_np = xyz[pb, pcon].detach().cpu().double().numpy()
        phi = np.arctan2(pcs[:, 1].cpu().double().numpy(), pcs[:, 0].cpu().double().numpy())
        R = rotations_from(contact_np, c_np, phi)
        lab = np.zeros(len(pc), bool)
        for k, labels in enumerate(b.labels):
            rows = (pb == k).cpu().numpy()
            if rows.any():
                lab[rows] = confidence_labels(c_np[rows], R[rows], labels)
        conf_true = torch.from_numpy(lab)
    conf = model.confidence_logits(cf, pb, pcon, pc, pcs)
    terms = gpnet_loss(
        validity, pos, offset_pred, b.offset.to(device), cs, b.phis.to(device),
        b.phi_mask.to(device), conf, conf_true.to(device), cell=model.config.cell,
        alpha=config.alpha, beta=config.beta,
    )  # fmt: skip
    return terms, validity, offset_pred, cs, conf, conf_true.to(device)


def _validate(model: GPNet, data: GPNetDataset, device, config: GPNetTrainConfig) -> dict:
    model.eval()
    sums: dict[str, float] = {}
    hits = total = conf_hits = conf_total = 0
    centre_mm, angle_deg = [], []
    batches = 0
    bs = config.clouds_per_batch
    with torch.no_grad():
        for start in range(0, len(data), bs):
            b = collate([data[k] for k in range(start, min(len(data), start + bs))])
            terms, validity, offset_pred, cs, conf, conf_true = _step_outputs(
                model, b, device, config
            )
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            pos = b.positive.to(device)
            hits += int(((validity > 0) == pos).sum())
            total += len(pos)
            if pos.any():
                err = (offset_pred[pos] - b.offset.to(device)[pos]).norm(dim=-1)
                centre_mm += (1e3 * err).cpu().tolist()
                phi = torch.atan2(cs[pos, 1], cs[pos, 0])[:, None]
                d = torch.remainder(phi - b.phis.to(device)[pos] + math.pi, 2 * math.pi) - math.pi
                d = torch.where(b.phi_mask.to(device)[pos], d.abs(), torch.full_like(d, math.inf))
                angle_deg += torch.rad2deg(d.min(dim=1).values).cpu().tolist()
            conf_hits += int(((conf > 0) == conf_true).sum())
            conf_total += len(conf)
            batches += 1
    model.train()
    out = {k: v / max(batches, 1) for k, v in sums.items()}
    out["validity_accuracy"] = hits / total if total else None
    out["centre_error_mm_median"] = float(np.median(centre_mm)) if centre_mm else None
    out["pitch_error_deg_median"] = float(np.median(angle_deg)) if angle_deg else None
    out["confidence_accuracy"] = conf_hits / conf_total if conf_total else None
    out["samples"] = len(data)
    return out


def train_gpnet(
    config: GPNetTrainConfig,
    data_dir: str | Path,
    out_dir: str | Path,
    *,
    progress: bool = True,
    git_commit: str | None = None,
    log: Callable[[str], None] = print,
) -> Path:
    """Train (or resume) into ``out_dir``; returns the final checkpoint's path (torch's
    deterministic algorithms on meanwhile: a resumed run gives the same weights)."""
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)  # the backward of indexing: a fixed sum order
    try:
        return _train(config, data_dir, out_dir, progress, git_commit, log)
    finally:
        torch.use_deterministic_algorithms(was_deterministic)


def _train(config, data_dir, out_dir, progress, git_commit, log) -> Path:
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.device)
    if config.threads:
        torch.set_num_threads(config.threads)
    cfg_json = jsonable(config)
    spec = GRIPPER_PRESETS[config.gripper]()
    half = 0.5 * spec.max_opening
    torch.manual_seed(config.seed)
    model = GPNet(config.net).to(device)
    train = GPNetDataset(
        str(data_dir), config.net, config.data, split="train", max_half_width=half,
        seed=config.seed,
    )  # fmt: skip
    val = GPNetDataset(
        str(data_dir), config.net, config.data, split="val", max_half_width=half,
        seed=config.seed + 1,
    )  # fmt: skip
    if len(train) == 0:
        raise InvalidParameterError(f"{data_dir} gives no training samples (objects with labels)")
    steps_per_epoch = math.ceil(len(train) / config.clouds_per_batch)
    if config.max_steps_per_epoch:
        steps_per_epoch = min(steps_per_epoch, config.max_steps_per_epoch)
    total = steps_per_epoch * config.epochs
    if config.optimizer == "sgd":
        opt = torch.optim.SGD(
            model.parameters(), lr=config.lr, momentum=0.9, weight_decay=config.weight_decay
        )
    else:
        opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)

    lr_at = cosine_lr(config.lr, config.final_lr_share, total)

    start_epoch, step, history = resume(out, DETECTOR, cfg_json, model, opt, log)
    base_card = {
        "detector": DETECTOR,
        "architecture": {"network": "GPNet", **jsonable(config.net)},
        "training": cfg_json,
        "data": dataset_card(data_dir, train_samples=len(train), val_samples=len(val)),
        "gripper": config.gripper,
        "git_commit": git_commit,
        "torch": torch.__version__,
        "device": str(device),
    }
    for epoch in range(start_epoch, config.epochs):
        t0 = time.perf_counter()
        torch.manual_seed(config.seed * 1000 + epoch + 1)
        train.set_epoch(epoch)
        gen = torch.Generator().manual_seed(config.seed * 1000 + epoch)
        loader = torch.utils.data.DataLoader(
            train, batch_size=config.clouds_per_batch, shuffle=True, generator=gen,
            collate_fn=collate, num_workers=0,
        )  # fmt: skip
        sums: dict[str, float] = {}
        n = 0
        bar = tqdm(
            total=steps_per_epoch, desc=f"epoch {epoch + 1}/{config.epochs}",
            disable=not progress, unit="step",
        )  # fmt: skip
        for batch in loader:
            if n >= steps_per_epoch:
                break
            for group in opt.param_groups:
                group["lr"] = lr_at(step)
            terms = _step_outputs(model, batch, device, config)[0]
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            opt.step()
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            n += 1
            step += 1
            bar.set_postfix(loss=f"{sums['total'] / n:.3f}")
            bar.update(1)
        bar.close()
        val.set_epoch(0)
        v = _validate(model, val, device, config) if len(val) else {}
        row = {
            "epoch": epoch + 1,
            "train": {k: s / max(n, 1) for k, s in sums.items()},
            "val": v,
            "lr": lr_at(step),
            "seconds": time.perf_counter() - t0,
        }
        history.append(row)
        log(
            f"epoch {epoch + 1}: train {row['train'].get('total', float('nan')):.3f}, val "
            f"{v.get('total', float('nan')):.3f}, validity acc {v.get('validity_accuracy')}, "
            f"centre {v.get('centre_error_mm_median')} mm, pitch "
            f"{v.get('pitch_error_deg_median')} deg ({row['seconds']:.0f} s)"
        )
        curves = {
            "train": [h["train"]["total"] for h in history],
            "val": [h["val"].get("total", float("nan")) for h in history],
        }
        save_epoch(out, DETECTOR, model, opt, base_card, epoch, step, history, curves,
                   "GPNet loss (total)")  # fmt: skip
    final = history[-1] if history else {}
    card = {
        **base_card,
        "metrics": {"val": final.get("val"), "epochs": len(history)},
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    return save_checkpoint(out / "gpnet.safetensors", model.state_dict(), card)
