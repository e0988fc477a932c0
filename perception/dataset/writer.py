"""Writing one scene folder of the dataset atomically, with its manifest, and checking a
folder against its manifest.

A :class:`SceneWriter` writes every file into a hidden temporary sibling folder; ``commit``
writes ``scene.json``, then ``manifest.json`` (each file's size and SHA-256) and renames the
folder into place, replacing an unfinished one. A failure or an exception inside the ``with``
block removes the temporary folder, so a half-written scene never carries the final name.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from perception.dataset.format import (
    LABELS_FILE,
    MANIFEST_FILE,
    SCENE_FILE,
    mesh_file_name,
    outcomes_file_name,
    scene_dir_name,
    view_file_names,
    write_mask_png,
    write_npy,
    write_npz,
    write_rgb_png,
)
from perception.dataset.records import FileEntry, ManifestRecord, SceneRecord, ViewRecord
from perception.errors import PerceptionError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet

_CHUNK = 1 << 20


def file_entry(path: Path) -> FileEntry:
    """Size and SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return FileEntry(path.stat().st_size, h.hexdigest())


@dataclasses.dataclass(frozen=True)
class SceneCheck:
    """Whether a scene folder is complete: ``ok``, or the ``reason`` it is not."""

    ok: bool
    reason: str = ""


def check_scene(scene_dir: str | os.PathLike[str], verify_hashes: bool = True) -> SceneCheck:
    """Check a scene folder against its manifest: present, parseable, every listed file there
    with its size and (``verify_hashes``) its SHA-256, and ``scene.json`` among them."""
    d = Path(scene_dir)
    path = d / MANIFEST_FILE
    try:
        manifest = ManifestRecord.from_json(json.loads(path.read_text()), str(path))
    except FileNotFoundError:
        return SceneCheck(False, f"{d.name} has no {MANIFEST_FILE} (unfinished)")
    except (json.JSONDecodeError, PerceptionError) as e:
        return SceneCheck(False, f"{path} is unreadable: {e}")
    if SCENE_FILE not in manifest.files:
        return SceneCheck(False, f"{path} does not list {SCENE_FILE}")
    for name, entry in manifest.files.items():
        f = d / name
        if not f.is_file():
            return SceneCheck(False, f"{d.name}/{name} is missing")
        if f.stat().st_size != entry.bytes:
            return SceneCheck(
                False, f"{d.name}/{name} has {f.stat().st_size} bytes, manifest {entry.bytes}"
            )
        if verify_hashes and file_entry(f).sha256 != entry.sha256:
            return SceneCheck(False, f"{d.name}/{name} does not match its SHA-256")
    return SceneCheck(True)


class SceneWriter:
    """Writes scene ``index`` into ``out_dir/scene_<index>`` (see the module docstring).

    Use as a context manager; ``add_*`` write files and return their names, ``commit``
    finishes the folder.
    """

    def __init__(self, out_dir: str | os.PathLike[str], index: int) -> None:
        self.out_dir = Path(out_dir)
        self.final = self.out_dir / scene_dir_name(index)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        for stale in self.out_dir.glob(f".{self.final.name}.tmp-*"):
            shutil.rmtree(stale, ignore_errors=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.tmp-", dir=self.out_dir))
        self._committed = False

    def __enter__(self) -> SceneWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._committed:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def add_object_mesh(self, object_id: int, vertices: np.ndarray, faces: np.ndarray) -> str:
        """Object ``object_id``'s surface mesh in its frame O: (V, 3) [m], (F, 3) indices."""
        name = mesh_file_name(object_id)
        write_npz(
            self.tmp / name,
            vertices=np.asarray(vertices, dtype=np.float64),
            faces=np.asarray(faces, dtype=np.int64),
        )
        return name

    def add_outcomes(self, object_id: int, success: np.ndarray) -> str:
        """(L_k,) bool simulated outcomes of object ``object_id``'s labels."""
        name = outcomes_file_name(object_id)
        write_npy(self.tmp / name, np.asarray(success, dtype=bool))
        return name

    def add_labels(self, labels: GraspSet) -> str:
        """All labels of the scene, frame ``world``, as graspnetAPI rows."""
        write_npy(self.tmp / LABELS_FILE, labels.to_graspnet_array())
        return LABELS_FILE

    def add_view(self, view_id: int, frame: RgbdFrame, kind: str, depth_noise: bool) -> ViewRecord:
        """A view's images (``frame.labels`` is the int16 instance mask) and its record."""
        if frame.labels is None or frame.labels.dtype != np.int16:
            raise PerceptionError(
                "a dataset view needs frame.labels as the (H, W) int16 instance mask"
            )
        files = view_file_names(view_id)
        write_rgb_png(self.tmp / files["rgb"], frame.rgb)
        write_npy(self.tmp / files["depth"], frame.depth.astype(np.float32))
        write_mask_png(self.tmp / files["mask"], frame.labels)
        return ViewRecord(
            view_id=int(view_id),
            camera=frame.camera,
            kind=kind,
            K=frame.K,
            width=frame.width,
            height=frame.height,
            X_WC=frame.X_WC,
            depth_noise=bool(depth_noise),
            rgb_file=files["rgb"],
            depth_file=files["depth"],
            mask_file=files["mask"],
        )

    def commit(self, record: SceneRecord) -> Path:
        """Write ``scene.json`` and ``manifest.json`` and move the folder into place."""
        (self.tmp / SCENE_FILE).write_text(json.dumps(record.to_json(), indent=1) + "\n")
        files = {
            p.name: file_entry(p) for p in sorted(self.tmp.iterdir()) if p.name != MANIFEST_FILE
        }
        manifest = ManifestRecord(files).to_json()
        (self.tmp / MANIFEST_FILE).write_text(json.dumps(manifest, indent=1) + "\n")
        if self.final.exists():  # unfinished or failing its manifest: redone
            shutil.rmtree(self.final)
        self.tmp.chmod(0o755)  # mkdtemp makes it private
        os.rename(self.tmp, self.final)
        self._committed = True
        return self.final
