"""Inference copies of the networks (batch norms folded, channels-last weights, the ngs
network's merged input convolution) give the trained networks' eval outputs; the trained
modules and their checkpoints' keys stay as they were; detections run with one BLAS thread
and give it back afterwards."""

import numpy as np
import pytest
import torch
from threadpoolctl import threadpool_info
from torch import nn

from perception.detectors.blas import single_blas_thread
from perception.detectors.fusion import fold_batch_norms, folded_copy
from perception.detectors.ngs.heatmap import GHMNet, GHMNetConfig
from perception.detectors.ngs.network import NGSNet, NGSNetConfig, for_inference

SMALL = NGSNetConfig(patch_size=64, stem=8, widths=[8, 16, 16, 32], head=32)


def _random_statistics(net: nn.Module, seed: int) -> nn.Module:
    """Batch norms with running statistics and affine terms far from the identity, so a
    wrong fold shows."""
    g = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            n = m.num_features
            m.running_mean.copy_(torch.randn(n, generator=g))
            m.running_var.copy_(torch.rand(n, generator=g) * 3 + 0.2)
            m.weight.data.copy_(torch.randn(n, generator=g))
            m.bias.data.copy_(torch.randn(n, generator=g))
    return net.eval()


def test_the_ngs_inference_copy_gives_the_networks_outputs():
    torch.manual_seed(0)
    net = _random_statistics(NGSNet(SMALL), 1)
    fast = for_inference(net)
    x = torch.randn(7, 6, 64, 64)
    with torch.inference_mode():
        a, b = net(x), fast(x)
    for key in ("theta_logits", "theta_offset", "width", "depth", "anchor_logits"):
        want, got = getattr(a, key), getattr(b, key)
        assert torch.allclose(got, want, atol=1e-4, rtol=1e-4), key
    assert torch.allclose(a.center_offset, b.center_offset, atol=1e-4)
    # The copy has no batch norm left and a merged input; the trained network is untouched.
    assert not any(isinstance(m, nn.BatchNorm2d) for m in fast.modules())
    assert fast.patch_in is not None and fast.patch_in.in_channels == 6
    assert net.patch_in is None and any(isinstance(m, nn.BatchNorm2d) for m in net.modules())
    assert not any(k.startswith("patch_in") for k in net.state_dict())


def test_a_wrong_merge_would_show():
    """The check above can fail: swapping the input blocks changes the outputs."""
    torch.manual_seed(0)
    net = _random_statistics(NGSNet(SMALL), 2)
    fast = for_inference(net)
    with torch.no_grad():
        w = fast.patch_in.weight.clone()
        fast.patch_in.weight.copy_(torch.cat([w[:, 3:], w[:, :3]], dim=1))
    x = torch.randn(3, 6, 64, 64)
    with torch.inference_mode():
        assert not torch.allclose(net(x).anchor_logits, fast(x).anchor_logits, atol=1e-3)


@pytest.mark.parametrize("size", [(48, 64), (30, 40)])
def test_the_heatmap_models_folded_copy_gives_its_outputs(size):
    torch.manual_seed(3)
    net = _random_statistics(GHMNet(GHMNetConfig(widths=[8, 16, 24], downsample=4)), 4)
    fast = folded_copy(net)
    x = torch.randn(2, 5, *size)
    with torch.inference_mode():
        assert torch.allclose(net(x), fast(x), atol=1e-4, rtol=1e-4)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in fast.modules())


def test_folding_leaves_a_batch_norm_not_after_a_convolution():
    seq = nn.Sequential(nn.Conv2d(2, 3, 1), nn.ReLU(), nn.BatchNorm2d(3))
    folded = fold_batch_norms(nn.Sequential(seq))
    assert isinstance(folded[0][2], nn.BatchNorm2d)


def _blas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_detections_run_with_one_blas_thread_and_restore_it():
    np.ones((200, 3)) @ np.ones((3, 3))  # numpy's BLAS is loaded
    before = _blas_threads()
    assert before
    with single_blas_thread():
        assert set(_blas_threads()) == {1}
    assert _blas_threads() == before
