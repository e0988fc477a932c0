"""Inference copies of trained networks with each batch norm folded into the convolution
before it (its running statistics and affine terms become the convolution's weight and bias).

The outputs are those of the network in eval mode up to float rounding (tested); the copy is
for inference only (no batch statistics left to train). On a 2-core CPU the ``ngs`` network's
48-patch forward spent about a seventh of its time in batch norms (torch profiler).
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval


def fold_batch_norms(module: nn.Module) -> nn.Module:
    """``module`` in place, in eval mode: in every ``nn.Sequential`` a ``Conv2d`` directly
    followed by a ``BatchNorm2d`` becomes one ``Conv2d`` and an ``nn.Identity``; a submodule
    with its own ``fold_batch_norms()`` method folds its own pairs. Returns ``module``."""
    module.eval()
    for child in module.children():
        if isinstance(child, nn.Sequential):
            for i in range(len(child) - 1):
                conv, bn = child[i], child[i + 1]
                if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                    child[i] = fuse_conv_bn_eval(conv, bn)
                    child[i + 1] = nn.Identity()
        own = getattr(child, "fold_batch_norms", None)
        if callable(own):
            own()
        fold_batch_norms(child)
    return module


def folded_copy(module: nn.Module) -> nn.Module:
    """A deep copy of ``module`` with its batch norms folded (``fold_batch_norms``) and its
    convolution weights in channels-last memory format (oneDNN's fast layout on CPU: the
    ``ngs`` network's 6-channel 1x1 input convolution took 28 ms in the default layout and
    1.3 ms channels-last for 48 patches, measured on the 2-core development machine)."""
    out = fold_batch_norms(copy.deepcopy(module).eval())
    return out.to(memory_format=torch.channels_last)
