"""The arm controller: the stateless PD + inverse dynamics against Drake's
InverseDynamicsController, and against the control law written out by hand."""

import numpy as np
import pytest
from pydrake.systems.controllers import InverseDynamicsController

from perception.grasps.gripper import GRIPPER_PRESETS
from station.arm_control import make_arm_controller, make_controller_plant
from station.scenario import load_scenario
from station.station_builder import make_station

KP, KD = [400.0, 380.0, 360.0, 300.0, 250.0, 200.0], [40.0, 39.0, 38.0, 30.0, 25.0, 20.0]


def _torque(controller, x, xd, a):
    ctx = controller.CreateDefaultContext()
    controller.GetInputPort("estimated_state").FixValue(ctx, x)
    controller.GetInputPort("desired_state").FixValue(ctx, xd)
    controller.GetInputPort("desired_acceleration").FixValue(ctx, a)
    return controller.GetOutputPort("generalized_force").Eval(ctx).copy()


@pytest.mark.parametrize("gripper", [None, "robotiq_2f85"])
def test_stateless_controller_matches_drakes_and_the_law(gripper):
    """With ki = 0: no state, and tau = M(q) (a + Kp (q_d - q) + Kd (v_d - v)) + C(q, v) v
    - tau_g(q) + b v (b: the joints' damping), equal to Drake's InverseDynamicsController
    with zero integral gain, at random states far from the desired one."""
    spec = GRIPPER_PRESETS[gripper]() if gripper else None
    ours = make_arm_controller(spec, KP, [0.0] * 6, KD)
    assert ours.CreateDefaultContext().num_continuous_states() == 0
    plant = make_controller_plant(spec)
    drakes = InverseDynamicsController(
        plant, np.array(KP), np.zeros(6), np.array(KD), has_reference_acceleration=True
    )
    pctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    for _ in range(5):
        x, xd = rng.uniform(-2, 2, 12), rng.uniform(-2, 2, 12)
        a = rng.uniform(-3, 3, 6)
        tau = _torque(ours, x, xd, a)
        np.testing.assert_allclose(tau, _torque(drakes, x, xd, a), rtol=1e-10, atol=1e-9)
        plant.SetPositionsAndVelocities(pctx, x)
        vd = a + np.array(KP) * (xd[:6] - x[:6]) + np.array(KD) * (xd[6:] - x[6:])
        M, Cv = plant.CalcMassMatrix(pctx), plant.CalcBiasTerm(pctx)
        damping = np.array(
            [
                plant.get_joint(j).default_damping()
                for j in plant.GetJointIndices()
                if plant.get_joint(j).num_velocities() == 1
            ]
        )
        law = M @ vd + Cv - plant.CalcGravityGeneralizedForces(pctx) + damping * x[6:]
        np.testing.assert_allclose(tau, law, rtol=1e-10, atol=1e-9)
        assert np.abs(tau).max() > 1.0


def test_an_integral_gain_keeps_the_integrator():
    controller = make_arm_controller(None, KP, [5.0] * 6, KD)
    assert controller.CreateDefaultContext().num_continuous_states() == 6


def test_the_default_station_has_no_continuous_state():
    """Every state of the default clutter station is discrete or abstract, so the simulator
    steps at the plant's period with no integrator between steps."""
    station = make_station(load_scenario(scenario_name="clutter"), cameras=False)
    assert station.diagram.CreateDefaultContext().num_continuous_states() == 0
