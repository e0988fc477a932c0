"""``PerceptionSystem``: a grasp detector as a Drake ``LeafSystem``.

Input ports:
  * ``color_image``: Drake ``ImageRgba8U`` (what ``RgbdSensor`` gives);
  * ``depth_image``: Drake ``ImageDepth32F`` [m] (0, inf and NaN are invalid);
  * ``X_WC``: abstract ``RigidTransform``, the camera's pose in the world;
  * ``mask`` (optional): abstract (H, W) bool array, or None: sample grasp centres inside it;
  * ``centers`` (optional): abstract (K, 3) points in the camera frame or (K, 2) pixels.

Output ports:
  * ``grasps_W``: abstract :class:`~perception.grasps.GraspSet` in the world frame
    (``frame == "world"``), best first;
  * ``timings``: abstract :class:`~perception.detectors.StageTimings` of that detection;
  * ``detection_time``: 1-vector, the simulation time the detection saw [s] (NaN before the
    first detection in periodic mode).

Two modes:
  * on demand (``period`` None): evaluating an output runs the detector on the current
    inputs; Drake caches the result until an input changes;
  * periodic (``period`` > 0): a periodic unrestricted update at ``period`` [s] (first at
    ``offset``) runs the detector and stores the result in the system's state, which the
    outputs read; between updates they hold the last detection.

Randomness: detection k uses ``numpy.random.default_rng([seed, round(1e6 * t)])`` at its
simulation time t, so a simulation run twice gives the same grasps.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from perception.detectors.base import Detector, StageTimings
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps.grasp_set import GraspSet

WORLD_FRAME = "world"


@dataclasses.dataclass(frozen=True)
class Detection:
    """One detection as the system stores it: grasps in W, timings, the time it saw."""

    grasps_W: GraspSet
    timings: StageTimings
    time: float


def _empty_detection() -> Detection:
    return Detection(GraspSet.empty(WORLD_FRAME), StageTimings(), math.nan)


class PerceptionSystem(LeafSystem):
    """A detector on a camera's ports (see the module docstring)."""

    def __init__(
        self,
        detector: Detector,
        K: np.ndarray,
        *,
        camera: str = "camera",
        period: float | None = None,
        offset: float = 0.0,
        seed: int = 0,
    ) -> None:
        """``K``: the camera's 3x3 intrinsics [px]; ``camera``: its name in the frames."""
        super().__init__()
        if not isinstance(detector, Detector):
            raise InvalidParameterError(
                "PerceptionSystem needs a Detector (detect(frame, ...) -> GraspSet, name, "
                f"gripper, last_timings), got {type(detector).__name__}"
            )
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InvalidParameterError(f"K must be finite 3x3 intrinsics, got {K.tolist()}")
        if period is not None and not (math.isfinite(period) and period > 0):
            raise InvalidParameterError(
                f"period must be None (on demand) or a positive number of seconds, got {period!r}"
            )
        if not (math.isfinite(offset) and offset >= 0):
            raise InvalidParameterError(f"offset must be a time >= 0 [s], got {offset!r}")
        if not (isinstance(seed, int) and 0 <= seed < 2**32):
            raise InvalidParameterError(f"seed must be an integer in [0, 2**32), got {seed!r}")
        self._detector = detector
        self._K = K
        self._camera = camera
        self._seed = seed
        self._period = period
        self._color = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U())
        )
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F())
        )
        self._pose = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._mask = self.DeclareAbstractInputPort("mask", AbstractValue.Make(None))
        self._centers = self.DeclareAbstractInputPort("centers", AbstractValue.Make(None))
        model = AbstractValue.Make(_empty_detection())
        if period is None:
            tickets = {
                p.ticket()
                for p in (self._color, self._depth, self._pose, self._mask, self._centers)
            }
            self._cache = self.DeclareCacheEntry(
                "detection",
                ValueProducer(
                    allocate=model.Clone,
                    calc=lambda context, value: value.set_value(self._detect(context)),
                ),
                prerequisites_of_calc=tickets,
            )
            source = self._cached
        else:
            self._state = self.DeclareAbstractState(model)
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._update)
            source = self._stored
        self._source = source
        self.DeclareAbstractOutputPort(
            "grasps_W",
            lambda: AbstractValue.Make(GraspSet.empty(WORLD_FRAME)),
            lambda context, value: value.set_value(self._source(context).grasps_W),
        )
        self.DeclareAbstractOutputPort(
            "timings",
            lambda: AbstractValue.Make(StageTimings()),
            lambda context, value: value.set_value(self._source(context).timings),
        )
        self.DeclareVectorOutputPort(
            "detection_time",
            1,
            lambda context, out: out.SetAtIndex(0, self._source(context).time),
        )

    @property
    def detector(self) -> Detector:
        """The wrapped detector."""
        return self._detector

    def frame(self, context: Context) -> RgbdFrame:
        """The RGBD frame on the input ports now."""
        if not (self._color.HasValue(context) and self._depth.HasValue(context)):
            raise InvalidParameterError(
                "PerceptionSystem: connect color_image and depth_image (and X_WC) first"
            )
        color = self._color.Eval(context)
        depth = self._depth.Eval(context)
        rgb = np.array(color.data, copy=True)[:, :, :3]
        d = np.array(depth.data, copy=True)[:, :, 0].astype(np.float32)
        d = np.where(np.isfinite(d) & (d > 0), d, np.float32(0.0))
        X_WC = self._pose.Eval(context) if self._pose.HasValue(context) else RigidTransform()
        return RgbdFrame(rgb, d, self._K, X_WC.GetAsMatrix4(), camera=self._camera)

    def _optional(self, port, context: Context):
        return port.Eval(context) if port.HasValue(context) else None

    def _detect(self, context: Context) -> Detection:
        frame = self.frame(context)
        t = context.get_time()
        rng = np.random.default_rng([self._seed, int(round(1e6 * t))])
        grasps_C = self._detector.detect(
            frame,
            centers=self._optional(self._centers, context),
            mask=self._optional(self._mask, context),
            rng=rng,
        )
        grasps_W = grasps_C.transformed(frame.X_WC, WORLD_FRAME)
        return Detection(grasps_W, self._detector.last_timings, t)

    def _cached(self, context: Context) -> Detection:
        return self.get_cache_entry(self._cache.cache_index()).Eval(context)

    def _stored(self, context: Context) -> Detection:
        return context.get_abstract_state(self._state).get_value()

    def _update(self, context: Context, state) -> None:
        state.get_mutable_abstract_state(self._state).set_value(self._detect(context))
