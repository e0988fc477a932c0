"""``gpnet``: the Grasp Proposal Network on one RGBD frame, per object.

Per detection (camera frame C and world W, metres):

1. the frame's cloud (``perception.cloud``: support plane removed, clusters); with a
   ``mask``, only its points; the ``max_objects`` largest clusters of at least
   ``min_object_points`` points are the objects (with ``centers``: those holding a point
   within ``CENTRE_RADIUS`` of one);
2. each object's points in the network frame (W's axes, the origin at their mean), drawn to
   ``points`` points, all objects in one batch;
3. the backbone; ``contacts`` contact points per object by farthest-point sampling; the
   proposals (contact, anchor) with the anchor within reach of the contact
   (``anchors.proposals``);
4. the validity header: proposals below ``validity_threshold`` are dropped; the regression
   header gives each remaining proposal its centre and pitch; the confidence header scores
   the regressed grasp (its sigmoid is the score);
5. graspnetAPI grasps (``encoding.grasps_from``, the width from the contact's distance plus
   ``width_clearance``) in C;
6. each grasp's depth: the deepest of ``depths`` at which its gripper passes the
   post-processing's checks (the network places the closing line, not the fingertips);
   grasps that pass at no depth are dropped *before* the NMS, so that a colliding best
   grasp does not suppress a free neighbour;
7. per object NMS (``nms_distance``, ``nms_angle_deg``: the paper's 40 mm and 60 degrees)
   in confidence order;
8. the shared post-processing against the whole cloud (collision with the obstacles and the
   plane, occlusion, top k).

The weights come from a checkpoint (``checkpoint``; empty: the shipped
``models/checkpoints/gpnet.safetensors``); without one the detector cannot be built and says
so.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from perception.cloud import in_mask, prepare_cloud
from perception.detectors.base import StageTimer, StageTimings, check_inputs, empty_grasps
from perception.detectors.blas import one_blas_thread
from perception.detectors.checkpoints import load_network
from perception.detectors.gpnet.anchors import anchor_reach, proposals
from perception.detectors.gpnet.config import GPNetConfig, GPNetDetectorConfig, shipped_checkpoint
from perception.detectors.gpnet.encoding import grasps_from
from perception.detectors.gpnet.network import GPNet
from perception.detectors.gpnet.ops import farthest_point_sample
from perception.detectors.postprocess import PostprocessCounts, postprocess, rejections
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec, robotiq_2f85
from perception.grasps.gripper_geometry import GripperBoxModel
from perception.grasps.nms import nms_indices

#: With caller centres, an object is one with a point within this of a centre [m].
CENTRE_RADIUS = 0.03


def load_gpnet(path: str | Path) -> tuple[GPNet, dict]:
    """The network of a gpnet checkpoint (eval mode) and its card."""
    return load_network(path, "gpnet", "GPNet", GPNetConfig, GPNet)


class GPNetDetector:
    """The ``gpnet`` detector (module docstring)."""

    name = "gpnet"

    def __init__(
        self,
        config: GPNetDetectorConfig | None = None,
        gripper: GripperSpec | None = None,
        box_model: GripperBoxModel | None = None,
    ) -> None:
        self.config = config or GPNetDetectorConfig()
        self.gripper = gripper or robotiq_2f85()
        self.box_model = box_model
        path = Path(self.config.checkpoint) if self.config.checkpoint else shipped_checkpoint()
        if not path.is_file():
            raise InvalidParameterError(
                f"no gpnet checkpoint at {str(path)!r}: train one (pickstation train gpnet ...) "
                "and give it as checkpoint, or use the antipodal detector"
            )
        self.net, self.card = load_gpnet(path)
        self.checkpoint = path
        self.reach = anchor_reach(
            0.5 * self.gripper.max_opening, self.net.config.resolution, self.net.config.side
        )
        if self.config.threads:  # once, here: torch's thread count is process-wide
            torch.set_num_threads(self.config.threads)
        self._timings = StageTimings()
        self.last_counts: PostprocessCounts | None = None
        self.last_objects = 0  # object clusters of the latest detection
        self.last_proposals = 0  # its proposals before the validity filter

    @property
    def last_timings(self) -> StageTimings:
        """Stage timings of the latest detection."""
        return self._timings

    def _objects(self, cloud, frame: RgbdFrame, mask, centers_C) -> list[np.ndarray]:
        """Point index arrays (into the cloud's points) of the objects, largest first."""
        cfg = self.config
        keep = np.ones(len(cloud.points), bool)
        if mask is not None and len(cloud.points):
            keep = in_mask(cloud.points, frame.K, mask)
        labels = cloud.clusters
        objs = []
        for k in np.unique(labels[keep & (labels >= 0)]):
            idx = np.flatnonzero(keep & (labels == k))
            if len(idx) >= cfg.min_object_points:
                objs.append(idx)
        if centers_C is not None:
            c = np.asarray(centers_C, float)
            objs = [
                o
                for o in objs
                if len(c)
                and np.min(np.linalg.norm(cloud.points[o][:, None] - c[None], axis=-1))
                <= CENTRE_RADIUS
            ]
        objs.sort(key=len, reverse=True)
        return objs[: cfg.max_objects]

    @one_blas_thread
    def detect(
        self,
        frame: RgbdFrame,
        *,
        centers: np.ndarray | None = None,
        mask: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> GraspSet:
        """Grasps in the camera frame, best first (see ``perception.detectors.base``)."""
        inputs = check_inputs(frame, centers, mask, rng)
        frame, mask, centers_C, rng = inputs.frame, inputs.mask, inputs.centers_C, inputs.rng
        cfg = self.config
        timer = StageTimer()
        with timer.stage("cloud"):
            cloud = prepare_cloud(frame, cfg.cloud, rng=rng)
            objs = self._objects(cloud, frame, mask, centers_C)
        self.last_objects, self.last_proposals = len(objs), 0
        if not objs:
            self._timings = timer.timings()
            self.last_counts = None
            return empty_grasps()
        X_WC = np.asarray(frame.X_WC, float)
        with timer.stage("objects"):
            xyz, origins = [], []
            for o in objs:
                p_W = cloud.points[o] @ X_WC[:3, :3].T + X_WC[:3, 3]
                origin = p_W.mean(axis=0)
                pick = rng.choice(len(p_W), cfg.points, replace=len(p_W) < cfg.points)
                xyz.append(p_W[pick] - origin)
                origins.append(origin)
            xyz_t = torch.tensor(np.stack(xyz), dtype=torch.float32)
        with timer.stage("network"), torch.inference_mode():
            start = torch.from_numpy(rng.integers(cfg.points, size=len(objs)))
            con = farthest_point_sample(xyz_t, min(cfg.contacts, cfg.points), start)
            cf = self.net.cloud_features(xyz_t, con)
            bs, cs_, as_ = [], [], []
            for b in range(len(objs)):
                ci, ai = proposals(xyz_t[b, con[b]], self.net.anchors, self.reach)
                bs.append(torch.full_like(ci, b))
                cs_.append(con[b, ci])
                as_.append(ai)
            bi, ci, ai = torch.cat(bs), torch.cat(cs_), torch.cat(as_)
            self.last_proposals = len(bi)
            validity, centre, cs = self.net.proposal_heads(cf, bi, ci, ai)
            ok = torch.sigmoid(validity) >= cfg.validity_threshold
            bi, ci, centre, cs = bi[ok], ci[ok], centre[ok], cs[ok]
            score = torch.sigmoid(self.net.confidence_logits(cf, bi, ci, centre, cs))
        with timer.stage("decode"):
            grasps, obj = self._decode(
                xyz_t.numpy(), np.asarray(origins), bi.numpy(), ci.numpy(),
                centre.numpy().astype(float), cs.numpy().astype(float),
                score.numpy().astype(float), X_WC,
            )  # fmt: skip
        with timer.stage("postprocess"):
            grasps, obj = self._fit_depths(grasps, obj, cloud, frame)
            grasps = self._nms(grasps, obj)
            grasps, counts = postprocess(
                grasps, cloud.obstacles, self.gripper, cfg.postprocess, self.box_model,
                plane=cloud.plane, frame=frame,
            )  # fmt: skip
        self.last_counts = counts
        self._timings = timer.timings()
        return grasps

    def _decode(self, xyz, origins, bi, ci, centre, cs, score, X_WC):
        """Camera-frame grasps of the kept proposals, best first, and the object (index into
        the batch) of each."""
        cfg = self.config
        contact_W = xyz[bi, ci].astype(float) + origins[bi]
        centre_W = centre + origins[bi]
        phi = np.arctan2(cs[:, 1], cs[:, 0])
        ok = np.linalg.norm(centre_W - contact_W, axis=1) > 1e-4
        contact_W, centre_W, phi, score, bi = (
            contact_W[ok],
            centre_W[ok],
            phi[ok],
            score[ok],
            bi[ok],
        )
        if len(bi) == 0:
            return empty_grasps(), bi
        d = max(cfg.depths)
        R, t, w = grasps_from(
            contact_W, centre_W, phi, depth=d, clearance=cfg.width_clearance,
            max_width=self.gripper.max_opening,
        )  # fmt: skip
        n = len(t)
        g_W = GraspSet(
            R, t, w, np.full(n, self.gripper.pad_width), np.full(n, d), score, np.full(n, -1),
            "world",
        )  # fmt: skip
        order = np.argsort(-score, kind="stable")
        return g_W[order].transformed(np.linalg.inv(X_WC), "camera"), bi[order]

    def _nms(self, grasps: GraspSet, obj: np.ndarray) -> GraspSet:
        """Per object NMS (``nms_distance``, ``nms_angle_deg``) on closing-line centres,
        best first."""
        cfg = self.config
        if len(grasps) == 0:
            return grasps
        keep = []
        for b in np.unique(obj):
            rows = np.flatnonzero(obj == b)
            sub = grasps[rows]
            centres = sub.translations + sub.depths[:, None] * sub.rotations[:, :, 0]
            k = nms_indices(sub, cfg.nms_distance, math.radians(cfg.nms_angle_deg), centres)
            keep.append(rows[k])
        return grasps[np.concatenate(keep)].sorted_by_score()

    def _fit_depths(self, grasps: GraspSet, obj: np.ndarray, cloud, frame: RgbdFrame):
        """``grasps`` (camera frame) each at the deepest of ``config.depths`` that the
        post-processing's checks pass, its closing line kept, and their objects; those that
        pass at no depth are dropped."""
        cfg = self.config
        if len(grasps) == 0:
            return grasps, obj
        pp = cfg.postprocess
        model = self.box_model or pp.box_model(self.gripper)
        a = grasps.rotations[:, :, 0]
        centre = grasps.translations + grasps.depths[:, None] * a
        depths = sorted(cfg.depths, reverse=True)
        chosen = np.full(len(grasps), -1)
        for k, d in enumerate(depths):
            todo = np.flatnonzero(chosen < 0)
            if not len(todo):
                break
            trial = _at_depths(grasps[todo], np.full(len(todo), d), centre[todo])
            bad, _ = rejections(trial, cloud.obstacles, model, pp, cloud.plane, frame)
            chosen[todo[~bad]] = k
        keep = chosen >= 0
        d = np.asarray(depths)[chosen[keep]]
        return _at_depths(grasps[keep], d, centre[keep]), obj[keep]


def _at_depths(grasps: GraspSet, depths: np.ndarray, centres: np.ndarray) -> GraspSet:
    """``grasps`` at ``depths`` (N,) [m] with their closing-line centres ``centres`` (N, 3)
    kept: t = centre - depth * approach."""
    R = grasps.rotations
    return GraspSet(
        R, centres - depths[:, None] * R[:, :, 0], grasps.widths, grasps.heights, depths,
        grasps.scores, grasps.object_ids, grasps.frame,
    )  # fmt: skip
