"""GPNet's training loss, equation (7): L = L_AP + alpha L_CLS + beta L_REG.

* L_AP (4): binary cross-entropy of the validity header over positive and negative proposals.
* L_REG (5), on positive proposals: the Euclidean error of the regressed centre offset, in
  grid cells, plus the weighted mean over the proposal's K label pitches of an angle error,
  with weights inversely proportional to each error (normalised to sum to K; not
  differentiated), so the nearest label dominates (the one-to-many ambiguity). The paper
  writes the angle error |cos phi_hat - cos phi_k|; our pitch covers the full turn (both tilts
  about the closing axis are different grasps), so the error is 1 - cos(phi_hat - phi_k),
  computed from the predicted (cos, sin).
* L_CLS (6): binary cross-entropy of the confidence header on the regressed grasps.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

#: Keeps the inverse-error weights finite [angle error units].
WEIGHT_FLOOR = 1e-3


def regression_loss(
    offset_pred: torch.Tensor,
    offset_true: torch.Tensor,
    cs_pred: torch.Tensor,
    phis: torch.Tensor,
    phi_mask: torch.Tensor,
    cell: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(centre term, angle term), each a mean over positives: ``offset_*`` (M, 3) [m],
    ``cs_pred`` (M, 2) unit (cos, sin), ``phis`` (M, K) [rad] with ``phi_mask`` (M, K)."""
    if len(offset_pred) == 0:
        z = offset_pred.sum() * 0.0
        return z, z
    centre = ((offset_pred - offset_true) / cell).norm(dim=-1).mean()
    err = 1.0 - (cs_pred[:, :1] * torch.cos(phis) + cs_pred[:, 1:2] * torch.sin(phis))
    m = phi_mask.to(err.dtype)
    k = m.sum(-1).clamp_min(1.0)
    with torch.no_grad():
        w = m / (err + WEIGHT_FLOOR)
        w = w * (k / w.sum(-1).clamp_min(1e-12))[:, None]
    angle = ((w * err * m).sum(-1) / k).mean()
    return centre, angle


def gpnet_loss(
    validity_logits: torch.Tensor,
    positive: torch.Tensor,
    offset_pred: torch.Tensor,
    offset_true: torch.Tensor,
    cs_pred: torch.Tensor,
    phis: torch.Tensor,
    phi_mask: torch.Tensor,
    confidence_logits: torch.Tensor,
    confidence_true: torch.Tensor,
    *,
    cell: float,
    alpha: float = 1.0,
    beta: float = 1.0,
) -> dict[str, torch.Tensor]:
    """The loss terms and ``total``. Validity over all M proposals (``positive`` (M,) bool);
    the regression terms over the positives (their rows of ``offset_*``, ``cs_pred``,
    ``phis``, ``phi_mask``); the confidence over the grasps regressed from the positives
    (``confidence_logits``, ``confidence_true`` (P,)). An empty set of proposals, positives
    or grasps gives a zero term (with a gradient of zeros), never NaN."""
    if len(validity_logits):
        target = positive.to(validity_logits.dtype)
        ap = F.binary_cross_entropy_with_logits(validity_logits, target)
    else:  # no proposal in the batch (no anchor inside its objects): no term, no NaN
        ap = validity_logits.sum() * 0.0
    pos = positive.bool()
    centre, angle = regression_loss(
        offset_pred[pos], offset_true[pos], cs_pred[pos], phis[pos], phi_mask[pos], cell
    )
    if len(confidence_logits):
        cls = F.binary_cross_entropy_with_logits(
            confidence_logits, confidence_true.to(confidence_logits.dtype)
        )
    else:
        cls = confidence_logits.sum() * 0.0
    total = ap + alpha * cls + beta * (centre + angle)
    return {"total": total, "validity": ap, "confidence": cls, "centre": centre, "angle": angle}
