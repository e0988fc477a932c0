"""The scene dataset format and reader, on a dataset written by hand (no station needed).

The hand-made scene: one 4 x 6 x 8 cm box (object 0) on the table at a known pose, seen
by a camera straight above it whose depth and mask are computed analytically.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import pytest
import trimesh

from perception.dataset import (
    BACKGROUND_ID,
    DATASET_FILE,
    FORMAT_NAME,
    FORMAT_VERSION,
    LABELS_FILE,
    MANIFEST_FILE,
    SCENE_FILE,
    DatasetFormatError,
    SceneDataset,
    SceneRecord,
    SceneWriter,
    check_scene,
    depth_to_points,
    invert_rigid,
    mesh_file_name,
    outcomes_file_name,
    read_mask_png,
    read_rgb_png,
    scene_dir_name,
    view_file_names,
    write_mask_png,
    write_npy,
    write_npz,
    write_rgb_png,
)
from perception.grasps.grasp_set import GraspSet

W, H = 80, 60
K = np.array([[70.0, 0.0, 39.5], [0.0, 70.0, 29.5], [0.0, 0.0, 1.0]])
BOX = (0.04, 0.06, 0.08)


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _random_grasps(rng: np.random.Generator, n: int, object_id: int) -> GraspSet:
    from scipy.spatial.transform import Rotation

    X = np.tile(np.eye(4), (n, 1, 1))
    X[:, :3, :3] = Rotation.random(n, random_state=rng.integers(2**31)).as_matrix()
    X[:, :3, 3] = rng.uniform(-0.1, 0.1, (n, 3))
    return GraspSet.from_matrices(
        X, rng.uniform(0.01, 0.08, n), frame="world", scores=rng.random(n), object_ids=object_id
    )


def write_hand_made_dataset(root, with_outcomes: bool = True) -> dict:
    """A one-scene dataset: a box at X_WO seen from above. Returns the ground truth."""
    rng = np.random.default_rng(0)
    X_WO = np.eye(4)
    X_WO[:3, :3] = _rot_z(0.3)
    X_WO[:3, 3] = [0.5, 0.02, 0.0]
    # Camera 0.6 m above the table looking down: C's z = -W's z, x = W's x, y = -W's y.
    X_WC = np.eye(4)
    X_WC[:3, :3] = np.diag([1.0, -1.0, -1.0])
    X_WC[:3, 3] = [0.5, 0.0, 0.6]
    mesh = trimesh.creation.box(BOX)
    mesh.apply_translation([0, 0, BOX[2] / 2])
    # Analytic depth: the box top (z = 0.08) where the pixel ray hits it, else the table.
    rows, cols = np.mgrid[0:H, 0:W]
    ray = np.stack([(cols - K[0, 2]) / K[0, 0], (rows - K[1, 2]) / K[1, 1], np.ones_like(cols)], -1)
    d_top = 0.6 - BOX[2]
    p_W_top = ray * d_top @ X_WC[:3, :3].T + X_WC[:3, 3]
    p_O = (p_W_top - X_WO[:3, 3]) @ X_WO[:3, :3]  # R^T (p - t)
    on_box = (np.abs(p_O[..., 0]) < BOX[0] / 2) & (np.abs(p_O[..., 1]) < BOX[1] / 2)
    depth = np.where(on_box, d_top, 0.6).astype(np.float32)
    depth[0, 0] = 0.0  # one invalid pixel
    mask = np.where(on_box, 0, BACKGROUND_ID).astype(np.int16)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    labels = _random_grasps(rng, 7, 0)
    outcomes = rng.random(7) < 0.5

    (root / DATASET_FILE).write_text(
        json.dumps(
            {
                "format": FORMAT_NAME,
                "format_version": FORMAT_VERSION,
                "generator": {"module": "hand", "config": {}},
                "seed": 0,
                "num_scenes": 1,
                "counts": {"scenes": 1, "labels": 7, "views": 1},
            }
        )
    )
    d = root / scene_dir_name(0)
    d.mkdir()
    write_npy(d / LABELS_FILE, labels.to_graspnet_array())
    write_npz(d / mesh_file_name(0), vertices=mesh.vertices, faces=mesh.faces.astype(np.int64))
    if with_outcomes:
        write_npy(d / outcomes_file_name(0), outcomes)
    files = view_file_names(0)
    write_rgb_png(d / files["rgb"], rgb)
    write_npy(d / files["depth"], depth)
    write_mask_png(d / files["mask"], mask)
    meta = {
        "format_version": FORMAT_VERSION,
        "index": 0,
        "name": d.name,
        "scenario_seed": 0,
        "objects": [
            {
                "object_id": 0,
                "name": "box_0",
                "category": "cuboid",
                "X_WO": X_WO.tolist(),
                "dimensions": dict(zip("xyz", BOX, strict=True)),
                "mass": 0.1,
                "friction": 0.6,
                "lost": False,
                "mesh": mesh_file_name(0),
                "num_labels": 7,
                "outcomes": outcomes_file_name(0) if with_outcomes else None,
            }
        ],
        "views": [
            {
                "view_id": 0,
                "camera": "top",
                "kind": "fixed",
                "K": K.tolist(),
                "width": W,
                "height": H,
                "X_WC": X_WC.tolist(),
                "depth_noise": False,
                **files,
            }
        ],
        "labels": {"file": LABELS_FILE, "frame": "world", "count": 7},
        "settle": {"settled": True, "time_s": 1.0, "max_speed_m_per_s": 0.0, "lost": []},
    }
    (d / SCENE_FILE).write_text(json.dumps(meta))
    return dict(
        X_WO=X_WO,
        X_WC=X_WC,
        mesh=mesh,
        depth=depth,
        mask=mask,
        rgb=rgb,
        labels=labels,
        outcomes=outcomes,
        on_box=on_box,
    )


@pytest.fixture
def hand_made(tmp_path):
    truth = write_hand_made_dataset(tmp_path)
    return SceneDataset(tmp_path), truth


def test_round_trip_of_every_array(hand_made):
    ds, truth = hand_made
    assert len(ds) == 1
    rec = ds.scene(0)
    assert rec.index == 0 and len(rec.objects) == 1 and len(rec.views) == 1
    v = rec.views[0]
    frame = ds.frame(0, 0)
    np.testing.assert_array_equal(frame.rgb, truth["rgb"])
    np.testing.assert_array_equal(frame.depth, truth["depth"])
    np.testing.assert_array_equal(frame.labels, truth["mask"])
    assert frame.labels.dtype == np.int16 and frame.depth.dtype == np.float32
    np.testing.assert_array_equal(v.X_WC, truth["X_WC"])
    np.testing.assert_array_equal(frame.X_WC, truth["X_WC"])
    np.testing.assert_array_equal(frame.K, K)
    assert frame.camera == v.camera == "top"
    np.testing.assert_array_equal(rec.objects[0].X_WO, truth["X_WO"])
    assert ds.labels_world(0).allclose(truth["labels"], atol=0)
    mesh = ds.object_mesh(0, 0)
    np.testing.assert_array_equal(mesh.vertices, truth["mesh"].vertices)
    np.testing.assert_array_equal(mesh.faces, truth["mesh"].faces)
    np.testing.assert_array_equal(ds.outcomes(0, 0), truth["outcomes"])


def test_images_load_only_as_frames(tmp_path):
    write_hand_made_dataset(tmp_path)
    (tmp_path / scene_dir_name(0) / view_file_names(0)["rgb"]).unlink()
    ds = SceneDataset(tmp_path)
    rec = ds.scene(0)  # metadata reads without any image
    assert rec.views[0].width == W
    with pytest.raises(DatasetFormatError, match="missing or not a readable PNG"):
        ds.frame(0, 0)


def test_camera_frame_labels_are_world_labels_transformed(hand_made):
    ds, truth = hand_made
    cam = ds.labels_in_camera(0, 0)
    assert cam.frame == "camera"
    X_CW = np.linalg.inv(truth["X_WC"])
    expected = np.einsum("ij,njk->nik", X_CW, truth["labels"].as_matrices())
    np.testing.assert_allclose(cam.as_matrices(), expected, rtol=0, atol=1e-9)
    # Lossless: widths, scores, ids untouched; back to the world within rounding.
    back = cam.transformed(truth["X_WC"], "world")
    assert back.allclose(truth["labels"], atol=1e-12)
    np.testing.assert_array_equal(cam.widths, truth["labels"].widths)


def test_object_samples_for_gpnet(hand_made):
    ds, truth = hand_made
    (s,) = ds.object_samples(0, 0)
    assert s.object_id == 0 and s.view_id == 0
    assert len(s.points_C) == int(truth["on_box"].sum())
    # The points lie on the box's top face, in the camera frame.
    p_O = (s.points_C @ s.X_CO[:3, :3]) - s.X_CO[:3, 3] @ s.X_CO[:3, :3]
    np.testing.assert_allclose(p_O[:, 2], BOX[2], atol=1e-6)
    assert np.all(np.abs(p_O[:, 0]) <= BOX[0] / 2 + 1e-6)
    np.testing.assert_allclose(s.X_CO, invert_rigid(truth["X_WC"]) @ truth["X_WO"], atol=1e-12)
    # Object-frame labels: X_OG = X_WO^-1 X_WG.
    expected = np.einsum("ij,njk->nik", np.linalg.inv(truth["X_WO"]), truth["labels"].as_matrices())
    assert s.labels_O.frame == "object"
    np.testing.assert_allclose(s.labels_O.as_matrices(), expected, atol=1e-9)
    np.testing.assert_array_equal(s.outcomes, truth["outcomes"])
    assert ds.object_samples(0, 0, min_points=10**6) == []


def test_outcomes_are_optional(tmp_path):
    write_hand_made_dataset(tmp_path, with_outcomes=False)
    ds = SceneDataset(tmp_path)
    assert ds.outcomes(0, 0) is None
    assert ds.object_samples(0, 0)[0].outcomes is None


def test_depth_to_points_skips_invalid_pixels():
    depth = np.array([[0.0, 1.0], [np.nan, 2.0]], dtype=np.float32)
    pts, px = depth_to_points(depth, np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1]]))
    np.testing.assert_array_equal(px, [[0, 1], [1, 1]])
    np.testing.assert_allclose(pts, [[1.0, 0.0, 1.0], [2.0, 2.0, 2.0]])


def test_mask_png_keeps_negative_ids(tmp_path):
    m = np.array([[-1, 0, 1], [32767, -32768, 5]], dtype=np.int16)
    write_mask_png(tmp_path / "m.png", m)
    out = read_mask_png(tmp_path / "m.png")
    assert out.dtype == np.int16
    np.testing.assert_array_equal(out, m)
    with pytest.raises(DatasetFormatError, match="HxW int16"):
        write_mask_png(tmp_path / "x.png", m.astype(np.int32))


def test_npz_is_byte_deterministic_and_loads(tmp_path):
    a = np.arange(12.0).reshape(4, 3)
    b = np.arange(6, dtype=np.int64).reshape(2, 3)
    write_npz(tmp_path / "1.npz", vertices=a, faces=b)
    write_npz(tmp_path / "2.npz", vertices=a, faces=b)
    digest = [hashlib.sha256((tmp_path / f"{i}.npz").read_bytes()).hexdigest() for i in (1, 2)]
    assert digest[0] == digest[1]
    with np.load(tmp_path / "1.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["vertices"], a)
        np.testing.assert_array_equal(z["faces"], b)


def test_rgb_png_round_trip(tmp_path):
    rgb = np.random.default_rng(1).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    write_rgb_png(tmp_path / "c.png", rgb)
    np.testing.assert_array_equal(read_rgb_png(tmp_path / "c.png"), rgb)


def test_bad_datasets_raise_format_errors(tmp_path):
    with pytest.raises(DatasetFormatError, match="not a folder"):
        SceneDataset(tmp_path / "nope")
    with pytest.raises(DatasetFormatError, match="dataset.json' is missing"):
        SceneDataset(tmp_path)
    write_hand_made_dataset(tmp_path)
    info = json.loads((tmp_path / DATASET_FILE).read_text())
    (tmp_path / DATASET_FILE).write_text(json.dumps({**info, "format_version": 99}))
    with pytest.raises(DatasetFormatError, match=f"versions 1 to {FORMAT_VERSION}"):
        SceneDataset(tmp_path)
    (tmp_path / DATASET_FILE).write_text(json.dumps({**info, "format": "other"}))
    with pytest.raises(DatasetFormatError, match="valid: 'pickstation.scene_dataset'"):
        SceneDataset(tmp_path)


def test_index_errors_say_the_valid_range(hand_made):
    ds, _ = hand_made
    with pytest.raises(IndexError, match="dataset of 1 scenes"):
        ds.scene(1)
    with pytest.raises(IndexError, match="views 0 to 0"):
        ds.labels_in_camera(0, 1)
    with pytest.raises(IndexError, match="objects 0 to 0"):
        ds.object_mesh(0, 3)
    with pytest.raises(DatasetFormatError, match="valid: object, world"):
        ds.labels_of_object(0, 0, frame="camera")


def test_wrong_outcome_length_is_an_error(hand_made, tmp_path):
    ds, _ = hand_made
    write_npy(tmp_path / scene_dir_name(0) / outcomes_file_name(0), np.zeros(3, bool))
    with pytest.raises(DatasetFormatError, match=r"must be \(7,\)"):
        ds.outcomes(0, 0)


def test_unfinished_scene_folders_are_not_listed(tmp_path):
    write_hand_made_dataset(tmp_path)
    (tmp_path / scene_dir_name(1)).mkdir()  # no scene.json: not finished
    (tmp_path / ".scene_000002.tmp-abc").mkdir()
    assert len(SceneDataset(tmp_path)) == 1


def _record_of_hand_made(tmp_path):
    tmp_path.mkdir(parents=True, exist_ok=True)
    write_hand_made_dataset(tmp_path)
    return SceneDataset(tmp_path), SceneDataset(tmp_path).scene(0)


def test_scene_record_json_round_trip(tmp_path):
    _, rec = _record_of_hand_made(tmp_path)
    again = SceneRecord.from_json(json.loads(json.dumps(rec.to_json())), "round trip")
    assert again.to_json() == rec.to_json()
    np.testing.assert_array_equal(again.objects[0].X_WO, rec.objects[0].X_WO)


def test_scene_record_names_a_missing_or_bad_field(tmp_path):
    _, rec = _record_of_hand_made(tmp_path)
    d = rec.to_json()
    del d["views"][0]["K"]
    with pytest.raises(DatasetFormatError, match=r"views\[0\] lacks field 'K'"):
        SceneRecord.from_json(d, "scene.json")
    d = rec.to_json()
    d["objects"][0]["X_WO"] = [[1, 0], [0, 1]]
    with pytest.raises(DatasetFormatError, match=r"objects\[0\].*X_WO"):
        SceneRecord.from_json(d, "scene.json")


def _write_with_writer(ds, rec, out):
    frame = ds.frame(0, 0)
    with SceneWriter(out, 0) as w:
        w.add_object_mesh(0, ds.object_mesh(0, 0).vertices, ds.object_mesh(0, 0).faces)
        w.add_labels(ds.labels_world(0))
        views = (w.add_view(0, frame, "fixed", False),)
        final = w.commit(dataclasses.replace(rec, views=views, path=None))
    return final


def test_writer_makes_a_checked_scene_and_the_reader_reads_it(tmp_path):
    ds, rec = _record_of_hand_made(tmp_path / "a")
    final = _write_with_writer(ds, rec, tmp_path / "b")
    assert check_scene(final).ok
    assert not list((tmp_path / "b").glob(".scene_*"))  # no temporary folder left
    (tmp_path / "b" / DATASET_FILE).write_text((tmp_path / "a" / DATASET_FILE).read_text())
    back = SceneDataset(tmp_path / "b")
    np.testing.assert_array_equal(back.frame(0, 0).depth, ds.frame(0, 0).depth)
    assert back.check(0).ok


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (lambda d: d.joinpath(view_file_names(0)["depth"]).write_bytes(b"x"), "bytes"),
        (lambda d: d.joinpath(LABELS_FILE).unlink(), "missing"),
        (lambda d: d.joinpath(MANIFEST_FILE).unlink(), "no manifest"),
        (lambda d: _flip_last_byte(d / view_file_names(0)["rgb"]), "SHA-256"),
    ],
)
def test_check_scene_catches_damage(tmp_path, damage, fragment):
    ds, rec = _record_of_hand_made(tmp_path / "a")
    final = _write_with_writer(ds, rec, tmp_path / "b")
    damage(final)
    check = check_scene(final)
    assert not check.ok and fragment in check.reason


def _flip_last_byte(path):
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_failing_writer_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError, match="boom"):
        with SceneWriter(tmp_path, 3) as w:
            w.add_outcomes(0, np.ones(2, bool))
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
