"""Training data and loops of the learned detectors: the NGS patch dataset made on the fly
from engine scenes, the training loop, checkpoints with their cards."""
