"""The ``gpnet`` detector (Grasp Proposal Networks). Its configs load without torch; the
network, the training targets and the detector live in the submodules (``network``,
``targets``, ``detector``), which import torch."""

from perception.detectors.gpnet.config import GPNetConfig, GPNetDetectorConfig

__all__ = ["GPNetConfig", "GPNetDetectorConfig"]
