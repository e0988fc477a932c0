"""Training targets of the NGS network from normalised grasp labels, its losses, and decoding
its outputs back to grasps.

Per patch (labels already in the patch's Normalized Grasp Space, ``patches.normalize_grasps``):

* the patch's labels are those whose grasp point t* lies within ``LABEL_RADIUS`` (of w_ref)
  of the centre (the paper's eq. 3) and whose approach points away from the camera;
* theta: each label's canonical theta falls in one of the 6 bins; bins holding at least
  ``THETA_POSITIVE_SHARE`` of the fullest bin's count are positive (multi-label); each
  bin with labels gets the mean offset, log mean width and log mean depth (over w_ref) of its
  labels; the fullest bin is the one the anchor heads are conditioned on, and its mean theta
  the theta of the patch;
* (gamma, beta): anchor (a, b) stands for the rotation (theta_patch, gamma_a, beta_b); it is
  positive when a label's rotation is within ``ANCHOR_POSITIVE_DEG`` of it (the smaller angle
  over the grasp's two symmetric forms), and its centre-offset target is that nearest label's
  t* / ``OFFSET_SCALE``;
* a patch without labels has all-negative classification targets and no regression.

Losses: sigmoid focal losses (gamma 2; alpha 0.25 for theta, 0.5 for the anchors) normalised
by the positive count, smooth-L1 for the regressions over their masks; the theta offset
weighs ``THETA_OFFSET_WEIGHT``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
from torch.nn import functional as F

from perception.detectors.ngs.network import ANCHORS, OFFSET_SCALE, NGSOutput
from perception.detectors.ngs.patches import NormalizedGrasps
from perception.detectors.ngs.rotations import (
    THETA_BINS,
    euler_to_matrix,
    matrix_to_euler,
    theta_bin,
    theta_from_bin,
)
from perception.grasps.grasp_set import GraspSet
from perception.grasps.nms import symmetric_rotation_distance

LABEL_RADIUS = 0.1
THETA_POSITIVE_SHARE = 0.85
ANCHOR_POSITIVE_DEG = 16.0
THETA_OFFSET_WEIGHT = 5.0
#: Widths and depths below this share of w_ref are clipped before the log.
MIN_LOG_SHARE = 1e-3


@dataclasses.dataclass
class PatchTargets:
    """Targets of N patches (tensors; masks say where a regression target exists)."""

    theta_pos: torch.Tensor  # (N, 6) float 0/1
    theta_offset: torch.Tensor  # (N, 6)
    width: torch.Tensor  # (N, 6) log(w / w_ref)
    depth: torch.Tensor  # (N, 6) log(d / w_ref)
    theta_has: torch.Tensor  # (N, 6) bool
    theta_bin: torch.Tensor  # (N,) int64
    anchor_pos: torch.Tensor  # (N, 49) float 0/1
    center_offset: torch.Tensor  # (N, 49, 3)
    anchor_has: torch.Tensor  # (N, 49) bool
    has_label: torch.Tensor  # (N,) bool


def anchor_rotations(theta: float, gammas: np.ndarray, betas: np.ndarray) -> np.ndarray:
    """(49, 3, 3) rotations of the anchors at ``theta``; flat index a + 7 b (gamma a, beta b)."""
    g = np.tile(np.asarray(gammas, float), len(betas))
    b = np.repeat(np.asarray(betas, float), len(gammas))
    return euler_to_matrix(np.full(len(g), theta), g, b)


def patch_targets(
    labels: list[NormalizedGrasps], gammas: np.ndarray, betas: np.ndarray
) -> PatchTargets:
    """Targets for N patches from their normalised labels (module docstring)."""
    n = len(labels)
    t_pos = np.zeros((n, THETA_BINS), np.float32)
    t_off = np.zeros((n, THETA_BINS), np.float32)
    t_w = np.zeros((n, THETA_BINS), np.float32)
    t_d = np.zeros((n, THETA_BINS), np.float32)
    t_has = np.zeros((n, THETA_BINS), bool)
    t_bin = np.zeros(n, np.int64)
    a_pos = np.zeros((n, ANCHORS), np.float32)
    a_off = np.zeros((n, ANCHORS, 3), np.float32)
    a_has = np.zeros((n, ANCHORS), bool)
    has = np.zeros(n, bool)
    max_angle = math.radians(ANCHOR_POSITIVE_DEG)
    for i, g in enumerate(labels):
        keep = (np.linalg.norm(g.translations, axis=1) < LABEL_RADIUS) & (g.rotations[:, 2, 0] > 0)
        if not keep.any():
            continue
        has[i] = True
        R, t = g.rotations[keep], g.translations[keep]
        w = np.maximum(g.widths[keep], MIN_LOG_SHARE)
        d = np.maximum(g.depths[keep], MIN_LOG_SHARE)
        theta, _, _ = matrix_to_euler(R)
        k, off = theta_bin(theta)
        counts = np.bincount(k, minlength=THETA_BINS)
        t_pos[i] = counts >= THETA_POSITIVE_SHARE * counts.max()
        for b in np.flatnonzero(counts):
            m = k == b
            t_off[i, b] = off[m].mean()
            t_w[i, b] = np.log(w[m].mean())
            t_d[i, b] = np.log(d[m].mean())
        t_has[i] = counts > 0
        best = int(np.argmax(counts))
        t_bin[i] = best
        theta_patch = float(theta_from_bin(best, t_off[i, best]))
        A = anchor_rotations(theta_patch, gammas, betas)  # (49, 3, 3)
        ang = symmetric_rotation_distance(
            np.repeat(A, len(R), axis=0), np.tile(R, (ANCHORS, 1, 1))
        ).reshape(ANCHORS, len(R))
        nearest = ang.argmin(axis=1)
        close = ang[np.arange(ANCHORS), nearest] <= max_angle
        a_pos[i] = close
        a_has[i] = close
        a_off[i] = np.clip(t[nearest] / OFFSET_SCALE, -1.0, 1.0)
    T = torch.from_numpy
    return PatchTargets(
        T(t_pos),
        T(t_off),
        T(t_w),
        T(t_d),
        T(t_has),
        T(t_bin),
        T(a_pos),
        T(a_off),
        T(a_has),
        T(has),
    )


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float) -> torch.Tensor:
    """Sigmoid focal loss (gamma 2), summed and divided by max(1, positives)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    ce = F.binary_cross_entropy(p, target, reduction="none")
    pt = torch.where(target > 0.5, p, 1 - p)
    a = torch.where(target > 0.5, alpha, 1 - alpha)
    return (a * (1 - pt) ** 2 * ce).sum() / target.sum().clamp(min=1.0)


def _masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    if not mask.any():
        return pred.sum() * 0.0
    return F.smooth_l1_loss(pred[mask], target[mask])


def ngs_loss(out: NGSOutput, tg: PatchTargets) -> dict[str, torch.Tensor]:
    """The loss terms and their sum (``total``) for one batch."""
    terms = {
        "theta_cls": focal_loss(out.theta_logits, tg.theta_pos, 0.25),
        "theta_reg": THETA_OFFSET_WEIGHT
        * _masked_l1(out.theta_offset, tg.theta_offset, tg.theta_has),
        "width": _masked_l1(out.width, tg.width, tg.theta_has),
        "depth": _masked_l1(out.depth, tg.depth, tg.theta_has),
        "anchor_cls": focal_loss(out.anchor_logits, tg.anchor_pos, 0.5),
        "offset": _masked_l1(out.center_offset, tg.center_offset, tg.anchor_has),
    }
    terms["total"] = sum(terms.values())
    return terms


def decode(
    out: NGSOutput,
    centers: np.ndarray,
    w_ref: np.ndarray,
    gammas: np.ndarray,
    betas: np.ndarray,
    *,
    per_patch: int = 3,
    height: float = 0.02,
) -> GraspSet:
    """Camera-frame grasps from the outputs of N patches at ``centers`` (N, 3) [m] with
    ``w_ref`` (N,) [m]: each patch's best theta bin, its ``per_patch`` best anchors; score =
    the anchor's probability times the theta bin's."""
    n = out.theta_logits.shape[0]
    if n == 0:
        return GraspSet.empty("camera")
    with torch.no_grad():
        k = out.theta_logits.argmax(dim=1)
        p_theta = torch.sigmoid(out.theta_logits.gather(1, k[:, None]))[:, 0].numpy()
        off = out.theta_offset.gather(1, k[:, None])[:, 0].numpy()
        width = torch.exp(out.width.gather(1, k[:, None])[:, 0]).numpy()
        depth = torch.exp(out.depth.gather(1, k[:, None])[:, 0]).numpy()
        p_anchor = torch.sigmoid(out.anchor_logits).numpy()
        center = out.center_offset.numpy()
    theta = theta_from_bin(k.numpy(), off)
    m = min(per_patch, ANCHORS)
    best = np.argsort(-p_anchor, axis=1)[:, :m]  # (N, m)
    g = np.tile(np.asarray(gammas, float), len(betas))
    b = np.repeat(np.asarray(betas, float), len(gammas))
    rows = np.repeat(np.arange(n), m)
    idx = best.ravel()
    R = euler_to_matrix(theta[rows], g[idx], b[idx])
    w = np.asarray(w_ref, float)[rows]
    t = centers[rows] + center[rows, idx] * (OFFSET_SCALE * w)[:, None]
    score = p_anchor[rows, idx] * p_theta[rows]
    return GraspSet(
        R,
        t,
        width[rows] * w,
        np.full(len(rows), height),
        depth[rows] * w,
        score,
        np.full(len(rows), -1),
        "camera",
    )
