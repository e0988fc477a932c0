"""The gpnet detector's mechanics with random weights: per-object proposals decode to grasps
whose centres come from the object's own cloud, a centre picks its object, a single valid
pixel or no valid depth gives an empty set, and a missing checkpoint is a clear error. (Its
quality is the benchmark's business.)"""

import numpy as np
import pytest
from synthetic_scenes import box_on_table, render

from perception.detectors import load_detector_config, make_detector
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame

BOX_A = box_on_table(-0.07, 0.0, 0.04, 0.04, 0.06)
BOX_B = box_on_table(0.08, 0.01, 0.05, 0.03, 0.05)


@pytest.fixture(scope="module")
def two_boxes() -> RgbdFrame:
    return render([BOX_A, BOX_B])


def _detector(checkpoint, **extra):
    text = ", ".join([f"checkpoint: '{checkpoint}'", "validity_threshold: 0.01"] +
                     [f"{k}: {v}" for k, v in extra.items()])  # fmt: skip
    return make_detector("gpnet", load_detector_config("gpnet", text="{" + text + "}"))


def _centres_W(g, frame):
    c = g.translations + g.depths[:, None] * g.approaches
    return c @ frame.X_WC[:3, :3].T + frame.X_WC[:3, 3]


def _inside(p, box, grow):
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    return np.all((p >= lo - grow) & (p <= hi + grow), axis=1)


def test_grasps_come_from_each_objects_own_cloud(two_boxes, tiny_gpnet_checkpoint):
    det = _detector(tiny_gpnet_checkpoint, postprocess="{collision_check: false, "
                    "occlusion_check: false, nms: false, max_grasps: 1000}")  # fmt: skip
    g = det.detect(two_boxes, rng=np.random.default_rng(0))
    assert len(g) > 0 and g.frame == "camera"
    c = _centres_W(g, two_boxes)
    # a centre lies within the proposal reach plus a cell of one of the boxes
    reach = det.reach + det.net.config.cell
    near = _inside(c, BOX_A, reach) | _inside(c, BOX_B, reach)
    assert near.all()
    assert np.all(g.widths <= det.gripper.max_opening + 1e-12)
    assert set(np.round(g.depths, 9)) <= set(np.round(det.config.depths, 9))
    stages = set(det.last_timings.as_ms())
    assert {"cloud", "objects", "network", "decode", "postprocess"} <= stages
    again = det.detect(two_boxes, rng=np.random.default_rng(0))
    assert g.allclose(again, atol=0.0)  # the same generator: the same grasps


def test_a_centre_picks_its_object(two_boxes, tiny_gpnet_checkpoint):
    det = _detector(tiny_gpnet_checkpoint, postprocess="{collision_check: false, "
                    "occlusion_check: false}")  # fmt: skip
    f = two_boxes
    p_W = np.r_[np.mean(BOX_B, axis=0)[:2], BOX_B[1][2]]  # B's top centre
    X_CW = np.linalg.inv(f.X_WC)
    p_C = X_CW[:3, :3] @ p_W + X_CW[:3, 3]
    g = det.detect(f, centers=p_C[None], rng=np.random.default_rng(1))
    assert len(g) > 0
    c = _centres_W(g, f)
    reach = det.reach + det.net.config.cell
    assert np.all(_inside(c, BOX_B, reach)) and not np.any(_inside(c, BOX_A, 0.0))


def test_no_valid_depth_or_one_pixel_gives_an_empty_set(two_boxes, tiny_gpnet_checkpoint):
    det = _detector(tiny_gpnet_checkpoint)
    h, w = two_boxes.depth.shape
    one = np.zeros((h, w), np.float32)
    one[h // 2, w // 2] = 0.6
    for depth in (np.full((h, w), np.nan, np.float32), one):
        g = det.detect(two_boxes.replace(depth=depth), rng=np.random.default_rng(0))
        assert len(g) == 0 and g.frame == "camera"


def test_a_missing_checkpoint_says_how_to_get_one(tmp_path):
    cfg = load_detector_config("gpnet", text=f"{{checkpoint: '{tmp_path / 'none.safetensors'}'}}")
    with pytest.raises(InvalidParameterError, match="pickstation train gpnet"):
        make_detector("gpnet", cfg)
    with pytest.raises(InvalidParameterError, match="validity_threshold"):
        load_detector_config("gpnet", text="{validity_threshold: 1.5}")
    for bad in ("[]", "[0.02, -0.01]", "[.nan]", "[0.5]"):
        with pytest.raises(InvalidParameterError, match="depths must be a non-empty list"):
            load_detector_config("gpnet", text=f"{{depths: {bad}}}")


def test_each_grasp_takes_the_deepest_depth_that_clears_the_table(two_boxes, tiny_gpnet_checkpoint):
    from perception.cloud import prepare_cloud
    from perception.grasps.grasp_set import GraspSet

    det = _detector(tiny_gpnet_checkpoint, postprocess="{occlusion_check: false}")
    f = two_boxes
    cloud = prepare_cloud(f, det.config.cloud, rng=np.random.default_rng(0))
    # top-down grasps across BOX_A (x from -0.09 to -0.05, 6 cm tall), closing along W's x,
    # their closing-line centres 2 cm and 4 cm over the table, and one under it
    R_W = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # a = -z, y = x
    centres_W = np.array([[-0.07, 0.0, 0.02], [-0.07, 0.0, 0.04], [-0.07, 0.0, -0.01]])
    X_CW = np.linalg.inv(f.X_WC)
    R_C = X_CW[:3, :3] @ R_W
    c_C = centres_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    d0 = 0.03
    g = GraspSet(
        np.repeat(R_C[None], 3, 0), c_C - d0 * R_C[:, 0], np.full(3, 0.085), np.full(3, 0.02),
        np.full(3, d0), np.array([0.9, 0.8, 0.7]), np.full(3, -1), "camera",
    )  # fmt: skip
    out, obj = det._fit_depths(g, np.array([0, 0, 0]), cloud, f)
    # the fingertips reach the depth past the closing line: 3 cm from 2 cm up is in the
    # table, 1 cm clears it; from 4 cm up 3 cm clears it; under the table nothing does
    assert len(out) == 2 and obj.tolist() == [0, 0]
    assert out.depths.tolist() == [0.01, 0.03]
    np.testing.assert_allclose(out.translations + out.depths[:, None] * out.approaches, c_C[:2])
