"""``pickstation bench segment``: the object scores, and the command on one scene."""

import json

import numpy as np

from station.bench.segment import object_scores
from station.cli.main import main


def test_a_merged_segment_fails_clean_a_split_one_fails_whole():
    truth = np.r_[np.zeros(60, int), np.ones(40, int)]
    merged = np.zeros(100, int)
    s = object_scores(truth, merged)
    assert np.allclose(s, [[1.0, 0.6], [1.0, 0.4]])
    split = np.r_[np.zeros(30, int), np.ones(30, int), np.full(40, 2)]
    s = object_scores(truth, split)
    assert np.allclose(s, [[0.5, 1.0], [1.0, 1.0]])
    # noise only scores nothing; objects under the minimum are not scored
    assert np.allclose(object_scores(truth, np.full(100, -1)), [[0, 0], [0, 0]])
    assert object_scores(np.r_[np.zeros(5, int)], np.zeros(5, int)).shape == (0, 2)


def test_bench_segment_quick_scores_both_methods_on_one_scene(tmp_path):
    path = tmp_path / "segment.json"
    assert main(["bench", "segment", "--quick", "--json", str(path)]) == 0
    out = json.loads(path.read_text())
    assert out["scenes"] == [400]
    assert out["pipeline_uses"] == {"clusters": "dbscan", "segments": "convex"}
    for method in ("dbscan", "convex"):
        m = out["methods"][method]
        assert m["objects"] >= 3 and 0.0 <= m["good_rate"] <= 1.0
        assert m["median_cloud_ms"] > 0
    assert out["per_scene"][0]["convex"]["segments"] >= 1
