"""The shipped checkpoints (ngs with its heatmap model, gpnet): safetensors with full cards,
small, loadable by default, held-out figures against the baseline in their cards, and a tiny
fixed set (held-out clutter seed 1000's frame) reproduces each card's figures."""

import json
import tempfile
from pathlib import Path

import pytest

from perception.detectors.checkpoints import load_checkpoint
from perception.detectors.gpnet.config import shipped_checkpoint as shipped_gpnet
from perception.detectors.ngs.config import SHIPPED_HEATMAP, shipped_checkpoint
from station.bench.detect import REPRODUCE_KEYS, reproduce
from station.detection import scenario_detector
from station.scenario import load_scenario

NGS = shipped_checkpoint()
GHM = shipped_checkpoint(SHIPPED_HEATMAP)
GPNET = shipped_gpnet()


@pytest.mark.parametrize(("path", "kind"), [(NGS, "ngs"), (GHM, "ghm"), (GPNET, "gpnet")])
def test_the_shipped_checkpoints_are_small_safetensors_with_cards(path, kind):
    assert path.is_file() and path.stat().st_size < 20 * 2**20
    tensors, card = load_checkpoint(path, kind)
    assert tensors
    for key in ("architecture", "training", "data", "git_commit", "metrics", "torch"):
        assert card.get(key) is not None, f"{path.name}'s card has no {key}"
    assert card["data"]["seed"] is not None and card["training"]["seed"] is not None
    assert card["data"]["num_scenes"] > 0


def test_the_ngs_card_holds_held_out_figures_against_the_baseline():
    card = json.loads(NGS.with_suffix(".json").read_text())
    held = card["held_out"]["detectors"]
    assert {"ngs", "antipodal"} <= set(held)
    for kind in ("clutter", "clutter_2f140", "singulated"):
        for key in ("success_at_10", "fc_ap", "collision_rate", "success_at_10_noise_2cm"):
            assert key in held["ngs"][kind], (kind, key)
    assert (
        card["heatmap"]["metrics"]["peak_precision"] > card["heatmap"]["metrics"]["fps_precision"]
    )


def test_the_gpnet_card_holds_held_out_figures_against_the_baseline():
    card = json.loads(GPNET.with_suffix(".json").read_text())
    held = card["held_out"]["detectors"]
    assert {"gpnet", "ngs", "antipodal"} <= set(held)
    for key in ("success_at_10", "rule_success_at_10", "coverage_at_10", "success_at_100"):
        assert key in held["gpnet"]["singulated"], key
    assert held["gpnet"]["objects_per_frame"] >= 1 and held["gpnet"]["median_ms_per_object"] > 0


@pytest.mark.parametrize(("path", "name"), [(NGS, "ngs"), (GPNET, "gpnet")])
def test_a_tiny_fixed_set_reproduces_the_cards_figures(path, name):
    card = json.loads(path.with_suffix(".json").read_text())
    want = card["reproduce"]
    base = load_scenario()
    detector = scenario_detector(base, name)  # the shipped weights, the default config
    with tempfile.TemporaryDirectory() as tmp:
        got = reproduce(base, detector, Path(tmp))
    assert got["scene"] == want["scene"]
    assert set(REPRODUCE_KEYS) <= set(got)
    assert got["grasps"] == pytest.approx(want["grasps"], abs=2)
    assert got["fc_ap"] == pytest.approx(want["fc_ap"], abs=0.02)
    assert got["collision_rate"] == pytest.approx(want["collision_rate"], abs=0.05)
