"""``PerceptionSystem`` alone with fixed inputs: the frame it builds from Drake images, the
world-frame output, on-demand caching, periodic updates and the optional target inputs."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U
from synthetic_scenes import box_on_table, render

from perception.detectors import AntipodalDetector, StageTimer
from perception.errors import InvalidParameterError
from perception.grasps import GraspSet
from perception.system import PerceptionSystem


class Recorder:
    """A detector that returns one fixed camera-frame grasp and records its calls."""

    name = "recorder"

    def __init__(self):
        from perception.grasps import robotiq_2f85

        self.gripper = robotiq_2f85()
        self.calls = []
        X = np.eye(4)
        X[:3, 3] = [0.01, -0.02, 0.5]
        self.grasp = GraspSet.from_matrices(X[None], 0.04, frame="camera", scores=0.9)

    @property
    def last_timings(self):
        t = StageTimer()
        with t.stage("all"):
            pass
        return t.timings()

    def detect(self, frame, *, centers=None, mask=None, rng=None):
        self.calls.append((frame, centers, mask, rng.integers(1 << 30)))
        return self.grasp


@pytest.fixture(scope="module")
def frame():
    return render([box_on_table(0.0, 0.0, 0.04, 0.04, 0.05)], width=160, height=120)


def _images(frame):
    h, w = frame.height, frame.width
    color = ImageRgba8U(w, h)
    color.mutable_data[:, :, :3] = frame.rgb
    color.mutable_data[:, :, 3] = 255
    depth = ImageDepth32F(w, h)
    d = frame.depth.copy()
    d[0, 0] = np.inf  # Drake's too-far value
    depth.mutable_data[:, :, 0] = d
    return color, depth


def _fixed(system, frame):
    ctx = system.CreateDefaultContext()
    color, depth = _images(frame)
    system.GetInputPort("color_image").FixValue(ctx, color)
    system.GetInputPort("depth_image").FixValue(ctx, depth)
    system.GetInputPort("X_WC").FixValue(ctx, RigidTransform(frame.X_WC))
    return ctx


def test_on_demand_detection_in_the_world_frame_and_cached(frame):
    det = Recorder()
    system = PerceptionSystem(det, frame.K, camera="cam")
    ctx = _fixed(system, frame)
    g = system.GetOutputPort("grasps_W").Eval(ctx)
    assert g.frame == "world"
    assert g.allclose(det.grasp.transformed(frame.X_WC, "world"))
    seen = det.calls[0][0]
    assert seen.camera == "cam" and np.array_equal(seen.rgb, frame.rgb)
    assert seen.depth[0, 0] == 0.0  # inf became invalid (0)
    assert np.array_equal(seen.depth[1:], frame.depth[1:])
    assert np.allclose(seen.K, frame.K) and np.allclose(seen.X_WC, frame.X_WC)
    # The other ports read the same detection: still one call.
    system.GetOutputPort("timings").Eval(ctx)
    assert system.GetOutputPort("detection_time").Eval(ctx)[0] == 0.0
    assert len(det.calls) == 1
    # A new input invalidates it.
    system.GetInputPort("mask").FixValue(ctx, np.ones((frame.height, frame.width), bool))
    system.GetOutputPort("grasps_W").Eval(ctx)
    assert len(det.calls) == 2 and det.calls[1][2] is not None


def test_periodic_detection_holds_between_updates(frame):
    det = Recorder()
    system = PerceptionSystem(det, frame.K, period=0.1)
    ctx = _fixed(system, frame)
    assert math.isnan(system.GetOutputPort("detection_time").Eval(ctx)[0])
    assert len(system.GetOutputPort("grasps_W").Eval(ctx)) == 0  # nothing detected yet
    sim = Simulator(system, ctx)
    sim.AdvanceTo(0.25)
    assert system.GetOutputPort("detection_time").Eval(ctx)[0] == pytest.approx(0.2)
    assert len(det.calls) == 3  # at 0, 0.1 and 0.2
    assert len(system.GetOutputPort("grasps_W").Eval(ctx)) == 1
    # Each detection's generator depends on its time only: a rerun repeats them.
    det2 = Recorder()
    system2 = PerceptionSystem(det2, frame.K, period=0.1)
    ctx2 = _fixed(system2, frame)
    Simulator(system2, ctx2).AdvanceTo(0.25)
    assert [c[3] for c in det2.calls] == [c[3] for c in det.calls]
    assert len({c[3] for c in det.calls}) == 3


def test_centers_input_reaches_the_detector(frame):
    det = Recorder()
    system = PerceptionSystem(det, frame.K)
    ctx = _fixed(system, frame)
    system.GetInputPort("centers").FixValue(ctx, np.array([[3, 4]]))
    system.GetOutputPort("grasps_W").Eval(ctx)
    assert np.array_equal(det.calls[-1][1], [[3, 4]])


def test_with_the_antipodal_detector(frame):
    system = PerceptionSystem(AntipodalDetector(), frame.K)
    ctx = _fixed(system, frame)
    g = system.GetOutputPort("grasps_W").Eval(ctx)
    assert len(g) > 0 and g.frame == "world"
    c = g.translations + g.depths[:, None] * g.approaches  # closing-line centres in W
    assert np.all(np.abs(c[:3, :2]) < 0.02)  # the best ones on the box at the origin
    stages = dict(system.GetOutputPort("timings").Eval(ctx).stages)
    assert set(stages) == {"cloud", "seeds", "hands", "postprocess"}


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"period": 0.0}, "period must be None"),
        ({"period": float("nan")}, "period must be None"),
        ({"offset": -1.0}, "offset must be"),
        ({"seed": -2}, "seed must be"),
    ],
)
def test_bad_arguments_are_refused(frame, kwargs, fragment):
    with pytest.raises(InvalidParameterError, match=fragment):
        PerceptionSystem(Recorder(), frame.K, **kwargs)


def test_not_a_detector_or_bad_K_is_refused(frame):
    with pytest.raises(InvalidParameterError, match="needs a Detector"):
        PerceptionSystem(object(), frame.K)
    with pytest.raises(InvalidParameterError, match="3x3 intrinsics"):
        PerceptionSystem(Recorder(), np.eye(2))


def test_unconnected_images_say_what_to_connect(frame):
    system = PerceptionSystem(Recorder(), frame.K)
    ctx = system.CreateDefaultContext()
    with pytest.raises(InvalidParameterError, match="connect color_image and depth_image"):
        system.GetOutputPort("grasps_W").Eval(ctx)
