"""The ngs detector's mechanics with random weights: centres, scale with the gripper, and
checkpoints that are refused."""

import json

import numpy as np
import pytest
import torch
from synthetic_scenes import box_on_table, render

from perception.detectors import load_detector_config, make_detector
from perception.detectors.checkpoints import load_checkpoint, save_checkpoint
from perception.detectors.ngs.detector import NGSDetector, farthest_points
from perception.detectors.ngs.network import NGSNet, NGSNetConfig
from perception.errors import InvalidParameterError
from perception.grasps import robotiq_2f140


@pytest.fixture(scope="module")
def frame():
    return render([box_on_table(0.0, 0.0, 0.04, 0.05, 0.06)])


def _ngs(path, ghm=None, **kw):
    """The ngs config with checkpoint ``path``; heatmap centres from ``ghm``, else fps."""
    head = [f"checkpoint: '{path}'"]
    head.append(f"heatmap_checkpoint: '{ghm}'" if ghm else "centers: fps")
    text = "{" + ", ".join(head + [f"{k}: {v}" for k, v in kw.items()]) + "}"
    return load_detector_config("ngs", text=text)


def test_patches_at_the_given_centres_and_timed_stages(frame, tiny_ngs_checkpoint):
    det = make_detector("ngs", _ngs(tiny_ngs_checkpoint, min_score=0.0))
    p, _ = frame.points_C(frame.labels == 0)
    g = det.detect(frame, centers=p[:5], rng=np.random.default_rng(0))
    stages = dict(det.last_timings.stages)
    assert set(stages) == {"cloud", "centers", "patches", "network", "decode", "postprocess"}
    assert det.last_counts.proposed == 5 * det.config.per_patch
    assert len(g) <= det.last_counts.proposed


def test_w_ref_follows_the_gripper(tiny_ngs_checkpoint):
    small = make_detector("ngs", _ngs(tiny_ngs_checkpoint))
    big = make_detector("ngs", _ngs(tiny_ngs_checkpoint), gripper=robotiq_2f140())
    assert small.w_ref == pytest.approx(2 * 0.085) and big.w_ref == pytest.approx(2 * 0.14)


def test_farthest_points_spread_out():
    rng = np.random.default_rng(0)
    pts = np.r_[rng.normal(0, 0.001, (500, 3)), [[1.0, 0, 0]], [[0, 1.0, 0]]]
    idx = farthest_points(pts, 3, rng)
    assert len(set(idx.tolist())) == 3 and {500, 501} <= set(idx.tolist())
    assert len(farthest_points(pts[:2], 5, rng)) == 2
    assert len(farthest_points(np.zeros((0, 3)), 5, rng)) == 0


def test_a_missing_checkpoint_says_what_to_do(tmp_path):
    with pytest.raises(InvalidParameterError, match="no ngs checkpoint at .*pickstation train ngs"):
        make_detector("ngs", _ngs(tmp_path / "none.safetensors"))


def test_a_pickle_is_refused(tmp_path):
    p = tmp_path / "weights.safetensors"
    torch.save({"a": torch.zeros(2)}, p)  # a zip/pickle under a safetensors name
    (tmp_path / "weights.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(InvalidParameterError, match="is not a safetensors file"):
        load_checkpoint(p, "ngs")
    pt = tmp_path / "weights.pt"
    torch.save({"a": torch.zeros(2)}, pt)
    with pytest.raises(InvalidParameterError, match="never loaded"):
        load_checkpoint(pt, "ngs")


def test_wrong_shapes_and_wrong_detector_are_refused(tmp_path, tiny_ngs_checkpoint):
    tensors, card = load_checkpoint(tiny_ngs_checkpoint, "ngs")
    card = {k: v for k, v in card.items() if k != "format"}
    big = NGSNet(NGSNetConfig(stem=8, widths=[8, 16, 16, 64], head=32))
    bad = save_checkpoint(tmp_path / "bad.safetensors", big.state_dict(), card)
    with pytest.raises(InvalidParameterError, match=r"has shape .* \(another architecture\?\)"):
        NGSDetector(_ngs(bad))
    other = save_checkpoint(tmp_path / "other.safetensors", tensors, {**card, "detector": "gpnet"})
    with pytest.raises(InvalidParameterError, match="is for detector 'gpnet', not 'ngs'"):
        load_checkpoint(other, "ngs")


def test_heatmap_centres_are_the_back_projected_peaks(
    frame, tiny_ngs_checkpoint, tiny_ghm_checkpoint
):
    det = make_detector("ngs", _ngs(tiny_ngs_checkpoint, tiny_ghm_checkpoint, min_score=0.0))
    ds = det.heatmap.downsample
    rows, cols = np.nonzero(frame.labels == 0)
    r, c = int(np.median(rows)), int(np.median(cols))
    prob = np.zeros((frame.height // ds, frame.width // ds), np.float32)
    prob[r // ds, c // ds] = 0.9  # one peak on the box
    det.heatmap.predict = lambda f: prob
    det.detect(frame, rng=np.random.default_rng(0))
    assert "heatmap" in dict(det.last_timings.stages)
    assert det.last_counts.proposed == det.config.per_patch  # one centre
    centres = det.heatmap_centers(frame)
    pr, pc = (r // ds) * ds + ds // 2, (c // ds) * ds + ds // 2
    z = frame.depth[pr, pc]
    K = frame.K
    expect = [(pc - K[0, 2]) * z / K[0, 0], (pr - K[1, 2]) * z / K[1, 1], z]
    np.testing.assert_allclose(centres, [expect], atol=1e-9)
    prob[:] = 0.0  # no peak above min_prob: no centres, no grasps, no error
    assert len(det.detect(frame, rng=np.random.default_rng(0))) == 0


def test_a_missing_heatmap_checkpoint_says_what_to_do(tmp_path, tiny_ngs_checkpoint):
    with pytest.raises(InvalidParameterError, match="pickstation train ghm .* or set centers: fps"):
        make_detector("ngs", _ngs(tiny_ngs_checkpoint, tmp_path / "none.safetensors"))
    with pytest.raises(InvalidParameterError, match="centers must be one of heatmap, fps"):
        load_detector_config("ngs", text="{centers: grid}")


def test_the_centre_depth_offset_comes_from_the_card_unless_given(tiny_ngs_checkpoint):
    assert make_detector("ngs", _ngs(tiny_ngs_checkpoint)).center_depth_offset == 0.0
    det = make_detector("ngs", _ngs(tiny_ngs_checkpoint, center_depth_offset=0.01))
    assert det.center_depth_offset == 0.01
    with pytest.raises(InvalidParameterError, match="center_depth_offset must be a finite"):
        _ngs(tiny_ngs_checkpoint, center_depth_offset=".nan")
