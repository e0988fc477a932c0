"""Training GPNet end to end on a tiny engine dataset of singulated objects with simulated
outcomes: the samples are in the network frame with their targets, a run stopped after an
epoch and resumed gives the same weights as one uninterrupted run (CPU determinism), a
changed config is refused, data without outcomes is refused, the CLI writes its outputs, and
the trained checkpoint drives the detector."""

import json

import numpy as np
import pytest
import torch

from perception.dataset import SceneDataset
from perception.detectors import load_detector_config, make_detector
from perception.detectors.checkpoints import load_checkpoint
from perception.detectors.gpnet.config import GPNetConfig
from perception.errors import InvalidParameterError
from perception.training.gpnet_data import GPNetDataConfig, GPNetDataset
from perception.training.gpnet_train import GPNetTrainConfig, train_gpnet
from station.cli.main import main
from station.datagen import generate_dataset, load_datagen_config

DATA = """
num_scenes: 2
objects_per_scene: 1
categories: [cuboid, bottle]
settle_time: 1.0
image_size: [320, 240]
views: {count: 2, distance: [0.45, 0.6]}
labels: {per_object: 24, num_contact_samples: 80, num_rotations: 4, depths: [0.01, 0.02]}
simulate_outcomes: true
seed: 5
"""


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("gpnet") / "data"
    summary = generate_dataset(load_datagen_config(text=DATA), out, workers=1, progress=False)
    assert summary.failed == [], summary.text()
    return out


def _config(epochs: int) -> GPNetTrainConfig:
    return GPNetTrainConfig(
        net=GPNetConfig(resolution=5, features=16, pool_width=16, hidden=16),
        data=GPNetDataConfig(val_share=0.5, min_points=50, positives=16),
        epochs=epochs,
        clouds_per_batch=2,
    )


def test_samples_are_centred_clouds_with_targets(data):
    cfg = _config(1)
    ds = GPNetDataset(str(data), cfg.net, cfg.data, split="train", max_half_width=0.0425)
    assert len(ds) >= 1
    s = ds.samples[0]
    np.testing.assert_allclose(s.points.mean(axis=0), 0.0, atol=1e-9)
    assert len(s.labels) > 0 and s.labels.success.dtype == bool
    assert s.inside.shape == (125,) and s.inside.any() and not s.inside.all()
    item = ds[0]
    assert item["xyz"].shape == (1024, 3)
    assert item["positive"].any() and (~item["positive"]).any()
    assert np.array_equal(ds[0]["xyz"], item["xyz"])  # the same epoch and item: the same draw
    ds.set_epoch(1)
    assert not np.array_equal(ds[0]["xyz"], item["xyz"])


@pytest.mark.slow
def test_a_resumed_run_equals_an_uninterrupted_one_and_drives_the_detector(
    data, tmp_path, monkeypatch
):
    import perception.detectors.checkpoints as module

    straight = train_gpnet(_config(2), data, tmp_path / "a", progress=False, log=lambda m: None)
    real = module.save_checkpoint

    def stop_after_first_epoch(path, tensors, card):
        written = real(path, tensors, card)
        if path.name == "last.safetensors":
            raise KeyboardInterrupt
        return written

    monkeypatch.setattr(module, "save_checkpoint", stop_after_first_epoch)
    with pytest.raises(KeyboardInterrupt):
        train_gpnet(_config(2), data, tmp_path / "b", progress=False, log=lambda m: None)
    monkeypatch.setattr(module, "save_checkpoint", real)
    with pytest.raises(InvalidParameterError, match="another config"):
        train_gpnet(_config(3), data, tmp_path / "b", progress=False, log=lambda m: None)
    resumed = train_gpnet(_config(2), data, tmp_path / "b", progress=False, log=lambda m: None)
    a, card_a = load_checkpoint(straight, "gpnet")
    b, _ = load_checkpoint(resumed, "gpnet")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert [m["epoch"] for m in metrics] == [1, 2]
    assert set(metrics[-1]["val"]) >= {"validity_accuracy", "centre_error_mm_median"}
    assert (tmp_path / "a" / "loss.png").stat().st_size > 0
    assert card_a["architecture"]["network"] == "GPNet" and card_a["data"]["train_samples"] > 0
    det = make_detector(
        "gpnet", load_detector_config("gpnet", text=f"{{checkpoint: '{straight}'}}")
    )
    frame = SceneDataset(str(data)).frame(0, 0)
    g = det.detect(frame, rng=np.random.default_rng(0))
    assert g.frame == "camera" and np.all(g.widths <= det.gripper.max_opening + 1e-12)


@pytest.mark.slow
def test_data_without_outcomes_is_refused_and_the_cli_trains(data, tmp_path):
    bare = tmp_path / "bare"
    text = DATA.replace("simulate_outcomes: true", "simulate_outcomes: false")
    text = text.replace("num_scenes: 2", "num_scenes: 1")
    generate_dataset(load_datagen_config(text=text), bare, workers=1, progress=False)
    with pytest.raises(InvalidParameterError, match="simulate_outcomes"):
        train_gpnet(_config(1), bare, tmp_path / "x", progress=False, log=lambda m: None)
    out = tmp_path / "cli"
    code = main(
        ["train", "gpnet", "--data", str(data), "--out", str(out), "--quiet", "--config-text",
         "{epochs: 1, clouds_per_batch: 2, net: {resolution: 4, features: 8, pool_width: 8, "
         "hidden: 8}, data: {val_share: 0.5, min_points: 50, positives: 8}}"]
    )  # fmt: skip
    assert code == 0
    assert (out / "gpnet.safetensors").is_file() and (out / "gpnet.json").is_file()
