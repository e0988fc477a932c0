"""Training state shared by the training loops: the device and the optimizer's moments as
named tensors (so a resume needs no pickle)."""

import torch

from perception.errors import InvalidParameterError


def resolve_device(name: str) -> torch.device:
    """``cpu``, ``cuda`` (an error without one) or ``auto``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise InvalidParameterError("device cuda was asked for but torch sees no CUDA device")
    return torch.device(name)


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
