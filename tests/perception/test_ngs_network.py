"""The NGS network alone: output shapes and ranges, the gates, theta conditioning, gradients
reaching every parameter, and refused inputs."""

import pytest
import torch

from perception.detectors.ngs.network import (
    ANCHORS,
    NGSNet,
    NGSNetConfig,
    PointwiseGate,
    parameter_count,
)
from perception.errors import InvalidParameterError

SMALL = NGSNetConfig(patch_size=64, stem=8, widths=[8, 16, 16, 32], head=32)


def test_outputs_have_their_shapes_and_ranges():
    torch.manual_seed(0)
    net = NGSNet(SMALL).eval()
    out = net(torch.randn(5, 6, 64, 64))
    assert out.theta_logits.shape == (5, 6) and out.theta_offset.shape == (5, 6)
    assert out.width.shape == (5, 6) and out.depth.shape == (5, 6)
    assert out.anchor_logits.shape == (5, ANCHORS) == (5, 49)
    assert out.center_offset.shape == (5, 49, 3)
    assert out.center_offset.abs().max() <= 1.0


def test_default_is_a_half_width_resnet18_with_gates():
    net = NGSNet()
    assert [s[0].conv1.out_channels for s in net.stages] == [32, 64, 128, 256]
    assert all(len(s) == 2 for s in net.stages)
    assert 2.5e6 < parameter_count(net) < 5e6  # the paper's RNGNet: 3.66 M


def test_gates_are_in_zero_one_and_change_with_the_points():
    gate = PointwiseGate(8).eval()
    a = gate(torch.randn(2, 3, 16, 16))
    b = gate(torch.randn(2, 3, 16, 16))
    assert a.shape == (2, 8, 16, 16) and a.min() > 0 and a.max() < 1
    assert not torch.allclose(a, b)


def test_anchor_heads_depend_on_the_theta_bin_they_are_given():
    torch.manual_seed(1)
    net = NGSNet(SMALL).eval()
    x = torch.randn(3, 6, 64, 64)
    a = net(x, theta_bin=torch.tensor([0, 0, 0])).anchor_logits
    b = net(x, theta_bin=torch.tensor([4, 4, 4])).anchor_logits
    assert not torch.allclose(a, b)
    # Without a given bin the network uses its own best one.
    own = net(x)
    best = own.theta_logits.argmax(1)
    assert torch.allclose(own.anchor_logits, net(x, theta_bin=best).anchor_logits)


def test_every_parameter_gets_a_gradient():
    torch.manual_seed(2)
    net = NGSNet(SMALL).train()
    out = net(torch.randn(4, 6, 64, 64))
    loss = sum(
        t.square().mean()
        for t in (
            out.theta_logits,
            out.theta_offset,
            out.width,
            out.depth,
            out.anchor_logits,
            out.center_offset,
        )
    )
    loss.backward()
    missing = [n for n, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert missing == []


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"patch_size": 48}, "multiple of 64"),
        ({"widths": [8, 16]}, "four channel counts"),
        ({"dropout": 1.0}, "dropout must be in [0, 1)"),
        ({"stem_stride": 0}, "integer >= 1"),
    ],
)
def test_bad_config_is_refused(kwargs, fragment):
    with pytest.raises(InvalidParameterError) as e:
        NGSNetConfig(**kwargs)
    assert fragment in str(e.value)


def test_wrong_patch_shape_is_refused():
    net = NGSNet(SMALL)
    with pytest.raises(InvalidParameterError, match=r"takes \(N, 6, 64, 64\)"):
        net(torch.randn(2, 4, 64, 64))
