"""Typed records of the dataset's JSON files (``scene.json``, ``manifest.json``): the one
definition both the writer and the reader use. ``to_json`` gives the dict that is written
(key order fixed, floats exact); ``from_json`` checks a dict read back and names the field
that is missing or malformed.

Frames and units as in :mod:`perception.dataset.format`: poses are 4x4 [m], X_WO object O in
the world W, X_WC camera C in W; K is 3x3 [px].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from perception.dataset.format import (
    FORMAT_VERSION,
    LABELS_FILE,
    DatasetFormatError,
    matrix,
)

T = TypeVar("T")


def json_matrix(X: np.ndarray) -> list[list[float]]:
    """A matrix as nested lists of Python floats (shortest round-trip repr in JSON)."""
    return [[float(v) for v in row] for row in np.asarray(X, dtype=float)]


def _field(data: dict, key: str, convert: Callable[[Any], T], where: str) -> T:
    """``convert(data[key])``; a DatasetFormatError naming ``where`` and the field if the key
    is missing or the value does not convert."""
    if not isinstance(data, dict):
        raise DatasetFormatError(f"{where} must be a JSON object, got {type(data).__name__}")
    if key not in data:
        raise DatasetFormatError(f"{where} lacks field {key!r}")
    try:
        return convert(data[key])
    except DatasetFormatError:
        raise
    except (TypeError, ValueError, AttributeError) as e:
        raise DatasetFormatError(f"{where}: field {key!r} is malformed ({e})") from None


def _optional_str(v: Any) -> str | None:
    return None if v is None else str(v)


@dataclasses.dataclass(frozen=True)
class ObjectRecord:
    """One object of a scene; ``X_WO`` is 4x4 [m], ``dimensions`` in m, ``mass`` in kg."""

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

    def to_json(self) -> dict:
        return {
            "object_id": int(self.object_id),
            "name": self.name,
            "category": self.category,
            "X_WO": json_matrix(self.X_WO),
            "dimensions": {str(a): float(b) for a, b in self.dimensions.items()},
            "mass": float(self.mass),
            "friction": float(self.friction),
            "lost": bool(self.lost),
            "mesh": self.mesh_file,
            "num_labels": int(self.num_labels),
            "outcomes": self.outcomes_file,
        }

    @classmethod
    def from_json(cls, d: dict, where: str) -> ObjectRecord:
        return cls(
            object_id=_field(d, "object_id", int, where),
            name=_field(d, "name", str, where),
            category=_field(d, "category", str, where),
            X_WO=_field(d, "X_WO", lambda v: matrix(v, (4, 4), f"{where} X_WO"), where),
            dimensions=_field(
                d, "dimensions", lambda v: {str(k): float(x) for k, x in v.items()}, where
            ),
            mass=_field(d, "mass", float, where),
            friction=_field(d, "friction", float, where),
            lost=_field(d, "lost", bool, where),
            num_labels=_field(d, "num_labels", int, where),
            mesh_file=_field(d, "mesh", str, where),
            outcomes_file=_optional_str(d.get("outcomes")),
        )


@dataclasses.dataclass(frozen=True)
class ViewRecord:
    """One rendered view's metadata; its images are files beside ``scene.json`` (the reader's
    ``SceneDataset.frame`` loads them as an ``RgbdFrame``).

    ``kind``: ``fixed`` (a scene camera) or ``random`` (a hemisphere view); ``depth_noise``:
    whether the stored depth has simulated sensor noise.
    """

    view_id: int
    camera: str
    kind: str
    K: np.ndarray
    width: int
    height: int
    X_WC: np.ndarray
    depth_noise: bool
    rgb_file: str
    depth_file: str
    mask_file: str

    def to_json(self) -> dict:
        return {
            "view_id": int(self.view_id),
            "camera": self.camera,
            "kind": self.kind,
            "K": json_matrix(self.K),
            "width": int(self.width),
            "height": int(self.height),
            "X_WC": json_matrix(self.X_WC),
            "depth_noise": bool(self.depth_noise),
            "rgb": self.rgb_file,
            "depth": self.depth_file,
            "mask": self.mask_file,
        }

    @classmethod
    def from_json(cls, d: dict, where: str) -> ViewRecord:
        return cls(
            view_id=_field(d, "view_id", int, where),
            camera=_field(d, "camera", str, where),
            kind=_field(d, "kind", str, where),
            K=_field(d, "K", lambda v: matrix(v, (3, 3), f"{where} K"), where),
            width=_field(d, "width", int, where),
            height=_field(d, "height", int, where),
            X_WC=_field(d, "X_WC", lambda v: matrix(v, (4, 4), f"{where} X_WC"), where),
            depth_noise=_field(d, "depth_noise", bool, where),
            rgb_file=_field(d, "rgb", str, where),
            depth_file=_field(d, "depth", str, where),
            mask_file=_field(d, "mask", str, where),
        )

    def __repr__(self) -> str:
        return f"ViewRecord(view_id={self.view_id}, camera={self.camera!r}, kind={self.kind!r})"


@dataclasses.dataclass(frozen=True)
class LabelsRecord:
    """The scene's label file and counts: ``count`` kept, ``sampled`` before the scene filter,
    ``dropped_table`` / ``dropped_objects`` removed for colliding with the table / others."""

    count: int
    sampled: int = 0
    dropped_table: int = 0
    dropped_objects: int = 0
    file: str = LABELS_FILE
    frame: str = "world"

    def to_json(self) -> dict:
        return {
            "file": self.file,
            "frame": self.frame,
            "count": int(self.count),
            "sampled": int(self.sampled),
            "dropped_table": int(self.dropped_table),
            "dropped_objects": int(self.dropped_objects),
        }

    @classmethod
    def from_json(cls, d: dict, where: str) -> LabelsRecord:
        return cls(
            count=_field(d, "count", int, where),
            sampled=int(d.get("sampled", 0)),
            dropped_table=int(d.get("dropped_table", 0)),
            dropped_objects=int(d.get("dropped_objects", 0)),
            file=str(d.get("file", LABELS_FILE)),
            frame=str(d.get("frame", "world")),
        )


@dataclasses.dataclass(frozen=True)
class SettleRecord:
    """How the drop went: all at rest, simulated time [s], last max speed [m/s], lost names."""

    settled: bool
    time_s: float
    max_speed_m_per_s: float
    lost: tuple[str, ...] = ()

    def to_json(self) -> dict:
        return {
            "settled": bool(self.settled),
            "time_s": float(self.time_s),
            "max_speed_m_per_s": float(self.max_speed_m_per_s),
            "lost": list(self.lost),
        }

    @classmethod
    def from_json(cls, d: dict, where: str) -> SettleRecord:
        return cls(
            settled=_field(d, "settled", bool, where),
            time_s=_field(d, "time_s", float, where),
            max_speed_m_per_s=_field(d, "max_speed_m_per_s", float, where),
            lost=tuple(str(n) for n in d.get("lost", [])),
        )


@dataclasses.dataclass(frozen=True)
class SceneRecord:
    """A scene's ``scene.json``: objects, views, labels and settle report; ``path`` is the
    scene folder when read from disk (not part of the JSON)."""

    index: int
    name: str
    scenario_seed: int
    objects: tuple[ObjectRecord, ...]
    views: tuple[ViewRecord, ...]
    labels: LabelsRecord
    settle: SettleRecord
    format_version: int = FORMAT_VERSION
    path: Path | None = dataclasses.field(default=None, compare=False)

    @property
    def num_labels(self) -> int:
        """Labels kept in the scene (all objects)."""
        return self.labels.count

    def to_json(self) -> dict:
        return {
            "format_version": int(self.format_version),
            "index": int(self.index),
            "name": self.name,
            "scenario_seed": int(self.scenario_seed),
            "objects": [o.to_json() for o in self.objects],
            "views": [v.to_json() for v in self.views],
            "labels": self.labels.to_json(),
            "settle": self.settle.to_json(),
        }

    @classmethod
    def from_json(cls, d: dict, where: str, path: Path | None = None) -> SceneRecord:
        version = _field(d, "format_version", int, where)
        if not 1 <= version <= FORMAT_VERSION:
            raise DatasetFormatError(
                f"{where} has format_version {version}; valid: 1 to {FORMAT_VERSION}"
            )
        objects = tuple(
            ObjectRecord.from_json(o, f"{where} objects[{k}]")
            for k, o in enumerate(_field(d, "objects", list, where))
        )
        for k, o in enumerate(objects):
            if o.object_id != k:
                raise DatasetFormatError(
                    f"{where}: objects[{k}] has object_id {o.object_id}; object ids must be "
                    "0, 1, ... in list order"
                )
        views = tuple(
            ViewRecord.from_json(v, f"{where} views[{k}]")
            for k, v in enumerate(_field(d, "views", list, where))
        )
        return cls(
            index=_field(d, "index", int, where),
            name=str(d.get("name", "")),
            scenario_seed=int(d.get("scenario_seed", -1)),
            objects=objects,
            views=views,
            labels=LabelsRecord.from_json(_field(d, "labels", dict, where), f"{where} labels"),
            settle=SettleRecord.from_json(
                d.get("settle", {"settled": True, "time_s": 0.0, "max_speed_m_per_s": 0.0}),
                f"{where} settle",
            ),
            format_version=version,
            path=path,
        )


@dataclasses.dataclass(frozen=True)
class FileEntry:
    """One file of a scene folder in its manifest: size [bytes] and SHA-256 (hex)."""

    bytes: int
    sha256: str


@dataclasses.dataclass(frozen=True)
class ManifestRecord:
    """``manifest.json``: every other file of the scene folder, by name."""

    files: dict[str, FileEntry]

    def to_json(self) -> dict:
        return {
            "files": {
                n: {"bytes": e.bytes, "sha256": e.sha256} for n, e in sorted(self.files.items())
            }
        }

    @classmethod
    def from_json(cls, d: dict, where: str) -> ManifestRecord:
        files = _field(d, "files", dict, where)
        return cls(
            {
                str(n): FileEntry(
                    _field(e, "bytes", int, f"{where} {n}"),
                    _field(e, "sha256", str, f"{where} {n}"),
                )
                for n, e in files.items()
            }
        )
