"""Held-out figures go into a checkpoint's card, and only the card's own detector's."""

import json

import pytest

from station.bench.detect import write_card
from station.errors import StationError


def _result():
    return {
        "device": "cpu",
        "torch_threads": 2,
        "frame": [640, 480],
        "sets": {"clutter": ["clutter seed 1000"]},
        "detectors": {
            "ngs": {
                "median_ms": 90.0,
                "clutter": {"scenes": 1, "success_at_10": 1.0},
                "reproduce": {"scene": "clutter seed 1000", "fc_ap": 0.3, "grasps": 12.0},
            },
            "antipodal": {"median_ms": 500.0, "clutter": {"scenes": 1, "success_at_10": 0.9}},
        },
    }


def test_the_card_gets_the_run_and_its_own_reproduction_figures(tmp_path):
    card = tmp_path / "ngs.json"
    card.write_text(json.dumps({"format": "pickstation-checkpoint-1", "detector": "ngs"}))
    out = write_card(card, _result())
    assert json.loads(card.read_text()) == out
    assert out["reproduce"] == {"scene": "clutter seed 1000", "fc_ap": 0.3, "grasps": 12.0}
    held = out["held_out"]["detectors"]
    assert set(held) == {"ngs", "antipodal"} and "reproduce" not in held["ngs"]
    assert held["antipodal"]["clutter"]["success_at_10"] == 0.9
    assert out["format"] == "pickstation-checkpoint-1"  # the rest of the card is kept


def test_a_card_for_a_detector_the_run_did_not_measure_is_refused(tmp_path):
    card = tmp_path / "gpnet.json"
    card.write_text(json.dumps({"detector": "gpnet"}))
    with pytest.raises(StationError, match="for detector 'gpnet', which this run did not"):
        write_card(card, _result())
