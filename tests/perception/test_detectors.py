"""The detector seam: every registered detector on good and bad frames, the antipodal
baseline's geometry, targets (centres, masks), the shared post-processing against slow
references, and the registry."""

import dataclasses
import math

import numpy as np
import pytest
from synthetic_scenes import box_on_table, render

from perception.detectors import (
    CAMERA_FRAME,
    AntipodalDetector,
    AntipodalDetectorConfig,
    Detector,
    PostprocessConfig,
    StageTimer,
    detector_names,
    load_detector_config,
    make_detector,
    postprocess,
    register_detector,
    resolve_centers,
)
from perception.detectors.antipodal import hand_rotations
from perception.detectors.postprocess import FINGER_SAMPLES, occluded_share, plane_collision
from perception.errors import InvalidParameterError
from perception.frames import RgbdFrame
from perception.grasps import GraspSet, GripperBoxModel, check_point_cloud, robotiq_2f85

BOX_A = box_on_table(-0.07, 0.0, 0.04, 0.04, 0.06)  # 40 mm square, 60 mm high
BOX_B = box_on_table(0.08, 0.01, 0.05, 0.03, 0.05)


@pytest.fixture(scope="module")
def one_box() -> RgbdFrame:
    return render([BOX_A])


@pytest.fixture(scope="module")
def two_boxes() -> RgbdFrame:
    return render([BOX_A, BOX_B])


def _closing_centres_W(g: GraspSet, frame: RgbdFrame) -> np.ndarray:
    c = g.translations + g.depths[:, None] * g.approaches
    return c @ frame.X_WC[:3, :3].T + frame.X_WC[:3, 3]


def _well_formed(g: GraspSet, max_opening: float) -> None:
    assert g.frame == CAMERA_FRAME
    R = g.rotations
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-6)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-6)
    assert np.all((g.widths >= 0) & (g.widths <= max_opening + 1e-12))
    assert np.all(np.isfinite(g.translations)) and np.all(np.isfinite(g.scores))
    assert np.all(np.diff(g.scores) <= 1e-12)  # best first


def _frames(one_box: RgbdFrame) -> dict[str, RgbdFrame]:
    rng = np.random.default_rng(3)
    holes = one_box.depth.copy()
    holes[rng.random(holes.shape) < 0.3] = 0.0
    h, w = one_box.height, one_box.width
    return {
        "empty": RgbdFrame(
            np.zeros((h, w, 3), np.uint8), np.zeros((h, w)), one_box.K, one_box.X_WC
        ),
        "all NaN": one_box.replace(depth=np.full((h, w), np.nan, np.float32)),
        "one object": one_box,
        "30% invalid": one_box.replace(depth=holes),
    }


@pytest.mark.parametrize("name", detector_names())
@pytest.mark.parametrize("case", ["empty", "all NaN", "one object", "30% invalid"])
def test_every_detector_returns_a_well_formed_set(
    one_box, name, case, tiny_ngs_checkpoint, tiny_ghm_checkpoint, tiny_gpnet_checkpoint
):
    config = None
    if name == "ngs":  # random weights: the mechanics, not the quality
        config = load_detector_config(
            "ngs",
            text=f"{{checkpoint: '{tiny_ngs_checkpoint}', "
            f"heatmap_checkpoint: '{tiny_ghm_checkpoint}'}}",
        )
    if name == "gpnet":
        config = load_detector_config(
            "gpnet", text=f"{{checkpoint: '{tiny_gpnet_checkpoint}', validity_threshold: 0.01}}"
        )
    det = make_detector(name, config)
    assert isinstance(det, Detector)
    g = det.detect(_frames(one_box)[case], rng=np.random.default_rng(0))
    _well_formed(g, det.gripper.max_opening)
    if case in ("empty", "all NaN"):
        assert len(g) == 0
    elif name == "antipodal":
        assert len(g) > 0
    t = det.last_timings.as_ms()
    assert t["total"] >= 0 and set(t) > {"total"}


def test_antipodal_grasps_the_box_across_a_side(one_box):
    det = AntipodalDetector()
    g = det.detect(one_box, rng=np.random.default_rng(1))
    assert len(g) >= 3
    top = g[:3]
    c_W = _closing_centres_W(top, one_box)
    lo, hi = BOX_A
    # The best closing lines pass through the box (inside its footprint, below its top).
    assert np.all((c_W[:, :2] > lo[:2]) & (c_W[:, :2] < hi[:2]))
    assert np.all((c_W[:, 2] > 0.0) & (c_W[:, 2] < hi[2]))
    # The best two close square across a 40 mm side: width = side + margin (within about
    # the voxel size), the closing axis along a side, horizontal; approached from above.
    best = g[:2]
    y_W = best.closing_axes @ one_box.X_WC[:3, :3].T
    x_W = best.approaches @ one_box.X_WC[:3, :3].T
    assert np.all(np.abs(y_W[:, :2]).max(axis=1) > 0.99)
    assert np.all(x_W[:, 2] < -0.95)
    side = 0.04 + det.config.width_margin
    assert np.all(np.abs(best.widths - side) < 2 * det.config.cloud.voxel_size)
    # Every grasp's fingertips stay above the table (the plane check).
    model = det.config.postprocess.box_model(det.gripper)
    tips_W = model.tip_points(g) @ one_box.X_WC[:3, :3].T + one_box.X_WC[:3, 3]
    assert np.all(tips_W[:, 2] > 0.0)
    # A box seen from the front and above shows one jaw's side: no grasp scores above the
    # seen side's 1 averaged with the unseen side's score.
    assert g.scores[0] <= 0.5 * (1 + det.config.unseen_side_score) + 1e-9


def test_same_generator_same_grasps(one_box):
    det = AntipodalDetector()
    a = det.detect(one_box, rng=np.random.default_rng(7))
    b = det.detect(one_box, rng=np.random.default_rng(7))
    assert a.allclose(b, atol=0.0)


def test_mask_restricts_grasps_to_its_object(two_boxes):
    det = AntipodalDetector()
    mask = two_boxes.labels == 1  # box B only
    g = det.detect(two_boxes, mask=mask, rng=np.random.default_rng(0))
    assert len(g) > 0
    c_W = _closing_centres_W(g, two_boxes)
    assert np.all(c_W[:, 0] > 0.03)  # all on box B (x > 0.05), none on A (x < -0.05)
    none = det.detect(two_boxes, mask=np.zeros_like(mask), rng=np.random.default_rng(0))
    assert len(none) == 0


@pytest.mark.parametrize("kind", ["pixel", "point"])
def test_centers_restrict_grasps_to_their_neighbourhood(two_boxes, kind):
    det = AntipodalDetector()
    rows, cols = np.nonzero(two_boxes.labels == 0)  # box A
    k = len(rows) // 2
    if kind == "pixel":
        centers = np.array([[rows[k], cols[k]]])
    else:
        centers = two_boxes.points_C(two_boxes.labels == 0)[0][k : k + 1]
    g = det.detect(two_boxes, centers=centers, rng=np.random.default_rng(0))
    assert len(g) > 0
    assert np.all(_closing_centres_W(g, two_boxes)[:, 0] < -0.03)  # box A only


def test_resolve_centers_back_projects_and_searches_a_valid_neighbour(one_box):
    p_C, px = one_box.points_C()
    got = resolve_centers(one_box, px[:3].astype(np.int64))
    assert np.allclose(got, p_C[:3])
    holed = one_box.depth.copy()
    r, c = px[0]
    holed[r, c] = 0.0
    near = resolve_centers(one_box.replace(depth=holed), np.array([[r, c]]))
    assert near.shape == (1, 3) and np.linalg.norm(near[0] - p_C[0]) < 0.01
    blank = one_box.replace(depth=np.zeros_like(one_box.depth))
    assert resolve_centers(blank, np.array([[r, c]])).shape == (0, 3)


@pytest.mark.parametrize(
    ("centers", "fragment"),
    [
        (np.zeros((2, 4)), "(K, 3) points"),
        (np.array([[1.5, 2.0]]), "must be integers"),
        (np.array([[-1, 3]]), "outside the"),
        (np.array([[0.0, np.nan, 1.0]]), "must be finite"),
    ],
)
def test_bad_centers_are_refused(one_box, centers, fragment):
    with pytest.raises(InvalidParameterError) as e:
        AntipodalDetector().detect(one_box, centers=centers)
    assert fragment in str(e.value)


def test_bad_mask_and_frame_are_refused(one_box):
    det = AntipodalDetector()
    with pytest.raises(InvalidParameterError, match="mask must be"):
        det.detect(one_box, mask=np.ones((3, 3), bool))
    with pytest.raises(InvalidParameterError, match="needs a perception.RgbdFrame"):
        det.detect(np.zeros((4, 4)))


def test_hand_rotations_are_rotations_about_the_approach():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 2, 3))
    a /= np.linalg.norm(a, axis=2, keepdims=True)
    a[0, 0] = [0, 0, 1.0]  # the helper-axis switch
    R = hand_rotations(a, 6)
    assert R.shape == (5, 12, 3, 3)
    assert np.allclose(np.einsum("sfji,sfjk->sfik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, :6, :, 0], a[:, :1], atol=1e-12)  # x = the approach
    # Closing axes are evenly spread over [0, pi): consecutive ones 30 degrees apart.
    cos = np.einsum("sfi,sfi->sf", R[:, :5, :, 1], R[:, 1:6, :, 1])
    assert np.allclose(cos, math.cos(math.pi / 6))


# --- the shared post-processing -----------------------------------------------------------


def _grasps_down(n: int, x: np.ndarray, width: float = 0.05, depth: float = 0.02) -> GraspSet:
    """n grasps approaching along -z of their frame (the camera's z here), at x positions."""
    R = np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])  # columns: x=(0,0,1) approach
    X = np.tile(np.eye(4), (n, 1, 1))
    X[:, :3, :3] = R
    X[:, 0, 3] = x
    X[:, 2, 3] = 0.5
    return GraspSet.from_matrices(X, width, frame="camera", depths=depth, scores=np.arange(n)[::-1])


def test_postprocess_drops_what_the_exact_check_drops():
    spec = robotiq_2f85()
    cfg = PostprocessConfig(nms=False, max_grasps=0, min_collision_points=1, occlusion_check=False)
    rng = np.random.default_rng(2)
    g = _grasps_down(40, rng.uniform(-0.2, 0.2, 40), width=0.05)
    pts = rng.uniform([-0.25, -0.1, 0.4], [0.25, 0.1, 0.6], size=(3000, 3))
    kept, counts = postprocess(g, pts, spec, cfg)
    model = cfg.box_model(spec)
    reference = ~check_point_cloud(g, pts, model).collision
    assert counts.proposed == 40 and counts.rejected_points == int((~reference).sum())
    assert sorted(kept.translations[:, 0].tolist()) == sorted(g.translations[reference, 0].tolist())


def test_postprocess_clips_widths_and_applies_nms_and_top_k():
    spec = robotiq_2f85()
    g = _grasps_down(6, np.array([0.0, 0.001, 0.002, 0.1, 0.2, 0.3]), width=0.2)
    cfg = PostprocessConfig(collision_check=False, max_grasps=3)
    kept, counts = postprocess(g, np.zeros((0, 3)), spec, cfg)
    assert np.all(kept.widths == spec.max_opening)
    assert counts.after_nms == 4  # the three within 2 mm are one
    assert len(kept) == 3 and np.all(np.diff(kept.scores) <= 0)


def test_support_weighting_scales_scores_by_the_points_between_the_fingers():
    spec = robotiq_2f85()
    cfg = PostprocessConfig(
        collision_check=False, occlusion_check=False, nms=False, max_grasps=0, support_points=40
    )
    model = cfg.box_model(spec)
    g = _grasps_down(3, np.array([-0.2, 0.0, 0.2]), width=0.06)  # scores 2, 1, 0
    rng = np.random.default_rng(4)
    # Grasp 0 (best score) closes on a sparse patch, grasp 1 on a dense one, grasp 2 on none.
    sparse = rng.uniform([-0.21, -0.004, 0.51], [-0.19, 0.004, 0.53], size=(10, 3))
    dense = rng.uniform([-0.01, -0.004, 0.51], [0.01, 0.004, 0.53], size=(200, 3))
    pts = np.concatenate([sparse, dense])
    n = check_point_cloud(g, pts, model).points_in_closing_region
    assert n.tolist() == [10, 200, 0]  # the patches sit wholly between the fingers
    kept, _ = postprocess(g, pts, spec, cfg)
    assert kept.translations[:, 0].tolist() == [0.0, -0.2, 0.2]  # re-ranked
    assert kept.scores.tolist() == pytest.approx([1.0, 2.0 * 10 / 40, 0.0])
    off, _ = postprocess(g, pts, spec, dataclasses.replace(cfg, support_points=0))
    assert off.scores.tolist() == [2.0, 1.0, 0.0]
    with pytest.raises(InvalidParameterError, match="support_points"):
        PostprocessConfig(support_points=-1)


def test_plane_collision_matches_the_box_corners():
    spec = robotiq_2f85()
    model = GripperBoxModel.from_spec(spec, approach_clearance=0.05)
    g = _grasps_down(3, np.zeros(3))
    # The plane z = c in the grasps' frame, free side towards -z (where the gripper comes from).
    for c, expect in ((0.7, False), (0.52, True), (0.3, True)):
        plane = np.array([0, 0, -1.0, c])
        got = plane_collision(g, model, plane)
        from perception.grasps.gripper_geometry import gripper_boxes

        corners = gripper_boxes(g, model).corners()
        slow = [(corners[i, ..., 2] > c).any() for i in range(len(g))]
        assert got.tolist() == slow and got.all() == expect


def test_occluded_share_against_a_per_sample_reference(two_boxes):
    spec = robotiq_2f85()
    model = GripperBoxModel.from_spec(spec)
    rng = np.random.default_rng(5)
    p_C, _ = two_boxes.points_C(two_boxes.labels >= 0)
    centres = p_C[rng.choice(len(p_C), 20)]
    X = np.tile(np.eye(4), (20, 1, 1))
    for i in range(20):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        X[i, :3, :3] = q * np.sign(np.linalg.det(q))
    X[:, :3, 3] = centres
    g = GraspSet.from_matrices(X, 0.04, frame="camera", depths=0.02)
    fast = occluded_share(g, two_boxes.depth, two_boxes.K, model, 0.005)
    boxes, _ = model.local_boxes(g)
    K, depth = two_boxes.K, two_boxes.depth
    nx, ny, nz = FINGER_SAMPLES
    for i in range(20):
        shares = []
        for f in range(2):
            lo, hi = boxes[i, f]
            hidden = 0
            for a in range(nx):
                for b in range(ny):
                    for c in range(nz):
                        u = np.array([(a + 0.5) / nx, (b + 0.5) / ny, (c + 0.5) / nz])
                        p = g.rotations[i] @ (lo + u * (hi - lo)) + g.translations[i]
                        if p[2] <= 1e-6:
                            continue
                        col = int(np.rint(K[0, 0] * p[0] / p[2] + K[0, 2]))
                        row = int(np.rint(K[1, 1] * p[1] / p[2] + K[1, 2]))
                        if 0 <= row < depth.shape[0] and 0 <= col < depth.shape[1]:
                            d = depth[row, col]
                            hidden += bool(d > 0 and p[2] > d + 0.005)
            shares.append(hidden / (nx * ny * nz))
        assert fast[i] == pytest.approx(max(shares))
    assert fast.max() > 0  # some grasps here do reach behind the boxes


def test_a_finger_behind_an_object_is_dropped_as_occluded(one_box):
    det = AntipodalDetector()
    det.detect(one_box, rng=np.random.default_rng(0))
    counts = det.last_counts
    assert counts.checked > 0
    loose = dataclasses.replace(det.config.postprocess, occlusion_check=False)
    det2 = AntipodalDetector(dataclasses.replace(det.config, postprocess=loose))
    det2.detect(one_box, rng=np.random.default_rng(0))
    assert det2.last_counts.rejected_occluded == 0


# --- registry and configs -------------------------------------------------------------------


def test_registry_names_and_errors():
    assert "antipodal" in detector_names()
    with pytest.raises(InvalidParameterError, match="valid: .*antipodal"):
        make_detector("nope")
    with pytest.raises(InvalidParameterError, match="takes a AntipodalDetectorConfig"):
        make_detector("antipodal", PostprocessConfig())


def test_config_loads_from_yaml_text_and_file(tmp_path):
    cfg = load_detector_config(
        "antipodal",
        text="{num_seeds: 32, postprocess: {max_grasps: 5}, cloud: {voxel_size: 0.005}}",
    )
    assert cfg.num_seeds == 32 and cfg.postprocess.max_grasps == 5
    assert (
        cfg.cloud.voxel_size == 0.005
        and cfg.num_rotations == AntipodalDetectorConfig().num_rotations
    )
    f = tmp_path / "det.yaml"
    f.write_text("num_rotations: 4\n")
    both = load_detector_config("antipodal", f, "{num_seeds: 8}")
    assert both.num_rotations == 4 and both.num_seeds == 8


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("{num_seeds: -1}", "num_seeds must be an integer >= 1"),
        ("{bogus: 1}", "bogus"),
        ("{num_seeds: [}", "not valid YAML"),
        ("{postprocess: {max_occluded_share: 2}}", "max_occluded_share must be in [0, 1]"),
        ("{tip_depths: []}", "tip_depths must be positive lengths"),
    ],
)
def test_bad_config_text_is_one_error(text, fragment):
    with pytest.raises(InvalidParameterError) as e:
        load_detector_config("antipodal", text=text)
    assert fragment in str(e.value) and "\n" not in str(e.value)


def test_a_user_detector_registers_and_builds():
    @dataclasses.dataclass
    class Cfg:
        k: int = 3

    class Mine:
        name = "mine"

        def __init__(self, cfg, gripper):
            self.cfg, self.gripper = cfg, gripper

        @property
        def last_timings(self):
            return StageTimer().timings()

        def detect(self, frame, *, centers=None, mask=None, rng=None):
            return GraspSet.empty("camera")

    register_detector("mine_test", Cfg, lambda cfg, gripper, box_model: Mine(cfg, gripper))
    det = make_detector("mine_test", load_detector_config("mine_test", text="{k: 5}"))
    assert isinstance(det, Detector) and det.cfg.k == 5


def test_stage_timer_adds_repeated_stages():
    t = StageTimer()
    for _ in range(2):
        with t.stage("a"):
            pass
    with t.stage("b"):
        pass
    timings = t.timings()
    assert [n for n, _ in timings.stages] == ["a", "b"]
    assert timings.as_ms()["total"] == pytest.approx(1e3 * timings.total_s)
