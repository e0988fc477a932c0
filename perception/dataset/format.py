"""The on-disk scene dataset format (version 1) and its lazy reader.

A scene dataset is what the grasp data engine (``station.datagen``) writes and what the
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
      manifest.json              written last: every other file's size and SHA-256; a scene
                                 is finished when it is there and every file matches it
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
version 1 is the first. ``manifest.json`` came later as an addition old readers ignore (so
the version stayed); a scene written before it has none, reads as before, and a resumed
generator redoes it.

The records (:mod:`perception.dataset.records`) are the one definition of these JSON files:
the generator writes them with :class:`perception.dataset.writer.SceneWriter` and
:class:`perception.dataset.reader.SceneDataset` reads them back.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from perception.errors import PerceptionError

FORMAT_NAME = "pickstation.scene_dataset"
FORMAT_VERSION = 1
DATASET_FILE = "dataset.json"
SCENE_FILE = "scene.json"
LABELS_FILE = "labels_world.npy"
MANIFEST_FILE = "manifest.json"
BACKGROUND_ID = -1
"""Instance-mask value of pixels that show no dataset object."""


class DatasetFormatError(PerceptionError, ValueError):
    """A dataset folder, file or field does not follow the scene dataset format."""


# ---------------------------------------------------------------------------- file names
def scene_dir_name(index: int) -> str:
    """Folder name of scene ``index``: ``scene_000042``."""
    return f"scene_{int(index):06d}"


def mesh_file_name(object_id: int) -> str:
    """File of object ``object_id``'s mesh (vertices and faces in O)."""
    return f"object_{int(object_id):03d}_mesh.npz"


def outcomes_file_name(object_id: int) -> str:
    """File of object ``object_id``'s simulated label outcomes."""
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
    """An RGB PNG as HxWx3 uint8."""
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
    """A mask written by :func:`write_mask_png` as HxW int16."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise DatasetFormatError(
            f"{os.fspath(path)!r} must be a single-channel 16-bit PNG instance mask"
        )
    return img.view(np.int16)


def load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DatasetFormatError(f"{str(path)!r} is missing") from None
    except ValueError as e:
        raise DatasetFormatError(f"{str(path)!r} is not a plain numeric array: {e}") from None


def read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetFormatError(f"{str(path)!r} is missing") from None
    except json.JSONDecodeError as e:
        raise DatasetFormatError(f"{str(path)!r} is not valid JSON: {e}") from None


def matrix(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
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
