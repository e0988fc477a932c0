"""Shared fixtures: random grasp sets and simple meshes."""

from __future__ import annotations

import pytest
import trimesh


@pytest.fixture
def box_mesh() -> trimesh.Trimesh:
    """A 4 x 6 x 8 cm box resting on z = 0."""
    m = trimesh.creation.box((0.04, 0.06, 0.08))
    m.apply_translation([0.0, 0.0, 0.04])
    return m


@pytest.fixture
def cylinder_mesh() -> trimesh.Trimesh:
    """A cylinder of radius 2.5 cm and height 10 cm resting on z = 0."""
    m = trimesh.creation.cylinder(radius=0.025, height=0.10, sections=32)
    m.apply_translation([0.0, 0.0, 0.05])
    return m


@pytest.fixture(scope="session")
def tiny_ngs_checkpoint(tmp_path_factory):
    """A small NGSNet with random weights saved as a checkpoint (for the detector's mechanics,
    not its quality)."""
    import torch

    from perception.detectors.checkpoints import jsonable, save_checkpoint
    from perception.detectors.ngs.network import NGSNet, NGSNetConfig

    torch.manual_seed(0)
    cfg = NGSNetConfig(stem=8, widths=[8, 16, 16, 32], head=32)
    net = NGSNet(cfg)
    path = tmp_path_factory.mktemp("ngs") / "tiny.safetensors"
    card = {"detector": "ngs", "architecture": {"network": "NGSNet", **jsonable(cfg)}}
    return save_checkpoint(path, net.state_dict(), card)


@pytest.fixture(scope="session")
def tiny_gpnet_checkpoint(tmp_path_factory):
    """A small GPNet with random weights saved as a checkpoint (the detector's mechanics)."""
    import torch

    from perception.detectors.checkpoints import jsonable, save_checkpoint
    from perception.detectors.gpnet.config import GPNetConfig
    from perception.detectors.gpnet.network import GPNet

    torch.manual_seed(0)
    cfg = GPNetConfig(resolution=5, features=16, pool_width=16, hidden=16)
    net = GPNet(cfg)
    path = tmp_path_factory.mktemp("gpnet") / "tiny.safetensors"
    card = {"detector": "gpnet", "architecture": {"network": "GPNet", **jsonable(cfg)}}
    return save_checkpoint(path, net.state_dict(), card)


@pytest.fixture(scope="session")
def tiny_ghm_checkpoint(tmp_path_factory):
    """A small grasp heatmap model with random weights and a neutral output bias (so its
    heatmap has peaks), saved as a checkpoint."""
    import torch

    from perception.detectors.checkpoints import jsonable, save_checkpoint
    from perception.detectors.ngs.heatmap import GHMNet, GHMNetConfig

    torch.manual_seed(0)
    cfg = GHMNetConfig(widths=[4, 8], downsample=4)
    net = GHMNet(cfg)
    torch.nn.init.constant_(net.head.bias, 0.0)
    path = tmp_path_factory.mktemp("ghm") / "tiny.safetensors"
    card = {"detector": "ghm", "architecture": {"network": "GHMNet", **jsonable(cfg)}}
    return save_checkpoint(path, net.state_dict(), card)
