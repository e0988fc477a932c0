"""Training state shared by the training loops: the device, the cosine learning rate, the
card's data section, and the optimizer's moments as named tensors (so a resume needs no
pickle)."""

import json
import math
from collections.abc import Callable
from pathlib import Path

import torch

from perception.errors import InvalidParameterError


def resolve_device(name: str) -> torch.device:
    """``cpu``, ``cuda`` (an error without one) or ``auto``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise InvalidParameterError("device cuda was asked for but torch sees no CUDA device")
    return torch.device(name)


def cosine_lr(lr: float, final_share: float, total_steps: int) -> Callable[[int], float]:
    """step -> learning rate: a cosine from ``lr`` to ``lr * final_share`` over
    ``total_steps`` steps, held there after."""

    def at(step: int) -> float:
        c = 0.5 * (1 + math.cos(math.pi * min(step, total_steps) / total_steps))
        return lr * (final_share + (1 - final_share) * c)

    return at


def dataset_card(data_dir: str | Path, **counts: int) -> dict:
    """The card's ``data`` section: where the scenes came from (the dataset's own
    ``dataset.json``: format, version, generator config, seed, scene count) and ``counts``
    (e.g. ``train_views``, ``val_views``)."""
    info = json.loads((Path(data_dir) / "dataset.json").read_text())
    return {
        "dir": str(data_dir),
        "format": info.get("format"),
        "format_version": info.get("format_version"),
        "generator": info.get("generator"),
        "seed": info.get("seed"),
        "num_scenes": info.get("num_scenes"),
        **counts,
    }


def optimizer_tensors(
    opt: torch.optim.Optimizer, model: torch.nn.Module
) -> dict[str, torch.Tensor]:
    """AdamW's (or any optimizer's) state as named tensors ``param::field``."""
    names = {id(p): n for n, p in model.named_parameters()}
    out = {}
    for group in opt.param_groups:
        for p in group["params"]:
            st = opt.state.get(p, {})
            for k, v in st.items():
                out[f"{names[id(p)]}::{k}"] = torch.as_tensor(v).clone()
    return out


def load_optimizer_state(opt: torch.optim.Optimizer, model: torch.nn.Module, t: dict) -> None:
    """Put the state written by :func:`optimizer_tensors` back into ``opt``."""
    params = dict(model.named_parameters())
    for key, v in t.items():
        name, field = key.split("::")
        opt.state[params[name]][field] = v.clone()


def resume(
    out: Path, detector: str, config_json: dict, model: torch.nn.Module, opt, log
) -> tuple[int, int, list]:
    """(first epoch to run, step, history) of a run in ``out``: (0, 0, []) for a new one;
    a run there with another config is refused."""
    from perception.detectors.checkpoints import load_checkpoint

    last = out / "last.safetensors"
    if not last.is_file():
        return 0, 0, []
    tensors, card = load_checkpoint(last, detector)
    if card.get("training") != config_json:
        raise InvalidParameterError(
            f"{out} holds a run with another config; use a new --out or the same config"
        )
    model.load_state_dict(tensors)
    opt_t, _ = load_checkpoint(out / "last_optimizer.safetensors", detector)
    load_optimizer_state(opt, model, opt_t)
    start, step = card["resume"]["epoch"] + 1, card["resume"]["step"]
    log(f"resuming {out} after epoch {start} of {config_json.get('epochs')}")
    return start, step, card["resume"]["history"]


def save_epoch(
    out: Path,
    detector: str,
    model: torch.nn.Module,
    opt,
    card: dict,
    epoch: int,
    step: int,
    history: list,
    curves: dict,
    title: str,
) -> None:
    """After an epoch: the optimizer's and the model's state to resume from, ``metrics.json``
    (``history``) and ``loss.png`` (``curves``: name -> values per epoch)."""
    import json

    import cv2

    from perception.detectors.checkpoints import save_checkpoint
    from perception.training.plots import line_plot

    save_checkpoint(
        out / "last_optimizer.safetensors", optimizer_tensors(opt, model), {"detector": detector}
    )
    save_checkpoint(
        out / "last.safetensors",
        model.state_dict(),
        {**card, "resume": {"epoch": epoch, "step": step, "history": history}},
    )
    (out / "metrics.json").write_text(json.dumps(history, indent=2) + "\n")
    img = line_plot(curves, title=title)
    cv2.imwrite(str(out / "loss.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
