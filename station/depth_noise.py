"""A depth-noise model for simulated structured-light depth images."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from planning.system_lifetime import weak_callback
from station.scenario import DepthNoise


def apply_depth_noise(depth: np.ndarray, cfg: DepthNoise, rng: np.random.Generator) -> np.ndarray:
    """Noisy copy of an HxW depth image [m] (float32; 0, NaN or inf = invalid).

    Valid pixels get Gaussian noise with sigma = sigma_base + sigma_per_m2 * z^2; a random
    share ``dropout`` of pixels and, with probability ``edge_dropout``, pixels next to a
    depth jump above ``edge_jump`` become 0. Invalid input pixels come out as 0.
    """
    z = np.asarray(depth, dtype=np.float32)
    valid = np.isfinite(z) & (z > 0)
    out = np.where(valid, z, 0.0).astype(np.float32)
    sigma = cfg.sigma_base + cfg.sigma_per_m2 * out**2
    out = out + (rng.standard_normal(out.shape) * sigma).astype(np.float32)
    drop = rng.random(out.shape) < cfg.dropout
    if cfg.edge_dropout > 0:
        zf = np.where(valid, z, 0.0)
        jump = np.zeros(out.shape, dtype=bool)
        dx = np.abs(np.diff(zf, axis=1)) > cfg.edge_jump
        dy = np.abs(np.diff(zf, axis=0)) > cfg.edge_jump
        jump[:, 1:] |= dx
        jump[:, :-1] |= dx
        jump[1:, :] |= dy
        jump[:-1, :] |= dy
        drop |= jump & (rng.random(out.shape) < cfg.edge_dropout)
    out[drop | ~valid] = 0.0
    return out


class DepthNoiseSystem(LeafSystem):
    """Input ``depth_image`` (ImageDepth32F) -> output ``depth_image`` with noise.

    Deterministic: the noise at time t comes from a generator seeded by (seed, t in us).
    """

    __slots__ = ()  # see planning.system_lifetime: lets a deleted diagram be freed

    def __init__(self, width: int, height: int, cfg: DepthNoise, seed: int):
        super().__init__()
        self._cfg = cfg
        self._seed = int(seed)
        self.DeclareAbstractInputPort("depth_image", _image_value(width, height))
        self.DeclareAbstractOutputPort(
            "depth_image", lambda: _image_value(width, height), weak_callback(self._calc)
        )

    def _calc(self, context: Context, output) -> None:
        image = self.get_input_port(0).Eval(context)
        depth = np.asarray(image.data)[:, :, 0]
        rng = np.random.default_rng([self._seed, int(round(context.get_time() * 1e6))])
        noisy = apply_depth_noise(depth, self._cfg, rng)
        out = output.get_mutable_value()
        out.resize(image.width(), image.height())
        out.mutable_data[:, :, 0] = noisy


def _image_value(width: int, height: int):
    from pydrake.common.value import Value

    return Value(ImageDepth32F(width, height))
