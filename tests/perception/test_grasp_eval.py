"""Grasp evaluation: GPNet's rule, coverage, success@k, graspnetAPI's AP, collisions."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from perception.errors import FrameMismatchError, InvalidParameterError
from perception.evaluation.metrics import (
    NO_OBJECT,
    CentreConvention,
    CollisionSource,
    EvalScene,
    GraspEvalConfig,
    SceneObject,
    assign_grasps_to_objects,
    evaluate_grasp_set,
    force_closure_ap,
    rule_match,
    scene_collisions,
    success_at_k,
    top_count,
)
from perception.grasps.antipodal import AntipodalSamplerConfig, sample_antipodal_grasps
from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import robotiq_2f85

NO_NMS = GraspEvalConfig(apply_nms=False)
FLIP = np.diag([1.0, -1.0, -1.0])  # half a turn about the approach axis x


def box() -> trimesh.Trimesh:
    """A 4 x 6 x 8 cm box resting on z = 0."""
    m = trimesh.creation.box((0.04, 0.06, 0.08))
    m.apply_translation([0.0, 0.0, 0.04])
    return m


@pytest.fixture(scope="module")
def labels() -> GraspSet:
    cfg = AntipodalSamplerConfig(num_contact_samples=150, num_rotations=6)
    g = sample_antipodal_grasps(
        box(), robotiq_2f85(), np.random.default_rng(0), cfg, frame="world", object_id=0
    )
    assert len(g) > 50
    return g


@pytest.fixture(scope="module")
def scene(labels) -> EvalScene:
    return EvalScene("world", (SceneObject("box", box(), np.eye(4), 0),), labels=labels)


def one_grasp(t, R=None, depth=0.02, width=0.05, score=1.0, frame="world") -> GraspSet:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = (np.eye(3) if R is None else R), t
    return GraspSet.from_matrices(X[None], width, frame=frame, depths=depth, scores=score)


# ----------------------------------------------------------------------------- the rule


def test_labels_against_themselves_score_one(scene, labels):
    r = evaluate_grasp_set(labels, scene, NO_NMS)
    assert r.num_kept == len(labels)
    assert r.rule_success_at == {10: 1.0, 30: 1.0, 50: 1.0, 100: 1.0}
    assert r.coverage_at[100] == 1.0
    # Coverage grows with k and the top 10% alone cannot cover every label.
    cov = [r.coverage_at[k] for k in (10, 30, 50, 100)]
    assert cov == sorted(cov) and cov[0] < 1.0


def test_flipped_copy_matches_but_other_half_turns_do_not(labels):
    flipped = dataclasses.replace(labels, rotations=labels.rotations @ FLIP)
    assert rule_match(flipped, labels).prediction_matched.all()
    assert (rule_match(flipped, labels).first_match < len(labels)).all()
    # A half turn about z swaps the approach direction: a different grasp (same closing
    # centre when depth = 0, so only the rotation can reject it).
    zturn = np.diag([-1.0, -1.0, 1.0])
    about_z = dataclasses.replace(
        labels, rotations=labels.rotations @ zturn, depths=labels.depths * 0
    )
    lab0 = dataclasses.replace(labels, depths=labels.depths * 0)
    assert not rule_match(about_z[:1], lab0[:1]).prediction_matched.any()


@pytest.mark.parametrize(
    ("offset_m", "angle_deg", "matches"),
    [(0.020, 0.0, True), (0.030, 0.0, False), (0.0, 20.0, True), (0.0, 40.0, False)],
)
def test_distance_and_rotation_thresholds(offset_m, angle_deg, matches):
    R0 = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    label = one_grasp([0.1, 0.0, 0.05], R0)
    # Rotate about the closing axis y, which keeps the closing centre t + depth x fixed when
    # the grasp point moves with it; then shift along a random direction.
    Ry = Rotation.from_rotvec(np.radians(angle_deg) * R0[:, 1]).as_matrix()
    c = label.translations[0] + 0.02 * label.approaches[0]
    R = Ry @ R0
    direction = np.array([1.0, 2.0, -2.0]) / 3.0
    pred = one_grasp(c - 0.02 * R[:, 0] + offset_m * direction, R)
    assert bool(rule_match(pred, label).prediction_matched[0]) is matches


def test_centre_convention_is_explicit():
    # Same closing centre t + depth x, depths 0.01 and 0.04: grasp points 30 mm apart.
    a = one_grasp([0.0, 0.0, 0.0], depth=0.01)
    b = one_grasp([-0.03, 0.0, 0.0], depth=0.04)
    assert rule_match(a, b, centre=CentreConvention.CLOSING_CENTRE).prediction_matched[0]
    assert not rule_match(a, b, centre=CentreConvention.GRASP_POINT).prediction_matched[0]


def test_coverage_counts_labels_hit_by_the_top_predictions():
    labels = GraspSet.concatenate([one_grasp([0, 0, 0]), one_grasp([0.5, 0, 0])])
    preds = GraspSet.concatenate(
        [
            one_grasp([0.001, 0, 0], score=0.9),  # covers label 0
            one_grasp([0.002, 0, 0], score=0.8),  # covers label 0 again
            one_grasp([0.9, 0, 0], score=0.7),  # covers nothing
            one_grasp([0.501, 0, 0], score=0.1),  # covers label 1, ranked last
        ]
    )
    r = evaluate_grasp_set(preds, EvalScene("world", labels=labels, plane_z=None), NO_NMS)
    assert r.coverage_at == {10: 0.5, 30: 0.5, 50: 0.5, 100: 1.0}
    assert r.rule_success_at == {10: 1.0, 30: 1.0, 50: 1.0, 100: 0.75}


# ----------------------------------------------------------------------------- success@k


def test_top_count_is_exact_integer_ceiling():
    assert top_count(10, 30) == 3  # 0.3 * 10 is 3.0000000000000004 in floats
    assert [top_count(7, k) for k in (10, 30, 50, 100)] == [1, 3, 4, 7]
    assert top_count(0, 50) == 0


def test_success_at_k_picks_the_top_by_score():
    scores = np.array([0.1, 0.95, 0.5, 0.3, 0.9, 0.2, 0.8, 0.4, 0.6, 0.7])
    success = np.zeros(10, dtype=bool)
    success[[1, 4, 0]] = True  # the two best and the worst succeed
    got = success_at_k(success, scores)
    assert got == {10: 1.0, 30: pytest.approx(2 / 3), 50: pytest.approx(2 / 5), 100: 0.3}
    perm = np.random.default_rng(1).permutation(10)
    assert success_at_k(success[perm], scores[perm]) == got
    assert all(math.isnan(v) for v in success_at_k(np.zeros(0, bool), np.zeros(0)).values())
    with pytest.raises(InvalidParameterError, match="bool"):
        success_at_k(np.zeros(3), np.zeros(3))


def test_sim_outcomes_follow_nms_and_ranking(scene):
    g = GraspSet.concatenate(
        [
            one_grasp([0.3, 0, 0.2], score=0.2),
            one_grasp([0.3, 0, 0.2], score=0.9),  # duplicate of the first, better: kept
            one_grasp([0.6, 0, 0.2], score=0.5),
        ]
    )
    aligned = np.array([False, True, False])
    r = evaluate_grasp_set(g, scene, sim_success=aligned)
    assert r.num_kept == 2 and r.sim_success_at == {10: 1.0, 30: 1.0, 50: 1.0, 100: 0.5}
    seen = []

    def trials(kept: GraspSet) -> np.ndarray:
        seen.append(kept.scores.tolist())
        return kept.scores > 0.6

    r2 = evaluate_grasp_set(g, scene, sim_success=trials)
    assert seen == [[0.9, 0.5]] and r2.sim_success_at == r.sim_success_at
    with pytest.raises(InvalidParameterError, match="aligned"):
        evaluate_grasp_set(g, scene, sim_success=np.array([True, False]))
    r3 = evaluate_grasp_set(g, scene, sim_unavailable_reason="no simulator here")
    assert r3.sim_success_at is None and r3.unavailable["sim"] == "no simulator here"
    assert "no simulator here" in r3.summary()


# ----------------------------------------------------------------------------- AP


def test_force_closure_ap_by_hand():
    s = np.array([0.4, -1.0, 0.2])
    col = np.zeros(3, dtype=bool)
    ap = force_closure_ap(s, col, (0.2, 0.4), top_k=4)
    # mu 0.4: correct [1, 0, 1] -> P(k) = 1, 1/2, 2/3, 2/4 (k = 4 still divides by 4).
    assert ap[0.4] == pytest.approx((1 + 0.5 + 2 / 3 + 0.5) / 4)
    # mu 0.2: only the third -> 0, 0, 1/3, 1/4.
    assert ap[0.2] == pytest.approx((1 / 3 + 1 / 4) / 4)
    # A collision makes a force-closure grasp wrong.
    assert force_closure_ap(s, np.array([True, False, True]), (0.4,), 4)[0.4] == 0.0


def test_ap_of_antipodal_labels_is_high_and_of_empty_air_zero(scene, labels):
    top = labels.top_k(50)
    uncapped = dataclasses.replace(NO_NMS, ap_max_per_object=None)
    r = evaluate_grasp_set(top, scene, uncapped)
    assert r.ap > 0.8 and r.ap_08 > 0.9 and r.ap_04 <= r.ap_08
    assert r.collision_rate == 0.0
    air = dataclasses.replace(top, translations=top.translations + [0.0, 0.0, 0.5])
    ra = evaluate_grasp_set(air, scene, uncapped)
    assert ra.ap == 0.0 and ra.collision_rate == 0.0
    assert np.all(ra.per_grasp.owner == NO_OBJECT)
    # The same good grasps with the table raised through them collide, so AP drops to 0.
    raised = dataclasses.replace(scene, plane_z=0.2)
    rr = evaluate_grasp_set(top, raised, uncapped)
    assert rr.collision_rate == 1.0 and rr.ap == 0.0


def test_ap_ranks_at_most_ten_grasps_per_object(scene, labels):
    # graspnetAPI's cap: one object contributes its best 10, so even perfect grasps score
    # at most mean_k min(k, 10) / k over k = 1..50.
    top = labels.top_k(50)
    r = evaluate_grasp_set(top, scene, NO_NMS)
    k = np.arange(1, 51)
    bound = float(np.mean(np.minimum(k, 10) / k))
    assert r.ap_08 == pytest.approx(bound)
    assert r.per_grasp.ap_ranked.tolist() == list(range(10))
    assert r.to_json()["ap_max_per_object"] == 10


def test_contacts_on_two_objects_are_no_grasp():
    left = SceneObject("a", box(), _translation([0.0, -0.031, 0.0]), 0)
    right = SceneObject("b", box(), _translation([0.0, 0.031, 0.0]), 1)
    # Closing along y across both boxes (each 6 cm in y): jaws touch a's -y and b's +y faces.
    across = one_grasp([-0.02, 0.0, 0.04], width=0.14)
    on_a = one_grasp([-0.02, -0.031, 0.04], width=0.062)  # right jaw starts in the gap
    owner, _ = assign_grasps_to_objects(GraspSet.concatenate([across, on_a]), [left, right])
    assert owner.tolist() == [NO_OBJECT, 0]


def _translation(p) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X


# ----------------------------------------------------------------------------- collisions


def test_collision_rate_of_grasps_inside_the_object_is_one(scene):
    rng = np.random.default_rng(3)
    n = 20
    R = Rotation.random(n, random_state=4).as_matrix()
    X = np.tile(np.eye(4), (n, 1, 1))
    X[:, :3, :3] = R
    X[:, :3, 3] = rng.uniform([-0.005, -0.005, 0.035], [0.005, 0.005, 0.045], (n, 3))
    X[:, :3, 3] -= 0.02 * R[:, :, 0]  # closing centre near the box centre
    inside = GraspSet.from_matrices(X, 0.01, frame="world", scores=rng.uniform(size=n))
    r = evaluate_grasp_set(inside, dataclasses.replace(scene, plane_z=None), NO_NMS)
    assert r.collision_rate == 1.0
    far = dataclasses.replace(inside, translations=inside.translations + [0.0, 0.0, 0.5])
    assert evaluate_grasp_set(far, scene, NO_NMS).collision_rate == 0.0


def test_collisions_against_a_point_cloud():
    pts = np.asarray(trimesh.sample.sample_surface(box(), 4000, seed=0)[0])
    s = EvalScene("world", points=pts, plane_z=None)
    through = one_grasp([-0.02, 0.0, 0.04], width=0.01)  # fingers inside the box walls
    clear = one_grasp([-0.02, 0.0, 0.04], width=0.09)  # open around it
    hit, source = scene_collisions(GraspSet.concatenate([through, clear]), s)
    assert source is CollisionSource.POINT_CLOUD and hit.tolist() == [True, False]
    r = evaluate_grasp_set(GraspSet.concatenate([through, clear]), s, NO_NMS)
    assert r.collision_rate == 0.5 and r.ap is None and "meshes" in r.unavailable["ap"]
    with pytest.raises(InvalidParameterError, match="points"):
        scene_collisions(through, EvalScene("world"))


# ----------------------------------------------------------------------------- I/O


def test_graspnet_npy_round_trip_feeds_the_evaluator(tmp_path, scene, labels):
    X_WC = np.eye(4)
    X_WC[:3, :3] = Rotation.from_euler("xyz", [2.5, 0.1, -0.4]).as_matrix()
    X_WC[:3, 3] = [0.6, 0.1, 0.7]
    in_camera = labels.transformed(np.linalg.inv(X_WC), "camera")
    # graspnetAPI's GraspGroup.save_npy writes the raw (N, 17) array; float32 detectors too.
    path = tmp_path / "detector.npy"
    np.save(path, in_camera.to_graspnet_array().astype(np.float32))
    loaded = GraspSet.load_npy(path, "camera")
    with pytest.raises(FrameMismatchError, match="camera"):
        evaluate_grasp_set(loaded, scene)
    r = evaluate_grasp_set(loaded.transformed(X_WC, "world"), scene, NO_NMS)
    assert r.num_kept == len(labels)
    assert r.rule_success_at[100] == 1.0 and r.coverage_at[100] == 1.0
    data = json.loads(json.dumps(r.to_json(include_per_grasp=True)))
    assert data["rule_success_at"]["100"] == 1.0 and data["ap_0.4"] == pytest.approx(r.ap_04)
    assert len(data["per_grasp"]["graspnet_rows"]) == len(labels)


def test_empty_grasp_set_reports_nan_as_null(scene):
    r = evaluate_grasp_set(GraspSet.empty("world"), scene)
    assert r.num_kept == 0 and r.ap == 0.0
    d = r.to_json()
    assert d["rule_success_at"]["100"] is None and d["collision_rate"] is None
    assert "0 grasps" in r.summary()


def test_config_errors_say_what_is_valid():
    with pytest.raises(InvalidParameterError, match="1..100"):
        GraspEvalConfig(percents=(0, 50))
    with pytest.raises(InvalidParameterError, match="ascending"):
        GraspEvalConfig(ap_frictions=(0.4, 0.2))
    with pytest.raises(InvalidParameterError, match="CentreConvention"):
        GraspEvalConfig(centre="t")


def _naive_rule(pred: GraspSet, lab: GraspSet, t_thr: float, r_thr: float):
    """O(P L) reference of GPNet's rule on closing centres, modulo the jaw swap."""
    cp = pred.translations + pred.depths[:, None] * pred.approaches
    cl = lab.translations + lab.depths[:, None] * lab.approaches
    match = np.zeros((len(pred), len(lab)), dtype=bool)
    for i in range(len(pred)):
        for j in range(len(lab)):
            angles = [
                np.linalg.norm(Rotation.from_matrix(pred.rotations[i].T @ R).as_rotvec())
                for R in (lab.rotations[j], lab.rotations[j] @ FLIP)
            ]
            match[i, j] = np.linalg.norm(cp[i] - cl[j]) <= t_thr and min(angles) <= r_thr
    return match


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rule_match_equals_brute_force_and_is_frame_invariant(seed):
    rng = np.random.default_rng(seed)
    n_lab, n_pred = 40, 60
    lab = GraspSet.from_matrices(_random_poses(n_lab, rng, 0.05), 0.05, frame="world")
    # Predictions: noisy copies of labels (some match, some do not) plus random ones.
    src = rng.integers(0, n_lab, n_pred)
    X = lab.as_matrices()[src]
    noise = Rotation.from_rotvec(rng.normal(0, 0.35, (n_pred, 3))).as_matrix()
    X[:, :3, :3] = X[:, :3, :3] @ noise
    X[:, :3, 3] += rng.normal(0, 0.015, (n_pred, 3))
    flip = rng.random(n_pred) < 0.5
    X[flip, :3, :3] = X[flip, :3, :3] @ FLIP
    pred = GraspSet.from_matrices(X, 0.05, frame="world", depths=rng.uniform(0, 0.04, n_pred))
    want = _naive_rule(pred, lab, 0.025, math.radians(30))
    assert 0 < want.any(axis=1).sum() < n_pred  # the case has both outcomes
    got = rule_match(pred, lab)
    np.testing.assert_array_equal(got.prediction_matched, want.any(axis=1))
    first = np.where(want.any(axis=0), want.argmax(axis=0), n_pred)
    np.testing.assert_array_equal(got.first_match, first)
    # Moving both sets by one rigid transform changes nothing.
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    moved = rule_match(pred.transformed(T, "other"), lab.transformed(T, "other"))
    np.testing.assert_array_equal(moved.prediction_matched, got.prediction_matched)


def _random_poses(n: int, rng: np.random.Generator, spread: float) -> np.ndarray:
    X = np.tile(np.eye(4), (n, 1, 1))
    X[:, :3, :3] = Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_matrix()
    X[:, :3, 3] = rng.uniform(-spread, spread, (n, 3))
    return X
