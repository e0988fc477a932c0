"""GPNet's training samples: one object as one view sees it, with its labels and targets.

From each stored view of a scene dataset (``pickstation datagen`` output, best with one
object per scene as ``docs/datagen_gpnet.yaml``), every object with at least ``min_points``
valid depth pixels gives a sample:

* its partial cloud in the network frame (W's axes, the origin at the mean of its points),
  drawn to exactly ``points`` points (without replacement when it has more, with when fewer);
* its labels (closing centres and rotations in the network frame, widths) and their
  simulated outcomes (labels without a stored outcome are taken as failures, unless
  ``require_outcomes`` refuses such data);
* which anchors lie inside the object's mesh (the pruning of section 4.1);
* per epoch, the proposal targets (``perception.detectors.gpnet.targets``): up to
  ``positives`` positives and positives x ``negative_ratio`` negatives (the paper feeds
  positives and negatives 3 : 7).

Draws come from ``numpy.random.default_rng([seed, epoch, item])``: an epoch is the same on
every run and differs between epochs. The last ``val_share`` of the scenes validate.
"""

import dataclasses
import math

import numpy as np
import torch

from perception.dataset import SceneDataset
from perception.dataset.format import invert_rigid
from perception.detectors.gpnet.anchors import anchor_reach, grid_anchors
from perception.detectors.gpnet.config import GPNetConfig
from perception.detectors.gpnet.targets import MAX_K, Labels, proposal_targets
from perception.errors import InvalidParameterError
from perception.grasps.mesh_query import MeshQuery


@dataclasses.dataclass
class GPNetDataConfig:
    """How the dataset's views become GPNet samples (module docstring; SI units).

    Attributes:
      points: points per cloud.
      min_points: objects with fewer valid pixels in a view are skipped.
      contact_tol: a label's contacts lie within this of its closing line [m].
      positives: positive proposals per sample and epoch (at most).
      negative_ratio: negatives per positive (the paper's 7 : 3).
      val_share: share of the scenes (the last ones) kept for validation.
      scenes: use the dataset's first this many scenes (0 = all).
      require_outcomes: refuse objects whose labels have no simulated outcomes.
    """

    points: int = 1024
    min_points: int = 100
    contact_tol: float = 0.003
    positives: int = 48
    negative_ratio: float = 7.0 / 3.0
    val_share: float = 0.15
    scenes: int = 0
    require_outcomes: bool = True

    def __post_init__(self) -> None:
        for name in ("points", "min_points", "positives"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidParameterError(
                    f"GPNetDataConfig.{name} must be an integer >= 1, got {v!r}"
                )
        if not (isinstance(self.scenes, int) and self.scenes >= 0):
            raise InvalidParameterError(
                f"GPNetDataConfig.scenes must be an integer >= 0, got {self.scenes!r}"
            )
        for name, lo, hi in (("contact_tol", 1e-6, 0.05), ("negative_ratio", 0.0, 100.0),
                             ("val_share", 0.0, 0.9)):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise InvalidParameterError(
                    f"GPNetDataConfig.{name} must be in [{lo}, {hi}], got {v!r}"
                )


@dataclasses.dataclass(frozen=True)
class ObjectCloud:
    """One sample before drawing: ``points`` (P, 3) in the network frame, ``origin_W`` (3,)
    (the network frame's origin in W), ``labels``, ``inside`` (A,) bool; where it came from."""

    points: np.ndarray
    origin_W: np.ndarray
    labels: Labels
    inside: np.ndarray
    scene: int
    view: int
    object_id: int


def object_clouds(
    data: SceneDataset,
    scenes: list[int],
    net: GPNetConfig,
    config: GPNetDataConfig,
) -> list[ObjectCloud]:
    """Every usable (scene, view, object) of ``scenes`` (module docstring)."""
    anchors = grid_anchors(net.resolution, net.side).double().numpy()
    out = []
    for i in scenes:
        rec = data.scene(i)
        meshes: dict[int, MeshQuery] = {}
        for v in range(len(rec.views)):
            X_WC = rec.views[v].X_WC
            for s in data.object_samples(i, v, min_points=config.min_points):
                if len(s.labels_O) == 0:
                    continue
                if s.outcomes is None and config.require_outcomes:
                    raise InvalidParameterError(
                        f"scene {i} object {s.object_id} has labels without simulated "
                        "outcomes; generate the data with simulate_outcomes: true "
                        "(docs/datagen_gpnet.yaml) or set data.require_outcomes: false"
                    )
                X_WO = X_WC @ s.X_CO
                p_W = s.points_C @ X_WC[:3, :3].T + X_WC[:3, 3]
                origin = p_W.mean(axis=0)
                g = s.labels_O
                c_O = g.translations + g.depths[:, None] * g.rotations[:, :, 0]
                centres = c_O @ X_WO[:3, :3].T + X_WO[:3, 3] - origin
                R = np.einsum("ij,njk->nik", X_WO[:3, :3], g.rotations)
                success = np.zeros(len(g), bool) if s.outcomes is None else s.outcomes.astype(bool)
                if s.object_id not in meshes:
                    meshes[s.object_id] = MeshQuery(data.object_mesh(i, s.object_id))
                X_OW = invert_rigid(X_WO)
                a_O = (anchors + origin) @ X_OW[:3, :3].T + X_OW[:3, 3]
                inside = meshes[s.object_id].contains(a_O)
                out.append(
                    ObjectCloud(
                        points=p_W - origin,
                        origin_W=origin,
                        labels=Labels(centres, R, g.widths.copy(), success),
                        inside=np.asarray(inside, bool),
                        scene=i,
                        view=v,
                        object_id=s.object_id,
                    )
                )
    return out


@dataclasses.dataclass
class GPNetBatch:
    """Stacked samples: ``xyz`` (B, N, 3) float32; proposals (M,) ``batch``, ``contact``,
    ``anchor``, ``positive``, ``offset`` (M, 3), ``phis`` / ``phi_mask`` (M, K); the labels of
    each sample for the confidence labels."""

    xyz: torch.Tensor
    batch: torch.Tensor
    contact: torch.Tensor
    anchor: torch.Tensor
    positive: torch.Tensor
    offset: torch.Tensor
    phis: torch.Tensor
    phi_mask: torch.Tensor
    labels: list[Labels]


class GPNetDataset(torch.utils.data.Dataset):
    """Samples of a scene dataset's split (module docstring); item k of epoch e is drawn
    from ``default_rng([seed, e, k])``."""

    def __init__(
        self,
        root: str,
        net: GPNetConfig,
        config: GPNetDataConfig,
        *,
        split: str,
        max_half_width: float,
        seed: int = 0,
    ) -> None:
        if split not in ("train", "val"):
            raise InvalidParameterError(f"split must be train or val, got {split!r}")
        data = SceneDataset(root)
        n = len(data) if config.scenes == 0 else config.scenes
        if n > len(data):
            raise InvalidParameterError(
                f"data.scenes is {config.scenes} but {root} holds {len(data)} finished scenes"
            )
        n_val = int(round(config.val_share * n)) if n > 1 else 0
        idx = list(range(n - n_val)) if split == "train" else list(range(n - n_val, n))
        self.net = net
        self.config = config
        self.seed = seed
        self.epoch = 0
        self.anchors = grid_anchors(net.resolution, net.side).double().numpy()
        self.reach = anchor_reach(max_half_width, net.resolution, net.side)
        self.samples = object_clouds(data, idx, net, config)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, k: int) -> dict:
        s = self.samples[k]
        cfg = self.config
        rng = np.random.default_rng([self.seed, self.epoch, k])
        P = len(s.points)
        pick = rng.choice(P, cfg.points, replace=P < cfg.points)
        pts = s.points[pick]
        negatives = int(round(cfg.positives * cfg.negative_ratio))
        t = proposal_targets(
            pts, s.labels, self.anchors, s.inside, resolution=self.net.resolution,
            side=self.net.side, reach=self.reach, tol=cfg.contact_tol, negatives=negatives,
            rng=rng,
        )  # fmt: skip
        pos = np.flatnonzero(t.positive)
        if len(pos) > cfg.positives:
            pos = rng.choice(pos, cfg.positives, replace=False)
        keep = np.concatenate([pos, np.flatnonzero(~t.positive)])
        return {
            "xyz": pts.astype(np.float32),
            "contact": t.contact[keep],
            "anchor": t.anchor[keep],
            "positive": t.positive[keep],
            "offset": t.offset[keep].astype(np.float32),
            "phis": t.phis[keep].astype(np.float32),
            "phi_mask": t.phi_mask[keep],
            "labels": s.labels,
        }


def collate(items: list[dict]) -> GPNetBatch:
    """Stack items of one cloud size into a :class:`GPNetBatch`."""
    cat = lambda key, dtype: torch.from_numpy(  # noqa: E731
        np.concatenate([it[key] for it in items]) if items else np.zeros(0)
    ).to(dtype)
    batch = np.concatenate([np.full(len(it["contact"]), b) for b, it in enumerate(items)])
    return GPNetBatch(
        xyz=torch.from_numpy(np.stack([it["xyz"] for it in items])),
        batch=torch.from_numpy(batch).long(),
        contact=cat("contact", torch.long),
        anchor=cat("anchor", torch.long),
        positive=cat("positive", torch.bool),
        offset=cat("offset", torch.float32).reshape(-1, 3),
        phis=cat("phis", torch.float32).reshape(-1, MAX_K),
        phi_mask=cat("phi_mask", torch.bool).reshape(-1, MAX_K),
        labels=[it["labels"] for it in items],
    )
