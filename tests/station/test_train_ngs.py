"""Training the ngs network and its grasp heatmap model end to end on a tiny engine dataset:
a run stopped after an epoch and resumed gives the same weights as one uninterrupted run (CPU
determinism), a changed config is refused, the outputs are written, and the trained
checkpoints drive the detector."""

import json

import numpy as np
import pytest
import torch

from perception.detectors import load_detector_config, make_detector
from perception.detectors.checkpoints import load_checkpoint
from perception.detectors.ngs.heatmap import GHMNetConfig
from perception.detectors.ngs.network import NGSNetConfig
from perception.errors import InvalidParameterError
from perception.training.ghm_train import GHMTrainConfig, train_ghm
from perception.training.ngs_data import NGSDataConfig, NGSViewDataset
from perception.training.ngs_train import NGSTrainConfig, train_ngs
from station.datagen import generate_dataset, load_datagen_config

DATA = """
num_scenes: 2
objects_per_scene: 2
settle_time: 1.0
image_size: [160, 120]
views: {count: 1}
labels: {per_object: 16, num_contact_samples: 80, num_rotations: 4, depths: [0.01, 0.02]}
seed: 3
"""


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("ngs") / "data"
    summary = generate_dataset(load_datagen_config(text=DATA), out, workers=1, progress=False)
    assert summary.failed == [], summary.text()
    return out


def _config(epochs):
    return NGSTrainConfig(
        net=NGSNetConfig(stem=8, widths=[8, 16, 16, 32], head=32),
        data=NGSDataConfig(patches_per_view=8, val_share=0.5),
        epochs=epochs,
        views_per_batch=1,
        loader_workers=0,
        shift_epochs=1,
    )


def test_views_become_patches_with_targets(data):
    ds = NGSViewDataset(str(data), NGSDataConfig(patches_per_view=16), split="all")
    b = ds[0]
    assert b.patches.shape == (16, 6, 64, 64)
    assert b.targets.anchor_pos.shape == (16, 49) and b.targets.theta_pos.shape == (16, 6)
    again = ds[0]
    assert torch.equal(b.patches, again.patches)  # the same epoch and item: the same draw
    ds.set_epoch(1, ds.gammas, ds.betas)
    assert not torch.equal(b.patches, ds[0].patches)  # another epoch: other draws
    with pytest.raises(InvalidParameterError, match="fewer than data.scenes"):
        NGSViewDataset(str(data), NGSDataConfig(scenes=5))


def test_a_run_writes_its_outputs_and_refuses_another_config(data, tmp_path):
    train_ngs(_config(2), data, tmp_path / "whole", progress=False, log=lambda m: None)
    for name in (
        "ngs.safetensors",
        "ngs.json",
        "metrics.json",
        "loss.png",
        "last_optimizer.safetensors",
    ):
        assert (tmp_path / "whole" / name).is_file()
    history = json.loads((tmp_path / "whole" / "metrics.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2]
    assert all(np.isfinite(h["train"]["total"]) for h in history)
    card = json.loads((tmp_path / "whole" / "ngs.json").read_text())
    assert card["architecture"]["network"] == "NGSNet" and card["metrics"]["epochs"] == 2
    assert len(card["anchors"]["gamma"]) == 7 and card["data"]["num_scenes"] == 2
    with pytest.raises(InvalidParameterError, match="another config"):
        train_ngs(_config(3), data, tmp_path / "whole", progress=False, log=lambda m: None)


def _interrupted_then_resumed(train, config, out, monkeypatch):
    """Run ``train`` into ``out``, stopped (KeyboardInterrupt) right after its first epoch's
    state is saved, then rerun it: the resumed run's final checkpoint."""
    import perception.detectors.checkpoints as module

    calls = {"n": 0}
    real = module.save_checkpoint

    def stop_after_first_epoch(path, tensors, card):
        written = real(path, tensors, card)
        if path.name == "last.safetensors":
            calls["n"] += 1
            if calls["n"] == 1:
                raise KeyboardInterrupt
        return written

    monkeypatch.setattr(module, "save_checkpoint", stop_after_first_epoch)
    with pytest.raises(KeyboardInterrupt):
        train(config, out, progress=False, log=lambda m: None)
    monkeypatch.setattr(module, "save_checkpoint", real)
    return train(config, out, progress=False, log=lambda m: None)


def test_an_interrupted_run_resumes_to_the_same_weights(data, tmp_path, monkeypatch):
    whole = train_ngs(_config(2), data, tmp_path / "a", progress=False, log=lambda m: None)
    resumed = _interrupted_then_resumed(
        lambda c, o, **kw: train_ngs(c, data, o, **kw), _config(2), tmp_path / "b", monkeypatch
    )
    a, _ = load_checkpoint(whole, "ngs")
    b, _ = load_checkpoint(resumed, "ngs")
    assert all(torch.equal(a[k], b[k]) for k in a)


def _ghm_config(epochs):
    return GHMTrainConfig(
        net=GHMNetConfig(widths=[4, 8], downsample=4), epochs=epochs, batch_size=1, val_share=0.5
    )


def test_a_ghm_run_resumes_to_the_same_weights_and_writes_its_outputs(data, tmp_path, monkeypatch):
    whole = train_ghm(_ghm_config(2), data, tmp_path / "a", progress=False, log=lambda m: None)
    for name in ("ghm.json", "metrics.json", "loss.png", "last_optimizer.safetensors"):
        assert (tmp_path / "a" / name).is_file()
    history = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2]
    assert all(0 <= h["peak_precision"] <= 1 and np.isfinite(h["val_loss"]) for h in history)
    resumed = _interrupted_then_resumed(
        lambda c, o, **kw: train_ghm(c, data, o, **kw), _ghm_config(2), tmp_path / "b", monkeypatch
    )
    a, _ = load_checkpoint(whole, "ghm")
    b, _ = load_checkpoint(resumed, "ghm")
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(InvalidParameterError, match="another config"):
        train_ghm(_ghm_config(3), data, tmp_path / "b", progress=False, log=lambda m: None)


def test_label_centres_give_more_patches_a_label(data):
    def share(label_share):
        cfg = NGSDataConfig(patches_per_view=64, label_share=label_share)
        ds = NGSViewDataset(str(data), cfg, split="all")
        return np.mean([float(ds[k].targets.has_label.float().mean()) for k in range(len(ds))])

    lab, uniform = share(0.6), share(0.0)
    assert lab > 3 * uniform and lab > uniform + 0.05
    with pytest.raises(InvalidParameterError, match="background_share \\+ label_share"):
        NGSDataConfig(background_share=0.5, label_share=0.5)


def test_the_trained_checkpoints_drive_the_detector(data, tmp_path):
    path = train_ngs(_config(1), data, tmp_path / "t", progress=False, log=lambda m: None)
    ghm = train_ghm(_ghm_config(1), data, tmp_path / "h", progress=False, log=lambda m: None)
    text = f"{{checkpoint: '{path}', heatmap_checkpoint: '{ghm}', heatmap_min_prob: 0.0}}"
    det = make_detector("ngs", load_detector_config("ngs", text=text))
    from perception.dataset import SceneDataset

    frame = SceneDataset(data).frame(0, 0)
    g = det.detect(frame, rng=np.random.default_rng(0))
    assert g.frame == "camera" and np.all(np.isfinite(g.translations))
