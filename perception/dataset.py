"""The on-disk scene dataset format (version 1) and its lazy reader.

A scene dataset is what the grasp data engine (``station.datagen.scenes``) writes and what the
detectors' training and the grasp evaluation read. It is plain arrays plus JSON, so any
language can read it; nothing is pickled. Layout::

  ROOT/
    dataset.json                 format name and version, generator config, seed, counts
    scene_000000/                one folder per scene, written atomically (temp + rename)
      scene.json                 objects, views, label counts, settle report (see below)
      labels_world.npy           (L, 17) float64 graspnetAPI rows in the world frame W
      object_000_mesh.npz        vertices (V, 3) float64 [m], faces (F, 3) int64, frame O
      object_000_outcomes.npy    optional (L_0,) bool: simulated outcome of object 0's labels
      view_000_rgb.png           HxWx3 uint8 RGB
      view_000_depth.npy         HxW float32 depth [m] along the camera z; 0 = invalid
      view_000_mask.png          HxW instance mask, 16-bit PNG of int16 values: object_id
                                 per pixel, -1 = background (table, robot, anything else)
    scene_000001/ ...

Frames and units (DESIGN.md): SI units; W world (z up, table top z = 0); O an object's
frame (``X_WO`` is O in W); C a camera (x right, y down, z forward, OpenCV/Drake; ``X_WC``).
Grasps follow graspnetAPI: rows ``[score, width, height, depth, R (9, row-major), t (3),
object_id]`` with R's columns = approach, closing, approach x closing. ``object_id`` is the
object's index in ``scene.json``'s ``objects`` list (0, 1, ...). Rows are grouped by object
in object_id order, and within an object in the order the generator kept them.

``dataset.json``::

  {"format": "pickstation.scene_dataset", "format_version": 1,
   "generator": {"module": ..., "config": {...}, "config_yaml": "..."},
   "seed": int, "num_scenes": requested scenes, "counts": {"scenes": written, "labels": ...,
   "views": ...}}

``scene.json``::

  {"format_version": 1, "index": i, "name": "scene_000000", "scenario_seed": int,
   "objects": [{"object_id": k, "name": str, "category": str, "X_WO": 4x4, "dimensions":
                {str: m}, "mass": kg, "friction": mu, "lost": bool, "mesh": file,
                "num_labels": L_k, "outcomes": file or null}],
   "views": [{"view_id": v, "camera": name, "kind": "fixed" | "random", "K": 3x3,
              "width": W, "height": H, "X_WC": 4x4, "depth_noise": bool,
              "rgb": file, "depth": file, "mask": file}],
   "labels": {"file": "labels_world.npy", "frame": "world", "count": L, "sampled": n,
              "dropped_table": n, "dropped_objects": n},
   "settle": {"settled": bool, "time_s": s, "max_speed_m_per_s": v, "lost": [names]}}

Poses in JSON are row-major 4x4 lists of float64 written with Python's shortest round-trip
repr, so they read back bit-exact. The instance mask and the meshes are for training and
evaluation only: a detector sees rgb, depth, K and X_WC, as from a real camera.

Format versions: readers accept ``format_version <= FORMAT_VERSION`` and refuse newer ones;
version 1 is the first.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import trimesh

from perception.errors import PerceptionError
from perception.grasps.grasp_set import GraspSet

FORMAT_NAME = "pickstation.scene_dataset"
FORMAT_VERSION = 1
DATASET_FILE = "dataset.json"
SCENE_FILE = "scene.json"
LABELS_FILE = "labels_world.npy"
BACKGROUND_ID = -1
"""Instance-mask value of pixels that show no dataset object."""


class DatasetFormatError(PerceptionError, ValueError):
    """A dataset folder, file or field does not follow the scene dataset format."""


# ---------------------------------------------------------------------------- file names
def scene_dir_name(index: int) -> str:
    """Folder name of scene ``index``: ``scene_000042``."""
    return f"scene_{int(index):06d}"


def mesh_file_name(object_id: int) -> str:
    return f"object_{int(object_id):03d}_mesh.npz"


def outcomes_file_name(object_id: int) -> str:
    return f"object_{int(object_id):03d}_outcomes.npy"


def view_file_names(view_id: int) -> dict[str, str]:
    """The rgb, depth and mask file names of view ``view_id``."""
    v = f"view_{int(view_id):03d}"
    return {"rgb": f"{v}_rgb.png", "depth": f"{v}_depth.npy", "mask": f"{v}_mask.png"}


# ---------------------------------------------------------------------------- codecs
def write_npy(path: str | os.PathLike[str], array: np.ndarray) -> None:
    """``numpy.save`` without pickle (byte-deterministic for equal arrays)."""
    np.save(path, np.ascontiguousarray(array), allow_pickle=False)


def write_npz(path: str | os.PathLike[str], **arrays: np.ndarray) -> None:
    """An uncompressed ``.npz`` that ``numpy.load`` reads, byte-deterministic: unlike
    ``numpy.savez`` it stamps every member with the same fixed date (1980-01-01)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as z:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            z.writestr(info, buf.getvalue())


def write_rgb_png(path: str | os.PathLike[str], rgb: np.ndarray) -> None:
    """An HxWx3 uint8 RGB image as PNG."""
    a = np.asarray(rgb)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise DatasetFormatError(f"rgb must be HxWx3 uint8, got {a.shape} {a.dtype}")
    if not cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(a), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")


def read_rgb_png(path: str | os.PathLike[str]) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetFormatError(f"{os.fspath(path)!r} is missing or not a readable PNG")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def write_mask_png(path: str | os.PathLike[str], mask: np.ndarray) -> None:
    """An HxW int16 instance mask as a 16-bit PNG of its two's-complement bit pattern
    (-1 is stored as 65535); :func:`read_mask_png` gives the int16 values back."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != np.int16:
        raise DatasetFormatError(f"a mask must be HxW int16, got {m.shape} {m.dtype}")
    if not cv2.imwrite(str(path), np.ascontiguousarray(m).view(np.uint16)):
        raise OSError(f"could not write {path}")


def read_mask_png(path: str | os.PathLike[str]) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise DatasetFormatError(
            f"{os.fspath(path)!r} must be a single-channel 16-bit PNG instance mask"
        )
    return img.view(np.int16)


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DatasetFormatError(f"{str(path)!r} is missing") from None
    except ValueError as e:
        raise DatasetFormatError(f"{str(path)!r} is not a plain numeric array: {e}") from None


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetFormatError(f"{str(path)!r} is missing") from None
    except json.JSONDecodeError as e:
        raise DatasetFormatError(f"{str(path)!r} is not valid JSON: {e}") from None


def _matrix(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise DatasetFormatError(f"{where} must have shape {shape}, got {a.shape}")
    return a


def invert_rigid(X: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 rigid transform (R^T, -R^T p), exact up to float64 rounding."""
    out = np.eye(4)
    R = X[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ X[:3, 3]
    return out


def depth_to_points(
    depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project valid depth pixels to 3-D points in the camera frame C [m].

    Args:
      depth: HxW depth along C's z [m]; 0 or non-finite = invalid.
      K: 3x3 pinhole intrinsics [px].
      mask: optional HxW bool, pixels to use.
    Returns:
      points (P, 3) float64 in C, and pixels (P, 2) int as (row, column).
    """
    z = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(ok)
    zz = z[rows, cols]
    x = (cols - K[0, 2]) * zz / K[0, 0]
    y = (rows - K[1, 2]) * zz / K[1, 1]
    return np.stack([x, y, zz], axis=1), np.stack([rows, cols], axis=1)


# ---------------------------------------------------------------------------- records
@dataclasses.dataclass(frozen=True)
class ObjectRecord:
    """One object of a scene as ``scene.json`` lists it; ``X_WO`` is 4x4 [m]."""

    object_id: int
    name: str
    category: str
    X_WO: np.ndarray
    dimensions: dict[str, float]
    mass: float
    friction: float
    lost: bool
    num_labels: int
    mesh_file: str
    outcomes_file: str | None


class ViewRecord:
    """One rendered view; the images load from disk on first access (then stay cached).

    Attributes: ``view_id``, ``camera`` (sensor name), ``kind`` (``fixed`` scene camera or
    ``random`` hemisphere view), ``K`` (3x3 [px]), ``width``, ``height``, ``X_WC`` (4x4,
    camera C in W), ``depth_noise`` (whether the depth has simulated sensor noise).
    """

    def __init__(self, scene_dir: Path, meta: dict) -> None:
        try:
            self.view_id = int(meta["view_id"])
            self.camera = str(meta["camera"])
            self.kind = str(meta["kind"])
            self.width = int(meta["width"])
            self.height = int(meta["height"])
            self.depth_noise = bool(meta["depth_noise"])
            self.K = _matrix(meta["K"], (3, 3), f"{scene_dir.name} view K")
            self.X_WC = _matrix(meta["X_WC"], (4, 4), f"{scene_dir.name} view X_WC")
            self._files = {k: scene_dir / meta[k] for k in ("rgb", "depth", "mask")}
        except KeyError as e:
            raise DatasetFormatError(f"{scene_dir / SCENE_FILE}: a view lacks field {e}") from None

    @functools.cached_property
    def rgb(self) -> np.ndarray:
        """HxWx3 uint8 RGB."""
        return read_rgb_png(self._files["rgb"])

    @functools.cached_property
    def depth(self) -> np.ndarray:
        """HxW float32 depth [m]; 0 = invalid."""
        return _load_npy(self._files["depth"])

    @functools.cached_property
    def mask(self) -> np.ndarray:
        """HxW int16 object_id per pixel, -1 background (training/evaluation only)."""
        return read_mask_png(self._files["mask"])

    def __repr__(self) -> str:
        return f"ViewRecord(view_id={self.view_id}, camera={self.camera!r}, kind={self.kind!r})"


@dataclasses.dataclass(frozen=True)
class SceneRecord:
    """A scene's metadata with its views (whose images load lazily)."""

    index: int
    path: Path
    objects: list[ObjectRecord]
    views: list[ViewRecord]
    num_labels: int
    meta: dict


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


# ---------------------------------------------------------------------------- reader
class SceneDataset:
    """Read a scene dataset folder lazily (nothing but ``dataset.json`` loads up front).

    Scenes are the finished scene folders (those with a ``scene.json``) in index order;
    ``scene(i)`` is the i-th of them, whatever its generator index (``SceneRecord.index``).
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetFormatError(f"dataset root {str(self.root)!r} is not a folder")
        self.info = _read_json(self.root / DATASET_FILE)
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
        meta = _read_json(d / SCENE_FILE)
        version = meta.get("format_version")
        if not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
            raise DatasetFormatError(
                f"{str(d / SCENE_FILE)!r} has format_version {version!r}; valid: 1 to "
                f"{FORMAT_VERSION}"
            )
        try:
            objects = [
                ObjectRecord(
                    object_id=int(o["object_id"]),
                    name=str(o["name"]),
                    category=str(o["category"]),
                    X_WO=_matrix(o["X_WO"], (4, 4), f"{d.name} object X_WO"),
                    dimensions={str(k): float(v) for k, v in o["dimensions"].items()},
                    mass=float(o["mass"]),
                    friction=float(o["friction"]),
                    lost=bool(o["lost"]),
                    num_labels=int(o["num_labels"]),
                    mesh_file=str(o["mesh"]),
                    outcomes_file=o.get("outcomes"),
                )
                for o in meta["objects"]
            ]
            views = [ViewRecord(d, v) for v in meta["views"]]
            num_labels = int(meta["labels"]["count"])
            index = int(meta["index"])
        except KeyError as e:
            raise DatasetFormatError(f"{str(d / SCENE_FILE)!r} lacks field {e}") from None
        for k, o in enumerate(objects):
            if o.object_id != k:
                raise DatasetFormatError(
                    f"{str(d / SCENE_FILE)!r}: objects[{k}] has object_id {o.object_id}; "
                    "object ids must be 0, 1, ... in list order"
                )
        return SceneRecord(index, d, objects, views, num_labels, meta)

    # ------------------------------------------------------------------ labels
    def labels_world(self, i: int) -> GraspSet:
        """All labels of scene i in the world frame (GraspSet frame ``world``)."""
        rec = self.scene(i)
        arr = _load_npy(rec.path / LABELS_FILE)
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
        out = _load_npy(rec.path / obj.outcomes_file)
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
        depth, mask = v.depth, v.mask
        X_CW = invert_rigid(v.X_WC)
        out = []
        for obj in rec.objects:
            pts, _ = depth_to_points(depth, v.K, mask == obj.object_id)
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
