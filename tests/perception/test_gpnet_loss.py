"""GPNet's loss (equation 7) against hand-computed values, and finite on empty batches."""

import math

import torch
import torch.nn.functional as F

from perception.detectors.gpnet.loss import WEIGHT_FLOOR, gpnet_loss, regression_loss


def _cs(phi):
    return torch.tensor([[math.cos(p), math.sin(p)] for p in phi])


def test_the_regression_terms_by_hand():
    cell = 0.02
    off_pred = torch.tensor([[0.01, 0.0, 0.0], [0.0, 0.0, 0.0]])
    off_true = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.03, 0.04]])
    # proposal 0: its pitch equals one of its two labels; proposal 1: 90 deg off its one label
    phis = torch.tensor([[0.3, 2.0], [0.5, 0.0]])
    mask = torch.tensor([[True, True], [True, False]])
    centre, angle = regression_loss(off_pred, off_true, _cs([0.3, 0.5 + math.pi / 2]), phis,
                                    mask, cell)  # fmt: skip
    assert centre.item() == torch.tensor([0.5, 2.5]).mean().item()
    # inverse-error weights (sum K) make the exact label dominate proposal 0's term
    e0 = torch.tensor([0.0, 1.0 - math.cos(1.7)])
    w0 = 1.0 / (e0 + WEIGHT_FLOOR)
    w0 = w0 * 2 / w0.sum()
    want0 = float((w0 * e0).sum() / 2)
    want1 = 1.0  # 1 - cos(90 deg), one label
    torch.testing.assert_close(angle, torch.tensor(0.5 * (want0 + want1)), atol=1e-6, rtol=0)
    assert want0 < 0.01  # the far label barely counts


def test_the_total_weights_its_terms_and_empty_batches_give_zeros_not_nan():
    v = torch.tensor([2.0, -1.0, 0.5], requires_grad=True)
    pos = torch.tensor([True, False, False])
    off = torch.zeros(3, 3)
    cs = _cs([0.0, 0.0, 0.0])
    phis, mask = torch.zeros(3, 2), torch.tensor([[True, False]] * 3)
    conf, conf_true = torch.tensor([0.3]), torch.tensor([True])
    t = gpnet_loss(v, pos, off, off, cs, phis, mask, conf, conf_true, cell=0.02, alpha=2.0,
                   beta=3.0)  # fmt: skip
    bce = F.binary_cross_entropy_with_logits(v, pos.float())
    torch.testing.assert_close(t["validity"], bce)
    torch.testing.assert_close(t["total"], bce + 2.0 * t["confidence"] + 3.0 * 0.0)
    e = torch.zeros(0, requires_grad=True)
    empty = gpnet_loss(e, e.bool(), torch.zeros(0, 3), torch.zeros(0, 3), torch.zeros(0, 2),
                       torch.zeros(0, 2), torch.zeros(0, 2, dtype=torch.bool), torch.zeros(0),
                       torch.zeros(0, dtype=torch.bool), cell=0.02)  # fmt: skip
    for k, x in empty.items():
        assert x.item() == 0.0, k
    empty["total"].backward()  # a gradient of zeros, not NaN
    assert e.grad is not None and not torch.isnan(e.grad).any()
