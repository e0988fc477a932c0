"""The lazy reader of the scene dataset (format: :mod:`perception.dataset.format`)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import trimesh

from perception.dataset.format import (
    DATASET_FILE,
    FORMAT_NAME,
    FORMAT_VERSION,
    LABELS_FILE,
    SCENE_FILE,
    DatasetFormatError,
    invert_rigid,
    load_npy,
    read_json,
    read_mask_png,
    read_rgb_png,
)
from perception.dataset.records import ObjectRecord, SceneRecord, ViewRecord
from perception.dataset.writer import SceneCheck, check_scene
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet


@dataclasses.dataclass(frozen=True)
class ObjectSample:
    """What GPNet trains on: one object as one view sees it.

    Attributes:
      scene: scene index; view_id; object_id.
      points_C: (P, 3) partial point cloud of the object in the camera frame C [m], from the
        view's depth and instance mask.
      X_CO: 4x4 pose of the object frame O in C.
      labels_O: the object's labels in its object frame (GraspSet frame ``object``).
      outcomes: (L,) bool simulated outcome per label, or None when none were stored.
    """

    scene: int
    view_id: int
    object_id: int
    points_C: np.ndarray
    X_CO: np.ndarray
    labels_O: GraspSet
    outcomes: np.ndarray | None


def load_frame(scene_dir: Path, view: ViewRecord) -> RgbdFrame:
    """A stored view's images as an ``RgbdFrame`` (labels = the instance mask)."""
    return RgbdFrame(
        rgb=read_rgb_png(scene_dir / view.rgb_file),
        depth=load_npy(scene_dir / view.depth_file),
        K=view.K,
        X_WC=view.X_WC,
        camera=view.camera,
        labels=read_mask_png(scene_dir / view.mask_file),
    )


class SceneDataset:
    """Read a scene dataset folder lazily (nothing but ``dataset.json`` loads up front).

    Scenes are the finished scene folders (those with a ``scene.json``) in index order;
    ``scene(i)`` is the i-th of them, whatever its generator index (``SceneRecord.index``).
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetFormatError(f"dataset root {str(self.root)!r} is not a folder")
        self.info = read_json(self.root / DATASET_FILE)
        if self.info.get("format") != FORMAT_NAME:
            raise DatasetFormatError(
                f"{str(self.root / DATASET_FILE)!r} has format {self.info.get('format')!r}; "
                f"valid: {FORMAT_NAME!r}"
            )
        version = self.info.get("format_version")
        if not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
            raise DatasetFormatError(
                f"dataset format_version {version!r} is not supported; this reader reads "
                f"versions 1 to {FORMAT_VERSION}"
            )
        self._dirs = sorted(p.parent for p in self.root.glob(f"scene_{'[0-9]' * 6}/{SCENE_FILE}"))
        self._cache: dict[int, SceneRecord] = {}

    def __len__(self) -> int:
        return len(self._dirs)

    def _check_index(self, i: int) -> int:
        n = len(self)
        if not isinstance(i, (int, np.integer)) or not -n <= int(i) < n:
            raise IndexError(f"scene index {i!r} out of range for a dataset of {n} scenes")
        return int(i) % n

    def scene(self, i: int) -> SceneRecord:
        """The i-th finished scene's metadata; its views' images load on access."""
        i = self._check_index(i)
        if i not in self._cache:
            self._cache[i] = self._read_scene(self._dirs[i])
        return self._cache[i]

    def _read_scene(self, d: Path) -> SceneRecord:
        return SceneRecord.from_json(read_json(d / SCENE_FILE), str(d / SCENE_FILE), path=d)

    def check(self, i: int, verify_hashes: bool = True) -> SceneCheck:
        """Scene i's folder against its manifest (a scene written before manifests existed
        has none and fails the check)."""
        return check_scene(self.scene(i).path, verify_hashes)

    # ------------------------------------------------------------------ images
    def frame(self, i: int, view: int) -> RgbdFrame:
        """View ``view`` of scene i as an ``RgbdFrame`` (images read from disk on each call;
        ``labels`` is the int16 instance mask: object_id per pixel, -1 background)."""
        rec = self.scene(i)
        v = self._view(rec, view)
        return load_frame(rec.path, v)

    # ------------------------------------------------------------------ labels
    def labels_world(self, i: int) -> GraspSet:
        """All labels of scene i in the world frame (GraspSet frame ``world``)."""
        rec = self.scene(i)
        arr = load_npy(rec.path / LABELS_FILE)
        if arr.size == 0:
            return GraspSet.empty("world")
        return GraspSet.from_graspnet_array(arr, "world")

    def _view(self, rec: SceneRecord, view: int) -> ViewRecord:
        if not isinstance(view, (int, np.integer)) or not 0 <= int(view) < len(rec.views):
            raise IndexError(
                f"view {view!r} out of range: scene {rec.index} has views 0 to {len(rec.views) - 1}"
            )
        return rec.views[int(view)]

    def labels_in_camera(self, i: int, view: int) -> GraspSet:
        """Scene i's labels in the camera frame of ``view`` (frame ``camera``):
        X_CG = X_WC^-1 X_WG, exact up to float64 rounding."""
        rec = self.scene(i)
        v = self._view(rec, view)
        return self.labels_world(i).transformed(invert_rigid(v.X_WC), "camera")

    def labels_of_object(self, i: int, object_id: int, frame: str = "object") -> GraspSet:
        """One object's labels, in its object frame (``object``) or the world (``world``)."""
        rec = self.scene(i)
        obj = self._object(rec, object_id)
        world = self.labels_world(i)
        world = world[world.object_ids == obj.object_id]
        if frame == "world":
            return world
        if frame == "object":
            return world.transformed(invert_rigid(obj.X_WO), "object")
        raise DatasetFormatError(f"frame {frame!r} is not known; valid: object, world")

    def outcomes(self, i: int, object_id: int) -> np.ndarray | None:
        """(L_k,) bool simulated outcomes of an object's labels (its rows of the label
        array, in order), or None when the dataset stores none."""
        rec = self.scene(i)
        obj = self._object(rec, object_id)
        if obj.outcomes_file is None:
            return None
        out = load_npy(rec.path / obj.outcomes_file)
        if out.shape != (obj.num_labels,):
            raise DatasetFormatError(
                f"{obj.outcomes_file} has shape {out.shape}; it must be ({obj.num_labels},), "
                "one outcome per label of the object"
            )
        return out.astype(bool)

    # ------------------------------------------------------------------ geometry
    def _object(self, rec: SceneRecord, object_id: int) -> ObjectRecord:
        if not isinstance(object_id, (int, np.integer)) or not 0 <= object_id < len(rec.objects):
            raise IndexError(
                f"object_id {object_id!r} out of range: scene {rec.index} has objects 0 to "
                f"{len(rec.objects) - 1}"
            )
        return rec.objects[int(object_id)]

    def object_mesh(self, i: int, object_id: int) -> trimesh.Trimesh:
        """The object's surface mesh in its object frame O [m] (for collision and
        force-closure checks in evaluation)."""
        rec = self.scene(i)
        obj = self._object(rec, object_id)
        path = rec.path / obj.mesh_file
        try:
            with np.load(path, allow_pickle=False) as z:
                vertices, faces = z["vertices"], z["faces"]
        except FileNotFoundError:
            raise DatasetFormatError(f"{str(path)!r} is missing") from None
        except KeyError as e:
            raise DatasetFormatError(f"{str(path)!r} lacks array {e}") from None
        return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)

    def object_samples(self, i: int, view: int, min_points: int = 1) -> list[ObjectSample]:
        """Per-object samples of one view for GPNet: each object with at least
        ``min_points`` valid depth pixels in the instance mask."""
        rec = self.scene(i)
        v = self._view(rec, view)
        frame = load_frame(rec.path, v)
        X_CW = invert_rigid(v.X_WC)
        out = []
        for obj in rec.objects:
            pts, _ = frame.points_C(frame.labels == obj.object_id)
            if len(pts) < min_points:
                continue
            out.append(
                ObjectSample(
                    scene=rec.index,
                    view_id=v.view_id,
                    object_id=obj.object_id,
                    points_C=pts,
                    X_CO=X_CW @ obj.X_WO,
                    labels_O=self.labels_of_object(i, obj.object_id, "object"),
                    outcomes=self.outcomes(i, obj.object_id),
                )
            )
        return out

    def __repr__(self) -> str:
        return f"SceneDataset({str(self.root)!r}, scenes={len(self)})"
