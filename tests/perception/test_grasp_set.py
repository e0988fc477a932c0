from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from grasp_test_helpers import random_grasps
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from perception.errors import FrameMismatchError, InvalidGraspSetError, PerceptionError
from perception.grasps.grasp_set import GraspSet


def test_graspnet_array_layout_and_round_trip():
    g = random_grasps(50, seed=1)
    arr = g.to_graspnet_array()
    assert arr.shape == (50, 17) and arr.dtype == np.float64
    # Column layout [score, width, height, depth, R row-major, t, object_id].
    np.testing.assert_array_equal(arr[:, 0], g.scores)
    np.testing.assert_array_equal(arr[:, 1], g.widths)
    np.testing.assert_array_equal(arr[:, 2], g.heights)
    np.testing.assert_array_equal(arr[:, 3], g.depths)
    np.testing.assert_array_equal(arr[7, 4:7], g.rotations[7, 0, :])  # first row of R
    np.testing.assert_array_equal(arr[:, 13:16], g.translations)
    np.testing.assert_array_equal(arr[:, 16], g.object_ids)
    back = GraspSet.from_graspnet_array(arr, "camera")
    assert back.allclose(g, atol=1e-9)
    np.testing.assert_array_equal(back.to_graspnet_array(), arr)
    assert back.object_ids.dtype == np.int64


def test_npy_round_trip_is_plain_float_array(tmp_path):
    g = random_grasps(20, seed=2)
    path = tmp_path / "grasps.npy"
    g.save_npy(path)
    raw = np.load(path, allow_pickle=False)  # what graspnetAPI's GraspGroup.from_npy reads
    assert raw.dtype == np.float64 and raw.shape == (20, 17)
    back = GraspSet.load_npy(path, frame="camera")
    assert back.allclose(g, atol=1e-9)
    # A file written by graspnetAPI (np.save of its array) loads too, float32 included.
    np.save(tmp_path / "f32.npy", raw.astype(np.float32))
    g32 = GraspSet.load_npy(tmp_path / "f32.npy", "camera")
    assert g32.allclose(g, atol=1e-6)


def test_load_refuses_pickled_and_wrong_shapes(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(InvalidGraspSetError, match="not a plain numeric"):
        GraspSet.load_npy(tmp_path / "obj.npy", "camera")
    np.save(tmp_path / "bad.npy", np.zeros((3, 16)))
    with pytest.raises(InvalidGraspSetError, match=r"\(N, 17\)"):
        GraspSet.load_npy(tmp_path / "bad.npy", "camera")


def test_empty_round_trip(tmp_path):
    e = GraspSet.empty("world")
    assert len(e) == 0 and e.to_graspnet_array().shape == (0, 17)
    e.save_npy(tmp_path / "e.npy")
    assert len(GraspSet.load_npy(tmp_path / "e.npy", "world")) == 0


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("rotations", np.zeros((4, 3, 3)), "proper rotations"),
        ("rotations", np.tile(np.diag([1.0, 1.0, -1.0]), (4, 1, 1)), "det"),
        ("rotations", np.zeros((4, 3)), r"shape \(N, 3, 3\)"),
        ("translations", np.full((4, 3), np.nan), "finite"),
        ("widths", -np.ones(4), ">= 0"),
        ("heights", -np.ones(4), ">= 0"),
        ("scores", np.ones(5), "length"),
        ("object_ids", np.full(4, 0.5), "integers"),
        ("frame", "", "non-empty string"),
    ],
)
def test_validation_messages(field, value, match):
    g = random_grasps(4)
    with pytest.raises(InvalidGraspSetError, match=match) as info:
        dataclasses.replace(g, **{field: value})
    assert isinstance(info.value, PerceptionError) and isinstance(info.value, ValueError)


def test_small_float32_rotation_error_is_accepted():
    g = random_grasps(10)
    R32 = g.rotations.astype(np.float32).astype(np.float64)
    assert len(dataclasses.replace(g, rotations=R32)) == 10


def test_indexing_slicing_masks_and_arrays_are_read_only():
    g = random_grasps(10)
    assert len(g[3]) == 1 and np.array_equal(g[3].translations[0], g.translations[3])
    assert np.array_equal(g[-1].translations[0], g.translations[9])
    assert len(g[2:5]) == 3
    mask = g.scores > 0.5
    assert len(g[mask]) == int(mask.sum())
    assert np.array_equal(g[[4, 1]].scores, g.scores[[4, 1]])
    assert len(g[np.array([], dtype=int)]) == 0
    with pytest.raises(IndexError):
        g[10]
    with pytest.raises(IndexError):
        g[np.ones(3, dtype=bool)]
    with pytest.raises(ValueError):
        g.scores[0] = 1.0


def test_constructor_does_not_freeze_caller_arrays():
    g = random_grasps(3)
    scores = np.array([0.1, 0.2, 0.3])
    h = dataclasses.replace(g, scores=scores)
    assert scores.flags.writeable  # the caller's array is not frozen ...
    scores[0] = 5.0
    assert h.scores[0] == pytest.approx(0.1)  # ... and the set holds its own copy


def test_concatenate_sort_topk():
    a, b = random_grasps(5, 1), random_grasps(7, 2)
    c = GraspSet.concatenate([a, b])
    assert len(c) == 12 and np.array_equal(c.scores[5:], b.scores)
    s = c.sorted_by_score()
    assert np.all(np.diff(s.scores) <= 0)
    top = c.top_k(3)
    assert np.array_equal(top.scores, np.sort(c.scores)[::-1][:3])
    assert len(c.top_k(100)) == 12
    with pytest.raises(FrameMismatchError, match="different frames"):
        GraspSet.concatenate([a, random_grasps(2, frame="world")])
    assert len(GraspSet.concatenate([], frame="world")) == 0
    with pytest.raises(InvalidGraspSetError):
        GraspSet.concatenate([])
    with pytest.raises(InvalidGraspSetError):
        c.top_k(-1)


def test_transformed_and_matrices():
    g = random_grasps(30, seed=3, frame="camera")
    X_WC = np.eye(4)
    X_WC[:3, :3] = Rotation.from_euler("xyz", [0.3, -1.0, 2.0]).as_matrix()
    X_WC[:3, 3] = [0.5, -0.2, 1.0]
    w = g.transformed(X_WC, "world")
    assert w.frame == "world"
    np.testing.assert_allclose(w.as_matrices(), X_WC @ g.as_matrices(), atol=1e-12)
    back = w.transformed(np.linalg.inv(X_WC), "camera")
    assert back.allclose(g, atol=1e-9)
    np.testing.assert_array_equal(w.widths, g.widths)
    with pytest.raises(InvalidGraspSetError, match="4x4"):
        g.transformed(np.eye(3), "world")
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(InvalidGraspSetError, match="proper rotations"):
        g.transformed(bad, "world")


def test_from_matrices_broadcasts():
    g = random_grasps(4)
    h = GraspSet.from_matrices(g.as_matrices(), 0.05, frame="camera", scores=g.scores)
    np.testing.assert_allclose(h.rotations, g.rotations)
    assert np.all(h.widths == 0.05) and np.all(h.object_ids == -1)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(0, 30),
    seed=st.integers(0, 2**31),
    scale=st.floats(1e-3, 1e3),
)
def test_graspnet_round_trip_property(tmp_path_factory, n, seed, scale):
    g = random_grasps(n, seed=seed) if n else GraspSet.empty("camera")
    g = dataclasses.replace(g, translations=g.translations * scale)
    path = tmp_path_factory.mktemp("rt") / "g.npy"
    g.save_npy(path)
    back = GraspSet.load_npy(path, "camera")
    np.testing.assert_array_equal(back.to_graspnet_array(), g.to_graspnet_array())
    np.testing.assert_array_equal(back.as_matrices(), g.as_matrices())


def test_transformed_accepts_drake_rigid_transform():
    pydrake_math = pytest.importorskip("pydrake.math")
    X = pydrake_math.RigidTransform(
        pydrake_math.RollPitchYaw(0.1, 0.2, 0.3), np.array([1.0, 2.0, 3.0])
    )
    g = random_grasps(5)
    w = g.transformed(X, "world")
    np.testing.assert_allclose(w.as_matrices(), X.GetAsMatrix4() @ g.as_matrices(), atol=1e-12)
