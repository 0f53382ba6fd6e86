import numpy as np
import pytest

from coopdrake.systems.driver_torque_command import DriverTorqueCommand, driver_command
from tests.oracles import arm_alone
from tests.systems.planar_arm import gravity_forces, planar_arm
from tests.systems.test_payload_limits import TAU_MAX


def command(q, tau, compensates_gravity=True):
    plant, _ = planar_arm()
    system = DriverTorqueCommand(plant, compensates_gravity)
    context = system.CreateDefaultContext()
    system.get_input_port_arm_state().FixValue(context, np.concatenate((q, [0.0, 0.0])))
    system.get_input_port_joint_torques().FixValue(context, tau)
    return system.get_output_port_torque_command().Eval(context)


def test_the_command_adds_the_gravity_torque_a_compensating_driver_takes_off():
    q, tau = np.array([0.4, -0.7]), np.array([3.0, -1.0])
    np.testing.assert_allclose(command(q, tau), tau + gravity_forces(q), atol=1e-12)
    np.testing.assert_allclose(command(q, tau, compensates_gravity=False), tau)


def test_the_whole_torque_is_clipped_to_the_effort_limits_before():
    q = np.array([0.0, 0.0])
    sent = command(q, [25.0, -9.0])
    # The robot applies sent - tau_g: exactly the limits.
    np.testing.assert_allclose(sent - gravity_forces(q), [TAU_MAX[0], -TAU_MAX[1]])


@pytest.mark.parametrize("compensates", [True, False])
def test_driver_command_is_the_clip_plus_the_gravity_torque(compensates):
    tau_g = np.array([1.0, 2.0])
    sent = driver_command([12.0, 0.5], tau_g, TAU_MAX, compensates)
    np.testing.assert_allclose(sent, np.array([10.0, 0.5]) + compensates * tau_g)


def test_a_seven_joint_arm_compensates_by_default_with_its_own_gravity():
    # Seven joints (a state of 14, not the planar arm's 2 + 2 = 2 * 2 = 4),
    # and the default driver: one that compensates gravity.
    plant, _ = arm_alone("arm7.sdf")
    system = DriverTorqueCommand(plant)
    assert system.get_input_port_arm_state().size() == 14
    context = system.CreateDefaultContext()
    q = np.array([0.3, 0.8, -0.4, -1.2, 0.5, 0.9, -0.2])
    system.get_input_port_arm_state().FixValue(context, np.r_[q, np.zeros(7)])
    tau = np.linspace(-5.0, 5.0, 7)
    system.get_input_port_joint_torques().FixValue(context, tau)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    tau_g = plant.CalcGravityGeneralizedForces(plant_context)
    assert np.abs(tau_g).max() > 1.0
    np.testing.assert_allclose(
        system.get_output_port_torque_command().Eval(context), tau + tau_g, atol=1e-12
    )
