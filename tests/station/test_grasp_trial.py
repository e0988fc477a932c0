"""Simulated grasp trials (GPNet protocol): outcomes, determinism, batching."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform

from perception.grasps.grasp_set import GraspSet
from perception.grasps.gripper import GripperSpec
from station.errors import ScenarioError
from station.objects.geometry import ObjectGeometry, Piece, mass_properties_of_pieces, pose_matrix
from station.trials import TrialConfig, TrialConfigError, TrialOutcome, run_grasp_trials

SPEC = GripperSpec()


def _box(name: str, size: tuple[float, float, float], density: float) -> ObjectGeometry:
    """A box resting on z = 0 (object frame at its bottom centre)."""
    pieces = [Piece("box", size, pose_matrix(xyz=(0, 0, size[2] / 2)))]
    mass, com, inertia = mass_properties_of_pieces(pieces, density)
    return ObjectGeometry(name, "cuboid", pieces, mass, com, inertia, dimensions={"z": size[2]})


BOX = _box("box", (0.05, 0.08, 0.04), 600.0)  # 96 g wooden block
BAR = _box("bar", (0.04, 0.16, 0.06), 2700.0)  # 1.04 kg aluminium bar


def _top_down(p_centre, closing=(1.0, 0.0, 0.0), width=0.06, depth=0.02) -> np.ndarray:
    """A graspnetAPI pose approaching straight down whose jaws close on p_centre."""
    x = np.array([0.0, 0.0, -1.0])
    y = np.asarray(closing, dtype=float)
    X = np.eye(4)
    X[:3, :3] = np.c_[x, y, np.cross(x, y)]
    X[:3, 3] = np.asarray(p_centre, dtype=float) - depth * x
    return X


def _grasps(*poses, width=0.06) -> GraspSet:
    return GraspSet.from_matrices(np.array(poses), width, frame="world", depths=0.02)


GOOD = _top_down((0.0, 0.0, 0.02))  # across the 50 mm side, at mid height
IN_AIR = _top_down((0.0, 0.15, 0.02))  # 15 cm beside the box


def test_antipodal_grasp_on_a_box_succeeds():
    r = run_grasp_trials(BOX, np.eye(4), _grasps(GOOD), SPEC)
    assert r.outcomes.tolist() == [TrialOutcome.SUCCESS]
    assert r.success.tolist() == [True]
    # Held across the 50 mm side, squeezed a little into the compliant pads and box.
    assert 0.045 < r.final_widths[0] < 0.0502
    assert r.object_lift[0] == pytest.approx(0.10, abs=0.005)
    assert "success 1" in r.summary()


def test_grasp_in_empty_air_is_missed():
    r = run_grasp_trials(BOX, RigidTransform(), _grasps(IN_AIR), SPEC)
    assert r.outcomes.tolist() == [TrialOutcome.MISSED]
    assert abs(r.object_lift[0]) < 1e-3, "the box stays on the table"


def test_fingers_starting_inside_the_object_are_start_in_collision():
    # The pre-grasp (5 cm back along the approach) puts the nearly closed fingers in the box.
    inside = _top_down((0.0, 0.0, 0.02 - 0.05))
    ok = _top_down((0.0, 0.0, 0.02))
    r = run_grasp_trials(BOX, np.eye(4), _grasps(inside, ok, width=0.02), SPEC)
    assert r.outcomes[0] == TrialOutcome.START_IN_COLLISION
    assert np.isnan(r.final_widths[0]), "not simulated"
    assert r.outcomes[1] != TrialOutcome.START_IN_COLLISION


def test_obstacle_at_the_start_pose_is_start_in_collision():
    # A second box welded where the gripper's housing would start.
    X_obstacle = pose_matrix(xyz=(0.0, 0.0, 0.12))
    r = run_grasp_trials(BOX, np.eye(4), _grasps(GOOD), SPEC, obstacles=[(BOX, X_obstacle)])
    assert r.outcomes.tolist() == [TrialOutcome.START_IN_COLLISION]


def test_heavy_slippery_bar_squeezed_softly_drops():
    # 1.04 kg bar, pads and bar at mu 0.2, 15 N per finger: friction 2 * 0.2 * 15 = 6 N
    # cannot carry its 10.2 N weight, so it slides out during the lift. With the default
    # pads (mu 1.0 on the bar's 0.6: 0.75 combined) and 100 N the same grasp holds.
    grasp = _grasps(_top_down((0.0, 0.0, 0.03)), width=0.05)
    weak = TrialConfig.of(force_limit=15.0, pad_friction=0.2, object_friction=0.2)
    r = run_grasp_trials(BAR, np.eye(4), grasp, SPEC, weak)
    assert r.outcomes.tolist() == [TrialOutcome.DROPPED]
    assert r.object_lift[0] < 0.05
    strong = run_grasp_trials(BAR, np.eye(4), grasp, SPEC)
    assert strong.outcomes.tolist() == [TrialOutcome.SUCCESS]


def test_same_seed_same_result():
    g = _grasps(GOOD, IN_AIR)
    a = run_grasp_trials(BOX, np.eye(4), g, SPEC, seed=3)
    b = run_grasp_trials(BOX, np.eye(4), g, SPEC, seed=3)
    for field in ("outcomes", "final_widths", "grasp_widths", "object_lift"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_batch_equals_singles():
    inside = _top_down((0.0, 0.0, 0.02 - 0.05))
    corner = _top_down((0.0, 0.035, 0.02))  # the pads catch only the box's end
    g = GraspSet.concatenate([_grasps(GOOD, IN_AIR, corner), _grasps(inside, width=0.02)])
    batch = run_grasp_trials(BOX, np.eye(4), g, SPEC, TrialConfig.of(batch_size=4))
    singles = run_grasp_trials(BOX, np.eye(4), g, SPEC, TrialConfig.of(batch_size=1))
    np.testing.assert_array_equal(batch.outcomes, singles.outcomes)
    np.testing.assert_allclose(batch.final_widths, singles.final_widths, atol=2e-4)
    np.testing.assert_allclose(batch.object_lift, singles.object_lift, atol=2e-3)
    assert batch.outcomes[1] == TrialOutcome.MISSED
    assert batch.outcomes[3] == TrialOutcome.START_IN_COLLISION


def test_object_pose_off_the_origin():
    # The object and grasp moved together give the same outcome.
    X_WO = pose_matrix((0, 0, 0.7), (0.4, -0.2, 0.0))
    g = _grasps(GOOD).transformed(X_WO, "world")
    r = run_grasp_trials(BOX, RigidTransform(X_WO), g, SPEC)
    assert r.outcomes.tolist() == [TrialOutcome.SUCCESS]


def test_bad_input_says_what_is_valid():
    with pytest.raises(ScenarioError, match="frame 'world'"):
        run_grasp_trials(BOX, np.eye(4), dataclasses.replace(_grasps(GOOD), frame="camera"), SPEC)
    with pytest.raises(TrialConfigError, match="physics.time_step must be a finite number > 0"):
        TrialConfig.of(time_step=0.0)
    with pytest.raises(TrialConfigError, match="contact_model must be one of"):
        TrialConfig.of(contact_model="soft")
    with pytest.raises(TrialConfigError, match="no field 'time_stp'; valid: .*time_step"):
        TrialConfig.of(time_stp=0.001)
    with pytest.raises(TrialConfigError, match="close_time must be a finite number"):
        TrialConfig.of(close_time=float("nan"))
    with pytest.raises(ScenarioError, match="4x4"):
        run_grasp_trials(BOX, np.eye(3), _grasps(GOOD), SPEC)


def test_empty_grasp_set():
    r = run_grasp_trials(BOX, np.eye(4), GraspSet.empty("world"), SPEC)
    assert len(r) == 0 and r.success_rate() == 0.0


@pytest.mark.slow
def test_benchmark_reports_rate_and_agreement():
    from station.bench.trials import benchmark_trials

    out = benchmark_trials(n=9, seed=0)
    assert out["trials"] == 9
    assert out["trials_per_s"] > 0
    assert 0.0 <= out["label_trial_agreement"] <= 1.0


def test_reference_config_agrees_on_clear_cases():
    ref = TrialConfig.reference()
    ph = ref.physics
    assert (ph.time_step, ph.pad_contact, ph.support_shape) == (0.002, "hydroelastic", "box")
    r = run_grasp_trials(BOX, np.eye(4), _grasps(GOOD, IN_AIR), SPEC, ref)
    assert r.outcomes.tolist() == [TrialOutcome.SUCCESS, TrialOutcome.MISSED]
    assert r.object_lift[0] == pytest.approx(0.10, abs=0.005)


def test_reused_plant_gives_the_same_trial_as_a_fresh_one():
    # One plant serves every trial of an object; a trial must not see the one before it.
    corner = _top_down((0.0, 0.035, 0.02))
    together = run_grasp_trials(BOX, np.eye(4), _grasps(GOOD, IN_AIR, corner, GOOD), SPEC)
    for i, pose in enumerate((GOOD, IN_AIR, corner, GOOD)):
        alone = run_grasp_trials(BOX, np.eye(4), _grasps(pose), SPEC)
        for field in ("outcomes", "final_widths", "grasp_widths", "object_lift"):
            np.testing.assert_array_equal(getattr(alone, field)[0], getattr(together, field)[i])


def test_pad_points_lie_in_the_pad_face():
    from station.gripper_model import PAD_POINT_RADIUS, pad_point_offsets, pad_spring_stiffness

    p = pad_point_offsets(SPEC, (3, 4))
    assert p.shape == (12, 2)
    r = PAD_POINT_RADIUS
    np.testing.assert_allclose(np.abs(p[:, 0]).max(), 0.5 * SPEC.pad_width - r)
    np.testing.assert_allclose(np.abs(p[:, 1]).max(), 0.5 * SPEC.pad_length - r)
    assert len({tuple(q) for q in np.round(p, 9)}) == 12, "no two points coincide"
    np.testing.assert_allclose(pad_point_offsets(SPEC, (1, 1)), [[0.0, 0.0]])
    # 5 MPa rubber, 22 x 37.5 mm, 7 mm thick.
    assert pad_spring_stiffness(SPEC) == pytest.approx(5e6 * 0.022 * 0.0375 / 0.007)
    assert TrialConfig().pad_stiffness_for(SPEC) == pad_spring_stiffness(SPEC)
    assert TrialConfig.of(pad_stiffness=1e5).pad_stiffness_for(SPEC) == 1e5


def test_hydroelastic_and_point_pads_hold_the_bar_alike():
    grasp = _grasps(_top_down((0.0, 0.0, 0.03)), width=0.05)
    for cfg in (TrialConfig(), TrialConfig.of(pad_contact="hydroelastic")):
        r = run_grasp_trials(BAR, np.eye(4), grasp, SPEC, cfg)
        assert r.outcomes.tolist() == [TrialOutcome.SUCCESS], cfg.physics.pad_contact
        assert r.object_lift[0] == pytest.approx(0.10, abs=0.01)


def test_new_options_say_what_is_valid():
    with pytest.raises(TrialConfigError, match="pad_contact must be one of hydroelastic, points"):
        TrialConfig.of(pad_contact="soft")
    with pytest.raises(TrialConfigError, match="support_shape must be one of half_space, box"):
        TrialConfig.of(support_shape="plane")
    with pytest.raises(TrialConfigError, match="needs object_compliance 'compliant'"):
        TrialConfig.of(object_compliance="rigid")
    TrialConfig.of(object_compliance="rigid", support_shape="box")
    with pytest.raises(TrialConfigError, match=r"pad_grid must be \[rows, cols\]"):
        TrialConfig.of(pad_grid=[0, 3])
    with pytest.raises(TrialConfigError, match="pad_stiffness must be a finite number > 0 or null"):
        TrialConfig.of(pad_stiffness=-1.0)


def test_trial_config_yaml_round_trip_and_partial_override():
    from pydrake.common.yaml import yaml_dump_typed

    from station.config_io import load_typed

    ref = TrialConfig.reference()
    back = load_typed(TrialConfig, "trial config", data=yaml_dump_typed(ref))
    assert back == ref
    part = load_typed(TrialConfig, "trial config", data="{physics: {time_step: 0.001}}")
    assert part.physics.time_step == 0.001 and part.protocol == TrialConfig().protocol


def test_open_to_max_needs_a_close_phase_long_enough_to_reach_the_object():
    # 2F-85: 85 mm open, 0.15 m/s close speed -> 0.23 s to reach a 50 mm object, then the
    # default 0.15 s of squeeze.
    narrow = _grasps(_top_down((0.0, 0.0, 0.03)), width=0.05)
    need = (SPEC.max_opening - 0.05) / SPEC.max_speed + 0.15
    with pytest.raises(TrialConfigError, match=f"close_time >= {need:.3f}"):
        run_grasp_trials(BAR, np.eye(4), narrow, SPEC, TrialConfig.of(open_to_max=True))
    ok = TrialConfig.of(open_to_max=True, close_time=need + 0.05)
    assert run_grasp_trials(BAR, np.eye(4), narrow, SPEC, ok).outcomes.tolist() == [
        TrialOutcome.SUCCESS
    ]
