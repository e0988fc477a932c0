"""The UR5e model against Universal Robots' DH kinematics and published parameters."""

import numpy as np
import pytest

from planning.kinematics import fk_base_link
from station.arm_control import ARM_JOINTS, make_controller_plant, model_fk_errors


@pytest.fixture(scope="module")
def arm():
    plant = make_controller_plant(None)
    return plant, plant.CreateDefaultContext()


def test_fk_matches_dh_for_random_joint_angles():
    pos, rot = model_fk_errors(200, seed=42)
    assert pos < 1e-9 and rot < 1e-7


def test_dh_reference_itself_is_right_at_zero():
    # At q = 0 the UR5e stretches along -x of the DH base: x = a2 + a3, y = -(d4 + d6)... in
    # base_link (rotated pi) the flange sits at (0.8172, 0.2329, 0.0628).
    X = fk_base_link(np.zeros(6))
    np.testing.assert_allclose(
        X[:3, 3], [0.425 + 0.3922, 0.1333 + 0.0996, 0.1625 - 0.0997], atol=1e-12
    )


def test_published_limits_masses_and_names(arm):
    plant, _ = arm
    expected_effort = [150, 150, 150, 28, 28, 28]
    masses = [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
    for name, effort, mass in zip(ARM_JOINTS, expected_effort, masses, strict=True):
        joint = plant.GetJointByName(name)
        lim = np.pi if name == "elbow_joint" else 2 * np.pi
        assert joint.position_lower_limits()[0] == pytest.approx(-lim)
        assert joint.position_upper_limits()[0] == pytest.approx(lim)
        assert joint.velocity_upper_limits()[0] == pytest.approx(np.pi)
        assert joint.child_body().default_mass() == pytest.approx(mass)
        act = plant.GetJointActuatorByName(f"{name}_motor")
        assert act.effort_limit() == pytest.approx(effort)
    for frame in ("base_link", "tool0"):
        assert plant.HasFrameNamed(frame)
