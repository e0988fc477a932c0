"""Detector checkpoints: weights as safetensors (never a pickle) beside a JSON card.

``NAME.safetensors`` holds the tensors; ``NAME.json`` the card: ``format`` (``CARD_FORMAT``),
``detector``, ``architecture`` (the network config), and what reproduces and judges the
weights (training and data configs, seeds, git commit, metrics). Loading checks both: a file
that is not safetensors (a pickled ``.pt``, a zip), a card for another detector or
architecture, or tensors of the wrong shape are refused with one line saying which.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from perception.errors import InvalidParameterError

CARD_FORMAT = "pickstation-checkpoint-1"
#: First bytes of files that are pickles (protocol 2+) or zip archives (torch.save).
_PICKLE_OR_ZIP = (b"\x80", b"PK\x03\x04")


def card_path(weights: Path) -> Path:
    """The card beside ``weights``."""
    return weights.with_suffix(".json")


def save_checkpoint(weights: str | Path, tensors: dict[str, torch.Tensor], card: dict) -> Path:
    """Write ``weights`` (.safetensors) and its card; returns the weights' path."""
    from safetensors.torch import save_file

    p = Path(weights)
    if p.suffix != ".safetensors":
        raise InvalidParameterError(f"checkpoint weights must end in .safetensors, got {str(p)!r}")
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))
    tmp.replace(p)
    c = card_path(p)
    tmp_card = c.with_name(f".{c.name}.tmp")
    tmp_card.write_text(json.dumps({"format": CARD_FORMAT, **card}, indent=2) + "\n")
    tmp_card.replace(c)
    return p


def load_checkpoint(weights: str | Path, detector: str) -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors, card) of a checkpoint for ``detector``; one-line errors for anything else."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    p = Path(weights)
    if not p.is_file():
        raise InvalidParameterError(f"checkpoint {str(p)!r} does not exist")
    with open(p, "rb") as f:
        head = f.read(8)
    if p.suffix != ".safetensors" or head.startswith(_PICKLE_OR_ZIP):
        raise InvalidParameterError(
            f"checkpoint {str(p)!r} is not a safetensors file; pickled weights (.pt, .pth, "
            ".ckpt) are never loaded"
        )
    c = card_path(p)
    if not c.is_file():
        raise InvalidParameterError(f"checkpoint {str(p)!r} has no card {c.name} beside it")
    try:
        card = json.loads(c.read_text())
    except json.JSONDecodeError as e:
        raise InvalidParameterError(f"checkpoint card {str(c)!r} is not valid JSON: {e}") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise InvalidParameterError(
            f"checkpoint card {str(c)!r} is not a {CARD_FORMAT} card (format "
            f"{card.get('format') if isinstance(card, dict) else None!r})"
        )
    if card.get("detector") != detector:
        raise InvalidParameterError(
            f"checkpoint {str(p)!r} is for detector {card.get('detector')!r}, not {detector!r}"
        )
    try:
        tensors = load_file(str(p))
    except (SafetensorError, OSError, ValueError) as e:
        raise InvalidParameterError(
            f"checkpoint {str(p)!r} is not a readable safetensors file ({e})"
        ) from None
    return tensors, card


def load_weights(model: torch.nn.Module, tensors: dict[str, torch.Tensor], where: str) -> None:
    """Load ``tensors`` into ``model`` exactly (same names and shapes), else one line naming
    the first difference."""
    own = model.state_dict()
    missing = sorted(set(own) - set(tensors))
    extra = sorted(set(tensors) - set(own))
    if missing or extra:
        raise InvalidParameterError(
            f"checkpoint {where} does not fit the network: missing {missing[:3]}, "
            f"unexpected {extra[:3]}"
        )
    for k, v in tensors.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise InvalidParameterError(
                f"checkpoint {where}: tensor {k!r} has shape {tuple(v.shape)}, the network "
                f"expects {tuple(own[k].shape)} (another architecture?)"
            )
    model.load_state_dict(tensors, strict=True)


def load_network(
    weights: str | Path,
    detector: str,
    network: str,
    config_type: Callable[..., Any],
    network_type: Callable[[Any], torch.nn.Module],
) -> tuple[torch.nn.Module, dict]:
    """The network of a ``detector`` checkpoint, in eval mode, and its card: the card's
    ``architecture`` must name ``network`` and its other fields must build
    ``config_type``; ``network_type(config)`` is then filled with the weights exactly.
    Each refusal is one line naming the file."""
    tensors, card = load_checkpoint(weights, detector)
    arch = dict(card.get("architecture", {}))
    where = repr(str(weights))
    if arch.pop("network", None) != network:
        raise InvalidParameterError(f"checkpoint {where} is not a {network}")
    try:
        cfg = config_type(**arch)
    except TypeError as e:
        raise InvalidParameterError(f"checkpoint {where}: bad architecture ({e})") from None
    net = network_type(cfg).eval()
    load_weights(net, tensors, where)
    return net, card


def jsonable(obj: Any) -> Any:
    """Dataclasses, paths and numpy values as plain JSON values."""
    import dataclasses

    import numpy as np

    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj
