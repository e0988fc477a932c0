"""Training targets of GPNet from label grasps on one object cloud (network frame, metres).

* A label's contacts are the observed points within ``tol`` of its closing line and within
  its half width of the centre: the visible places a jaw touches. Each (label, contact)
  pair is a grasp (c1, x, phi) with the closing axis from the contact to the centre (a
  contact on the label's -y side keeps the label's rotation, one on the +y side turns it
  half a turn about the approach axis: the same grasp with the jaws swapped).
* The pair's proposal is (contact, the anchor nearest its centre); it is a positive of the
  validity header when that anchor is inside the object (``inside``) and within ``reach``
  of the contact (the pruning of section 4.1; other anchors give no proposals at all). Its
  regression target is the centre's offset from the anchor and the pitches of all K labels
  that share the proposal (equation 5's K ground truths).
* Negatives are sampled among the other in-reach proposals with inside anchors.
* The confidence header's label of a regressed grasp: 1 when its nearest label (centre
  distance, jaw-symmetric rotation distance within the rule's thresholds) succeeded in its
  simulated trial.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from perception.detectors.gpnet.encoding import pitch_of
from perception.errors import InvalidParameterError
from perception.grasps.nms import symmetric_rotation_distance

#: The rule-based thresholds of the paper's evaluation (25 mm, 30 degrees).
RULE_DISTANCE = 0.025
RULE_ANGLE = math.radians(30.0)
#: Pitches kept per positive proposal (equation 5's K, capped).
MAX_K = 8


@dataclasses.dataclass(frozen=True)
class Labels:
    """Label grasps in the network frame: closing centres (L, 3) [m], rotations (L, 3, 3)
    (graspnetAPI: columns approach, closing axis), widths (L,) [m], trial success (L,)."""

    centres: np.ndarray
    rotations: np.ndarray
    widths: np.ndarray
    success: np.ndarray

    def __post_init__(self) -> None:
        L = len(self.centres)
        shapes = {
            "centres": (L, 3),
            "rotations": (L, 3, 3),
            "widths": (L,),
            "success": (L,),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise InvalidParameterError(
                    f"Labels.{name} must have shape {shape}, got {np.shape(getattr(self, name))}"
                )

    def __len__(self) -> int:
        return len(self.centres)


@dataclasses.dataclass(frozen=True)
class ContactPairs:
    """(label, contact point) pairs: ``label`` (P,), ``point`` (P,) indices, ``rotations``
    (P, 3, 3) the label's rotation with its y from the contact towards the centre."""

    label: np.ndarray
    point: np.ndarray
    rotations: np.ndarray


def label_contacts(points: np.ndarray, labels: Labels, tol: float) -> ContactPairs:
    """The contacts of every label among ``points`` (N, 3) (module docstring)."""
    if not (tol > 0):
        raise InvalidParameterError(f"contact tolerance must be > 0 m, got {tol}")
    pts = np.asarray(points, float).reshape(-1, 3)
    if len(labels) == 0 or len(pts) == 0:
        return ContactPairs(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3, 3)))
    y = labels.rotations[:, :, 1]  # (L, 3)
    v = pts[None, :, :] - labels.centres[:, None, :]  # (L, N, 3)
    s = np.einsum("lnk,lk->ln", v, y)
    r = np.linalg.norm(v - s[..., None] * y[:, None, :], axis=-1)
    near = (r <= tol) & (np.abs(s) <= 0.5 * labels.widths[:, None]) & (np.abs(s) > 1e-4)
    li, pi = np.nonzero(near)
    R = labels.rotations[li].copy()
    flip = s[li, pi] > 0  # contact on +y: y must point back to the centre
    R[flip] = R[flip] @ np.diag([1.0, -1.0, -1.0])
    return ContactPairs(li.astype(np.int64), pi.astype(np.int64), R)


@dataclasses.dataclass(frozen=True)
class ProposalTargets:
    """Proposals of one cloud with their targets.

    ``contact`` (M,) point indices and ``anchor`` (M,) anchor indices; ``positive`` (M,);
    for positives, ``offset`` (M, 3) [m] (centre - anchor), ``phis`` (M, MAX_K) [rad] with
    ``phi_mask`` (M, MAX_K) the K valid ones; ``label`` (M,) the label whose offset is the
    target (-1 for negatives).
    """

    contact: np.ndarray
    anchor: np.ndarray
    positive: np.ndarray
    offset: np.ndarray
    phis: np.ndarray
    phi_mask: np.ndarray
    label: np.ndarray

    def __len__(self) -> int:
        return len(self.contact)


def nearest_anchor(centres: np.ndarray, resolution: int, side: float) -> np.ndarray:
    """(L,) index of the grid anchor (``grid_anchors`` order) nearest each centre (L, 3),
    clamped into the grid."""
    if resolution == 1:
        return np.zeros(len(centres), np.int64)
    cell = side / (resolution - 1)
    ijk = np.clip(np.rint((np.asarray(centres) + side / 2) / cell), 0, resolution - 1)
    ijk = ijk.astype(np.int64)
    return (ijk[:, 0] * resolution + ijk[:, 1]) * resolution + ijk[:, 2]


def proposal_targets(
    points: np.ndarray,
    labels: Labels,
    anchors: np.ndarray,
    inside: np.ndarray,
    *,
    resolution: int,
    side: float,
    reach: float,
    tol: float,
    negatives: int,
    rng: np.random.Generator,
    down: np.ndarray | None = None,
) -> ProposalTargets:
    """Positive and ``negatives`` sampled negative proposals of one cloud (module
    docstring). ``anchors`` (A, 3) in ``grid_anchors`` order, ``inside`` (A,) bool."""
    pts = np.asarray(points, float).reshape(-1, 3)
    pairs = label_contacts(pts, labels, tol)
    aj = nearest_anchor(labels.centres[pairs.label], resolution, side)
    d = np.linalg.norm(anchors[aj] - pts[pairs.point], axis=1)
    ok = inside[aj] & (d <= reach)
    li, pi, aj, R = pairs.label[ok], pairs.point[ok], aj[ok], pairs.rotations[ok]
    phi = pitch_of(R, down) if len(R) else np.zeros(0)
    key = pi * len(anchors) + aj
    uniq, first, inv = np.unique(key, return_index=True, return_inverse=True)
    M = len(uniq)
    phis = np.zeros((M, MAX_K))
    mask = np.zeros((M, MAX_K), bool)
    fill = np.zeros(M, np.int64)
    for k in range(len(key)):  # few hundred pairs per object
        u = inv[k]
        if fill[u] < MAX_K:
            phis[u, fill[u]] = phi[k]
            mask[u, fill[u]] = True
            fill[u] += 1
    pos_contact, pos_anchor, pos_label = pi[first], aj[first], li[first]
    offset = labels.centres[pos_label] - anchors[pos_anchor]
    # negatives: in-reach proposals with inside anchors that are not positive
    neg_c = np.zeros(0, np.int64)
    neg_a = np.zeros(0, np.int64)
    if negatives > 0 and len(pts):
        cand_a = np.flatnonzero(inside)
        if len(cand_a):
            c = rng.integers(len(pts), size=4 * negatives)
            a = cand_a[rng.integers(len(cand_a), size=4 * negatives)]
            good = np.linalg.norm(anchors[a] - pts[c], axis=1) <= reach
            good &= ~np.isin(c * len(anchors) + a, uniq)
            c, a = c[good][:negatives], a[good][:negatives]
            neg_c, neg_a = c, a
    n_neg = len(neg_c)
    return ProposalTargets(
        contact=np.concatenate([pos_contact, neg_c]).astype(np.int64),
        anchor=np.concatenate([pos_anchor, neg_a]).astype(np.int64),
        positive=np.concatenate([np.ones(M, bool), np.zeros(n_neg, bool)]),
        offset=np.concatenate([offset, np.zeros((n_neg, 3))]),
        phis=np.concatenate([phis, np.zeros((n_neg, MAX_K))]),
        phi_mask=np.concatenate([mask, np.zeros((n_neg, MAX_K), bool)]),
        label=np.concatenate([pos_label, -np.ones(n_neg, np.int64)]),
    )


def confidence_labels(
    centres: np.ndarray,
    rotations: np.ndarray,
    labels: Labels,
    distance: float = RULE_DISTANCE,
    angle: float = RULE_ANGLE,
) -> np.ndarray:
    """(M,) bool: each regressed grasp (centres (M, 3), rotations (M, 3, 3)) is positive when
    the nearest label within ``distance`` and ``angle`` (jaw-symmetric) succeeded."""
    M = len(centres)
    if M == 0 or len(labels) == 0:
        return np.zeros(M, bool)
    d = np.linalg.norm(centres[:, None, :] - labels.centres[None, :, :], axis=-1)
    a = symmetric_rotation_distance(rotations[:, None], labels.rotations[None, :])
    close = (d <= distance) & (a <= angle)
    cost = np.where(close, d / distance + a / angle, np.inf)
    best = np.argmin(cost, axis=1)
    return np.isfinite(cost[np.arange(M), best]) & labels.success[best]
