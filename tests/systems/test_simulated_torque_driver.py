import numpy as np

from coopdrake.systems.driver_torque_command import driver_command
from coopdrake.systems.simulated_torque_driver import (
    SimulatedTorqueDriver,
    driver_torque,
)
from tests.systems.planar_arm import gravity_forces, planar_arm
from tests.systems.test_payload_limits import TAU_MAX

KP, KD, PERIOD = 100.0, 10.0, 1e-3
Q0, TAU0 = np.array([0.2, 0.5]), np.array([1.5, -0.5])


def driver():
    plant, _ = planar_arm()
    system = SimulatedTorqueDriver(plant, Q0, TAU0, PERIOD, kp=KP, kd=KD)
    return system, system.CreateDefaultContext()


def drive(system, context, q, v, tau_cmd, active):
    system.get_input_port_arm_state().FixValue(context, np.concatenate((q, v)))
    system.get_input_port_torque_command().FixValue(context, tau_cmd)
    system.get_input_port_command_active().FixValue(context, [1.0 if active else 0.0])
    return system.get_output_port_actuation().Eval(context).copy()


def update(system, context):
    """One periodic update of the hold state, as the simulator does it."""
    context.SetDiscreteState(
        system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().value()
    )


def test_a_command_round_trips_to_the_torque_the_controller_wanted():
    q, tau = np.array([0.9, -0.3]), np.array([4.0, 1.0])
    sent = driver_command(tau, gravity_forces(q), TAU_MAX, True)
    system, context = driver()
    np.testing.assert_allclose(drive(system, context, q, [0, 0], sent, True), tau)


def test_before_any_command_it_holds_q0_with_the_initial_torque():
    system, context = driver()
    q, v = Q0 + [0.01, -0.02], np.array([0.1, 0.0])
    tau = drive(system, context, q, v, [9.0, 9.0], active=False)
    np.testing.assert_allclose(tau, TAU0 + KP * (Q0 - q) - KD * v)


def test_when_commands_stop_it_holds_where_they_stopped_with_the_last_torque():
    system, context = driver()
    q_last, tau = np.array([0.6, -0.4]), np.array([2.0, 0.5])
    sent = driver_command(tau, gravity_forces(q_last), TAU_MAX, True)
    drive(system, context, q_last, [0, 0], sent, active=True)
    update(system, context)
    q = q_last + [0.05, 0.0]
    held = drive(system, context, q, [0, 0], sent, active=False)
    np.testing.assert_allclose(held, tau + KP * (q_last - q), atol=1e-12)


def test_the_applied_torque_never_exceeds_the_effort_limits():
    np.testing.assert_allclose(
        driver_torque([50.0, -50.0], np.zeros(2), TAU_MAX, True), [10.0, -4.0]
    )
    system, context = driver()
    held = drive(system, context, Q0 + [1.0, 1.0], [0, 0], [0, 0], active=False)
    np.testing.assert_allclose(held, -TAU_MAX)
