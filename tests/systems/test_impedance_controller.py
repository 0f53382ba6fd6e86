import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.tree import JacobianWrtVariable

from coopdrake.diagrams.cooperative_plant import make_controller_plant
from coopdrake.diagrams.scenario import Scenario
from coopdrake.systems.impedance_controller import (
    CartesianGains,
    CartesianImpedanceController,
)

STIFFNESS = [1500.0, 1500.0, 1500.0, 60.0, 60.0, 60.0]
DAMPING = [80.0, 80.0, 80.0, 4.0, 4.0, 4.0]


@pytest.fixture(scope="module")
def arm():
    scenario = Scenario()
    plant = make_controller_plant(scenario, 1).plant  # the light arm: 12 N·m wrist
    q = np.array(scenario.arms[1].q_nominal)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    tool = plant.GetFrameByName("tool")
    J = plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        tool,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    return (
        plant,
        q,
        tool.CalcPoseInWorld(context),
        J,
        plant.CalcGravityGeneralizedForces(context),
    )


def make(
    plant, q, nullspace=(0.0, 0.0), *, stiffness=STIFFNESS, damping=DAMPING, **kwargs
):
    """The controller of this file's arm: STIFFNESS, DAMPING and posture q
    unless the arguments (and ``kwargs``: q_nominal, R_OT) say otherwise."""
    return CartesianImpedanceController(
        plant,
        plant.GetFrameByName("tool"),
        CartesianGains(stiffness, damping, *nullspace),
        **({"q_nominal": q} | kwargs),
    )


def evaluate(dut, state, X_WT_desired, wrench):
    context = dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(context, state)
    dut.get_input_port_desired_tool_pose().FixValue(context, X_WT_desired)
    dut.get_input_port_desired_tool_spatial_velocity().FixValue(context, np.zeros(6))
    dut.get_input_port_desired_wrench().FixValue(context, wrench)
    return (
        dut.get_output_port_joint_torques().Eval(context).copy(),
        dut.get_output_port_torque_saturated().Eval(context).copy(),
    )


def test_at_the_target_the_torque_is_gravity_plus_j_transpose_f(arm):
    plant, q, X_WT, J, tau_g = arm
    dut = make(plant, q)
    h_O = np.array([0.5, -0.3, 10.0, 0.4, 0.1, -0.2])  # (f; t), O aligned with T
    R_WT = X_WT.rotation().matrix()
    f_W, t_W = R_WT @ h_O[:3], R_WT @ h_O[3:]
    tau, saturated = evaluate(dut, np.r_[q, np.zeros(7)], X_WT, h_O)
    np.testing.assert_allclose(tau, -tau_g + J[:3].T @ t_W + J[3:].T @ f_W, atol=1e-9)
    np.testing.assert_array_equal(saturated, 0.0)


def test_a_displaced_target_adds_the_stiffness_wrench(arm):
    plant, q, X_WT, J, tau_g = arm
    dut = make(plant, q)
    offset = RigidTransform(RollPitchYaw(0.0, 0.0, 0.01), [0.002, -0.001, 0.003])
    X_desired = RigidTransform(
        offset.rotation() @ X_WT.rotation(), X_WT.translation() + offset.translation()
    )
    tau, _ = evaluate(dut, np.r_[q, np.zeros(7)], X_desired, np.zeros(6))
    force = np.array(STIFFNESS[:3]) * offset.translation()
    torque = np.array(STIFFNESS[3:]) * np.array([0.0, 0.0, 0.01])
    np.testing.assert_allclose(
        tau, -tau_g + J[:3].T @ torque + J[3:].T @ force, atol=1e-6
    )


def test_the_posture_term_stays_in_the_null_space(arm):
    plant, q, X_WT, J, _ = arm
    q_nominal = q + np.array([0.1, -0.1, 0.2, 0.0, 0.1, 0.0, -0.2])
    with_posture = make(plant, q, nullspace=(10.0, 2.0), q_nominal=q_nominal)
    without = make(plant, q, q_nominal=q_nominal)
    state = np.r_[q, np.zeros(7)]
    tau_with, _ = evaluate(with_posture, state, X_WT, np.zeros(6))
    tau_without, _ = evaluate(without, state, X_WT, np.zeros(6))
    difference = tau_with - tau_without
    assert np.linalg.norm(difference) > 0.1
    # No task-space wrench: the difference is orthogonal to range(J^T).
    np.testing.assert_allclose(J @ difference, 0.0, atol=1e-9)


def test_torques_are_clipped_to_the_effort_limits(arm):
    plant, q, X_WT, _, _ = arm
    dut = make(plant, q)
    tau, saturated = evaluate(dut, np.r_[q, np.zeros(7)], X_WT, [0, 0, 0, 0, 0, 500.0])
    limits = plant.GetEffortUpperLimits()
    assert np.all(np.abs(tau) <= limits)
    assert saturated.max() == 1.0
    np.testing.assert_array_equal(saturated, (np.abs(tau) == limits) * 1.0)


def test_two_contexts_evaluate_independently(arm):
    plant, q, X_WT, _, _ = arm
    dut = make(plant, q)
    first, second = dut.CreateDefaultContext(), dut.CreateDefaultContext()
    for context, angles in ((first, q), (second, q + 0.05)):
        dut.get_input_port_arm_state().FixValue(context, np.r_[angles, np.zeros(7)])
        dut.get_input_port_desired_tool_pose().FixValue(context, X_WT)
        dut.get_input_port_desired_tool_spatial_velocity().FixValue(
            context, np.zeros(6)
        )
        dut.get_input_port_desired_wrench().FixValue(context, np.zeros(6))
    port = dut.get_output_port_joint_torques()
    before = port.Eval(first).copy()
    port.Eval(second)
    np.testing.assert_array_equal(port.Eval(first), before)
    assert not np.allclose(before, port.Eval(second))


@pytest.mark.parametrize(
    "stiffness, message",
    [
        ([1.0] * 5, r"stiffness must have shape \(6,\) or \(6, 6\)"),
        ([-1.0] * 6, "stiffness must be symmetric positive semidefinite"),
    ],
)
def test_bad_gains_are_named(arm, stiffness, message):
    plant, q, *_ = arm
    with pytest.raises(ValueError, match=message):
        make(plant, q, stiffness=stiffness)


def rotation_about(axis, angle) -> np.ndarray:
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix

    axis = np.asarray(axis, dtype=float)
    return RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis))).matrix()


def spd(seed: int, scale) -> np.ndarray:
    """A full symmetric positive definite 6x6 gain (translation; rotation)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    return np.diag(scale) + 0.3 * (A @ A.T) * np.sqrt(np.outer(scale, scale)) / 6


def drake_order(gain) -> np.ndarray:
    """(translation; rotation) 6x6 -> (rotation; translation)."""
    return np.roll(np.roll(gain, 3, axis=0), 3, axis=1)


def test_a_tool_turned_in_o_rotates_the_wrench_by_r_wt_r_to(arm):
    # The tool frame turned by R_OT in the object frame: the desired wrench,
    # given in O, acts in W through R_WO = R_WT R_OT^T.
    from pydrake.math import RotationMatrix

    plant, q, X_WT, J, tau_g = arm
    R_OT = rotation_about([0.2, 0.3, 1.0], 2.1)
    dut = make(plant, q, R_OT=RotationMatrix(R_OT))
    h_O = np.array([3.0, -1.0, 10.0, 0.4, -0.2, 0.3])
    R_WO = X_WT.rotation().matrix() @ R_OT.T
    f_W, t_W = R_WO @ h_O[:3], R_WO @ h_O[3:]
    tau, _ = evaluate(dut, np.r_[q, np.zeros(7)], X_WT, h_O)
    np.testing.assert_allclose(tau, -tau_g + J[:3].T @ t_W + J[3:].T @ f_W, atol=1e-9)
    # The same wrench with the tool aligned with O gives other torques.
    aligned, _ = evaluate(make(plant, q), np.r_[q, np.zeros(7)], X_WT, h_O)
    assert np.abs(aligned - tau).max() > 0.5


def test_full_6x6_gains_act_as_matrices_on_the_pose_error(arm):
    plant, q, X_WT, J, tau_g = arm
    K = spd(1, [1500.0] * 3 + [60.0] * 3)
    D = spd(2, [80.0] * 3 + [4.0] * 3)
    assert np.abs(K - np.diag(np.diag(K))).max() > 10.0  # truly coupled
    dut = make(plant, q, stiffness=K, damping=D)
    offset = RigidTransform(RollPitchYaw(0.004, -0.003, 0.01), [0.002, -0.001, 0.003])
    X_desired = RigidTransform(
        offset.rotation() @ X_WT.rotation(), X_WT.translation() + offset.translation()
    )
    tau, _ = evaluate(dut, np.r_[q, np.zeros(7)], X_desired, np.zeros(6))
    from coopdrake.systems.object_inverse_dynamics import rotation_vector

    error = np.r_[offset.translation(), rotation_vector(offset.rotation().matrix())]
    wrench = K @ error  # (force; torque) in W
    np.testing.assert_allclose(
        tau, -tau_g + J[:3].T @ wrench[3:] + J[3:].T @ wrench[:3], atol=1e-9
    )
    # Only the diagonal would give other torques.
    diagonal = np.diag(np.diag(K)) @ error
    assert (
        np.abs(J[:3].T @ diagonal[3:] + J[3:].T @ diagonal[:3] - (tau + tau_g)).max()
        > 0.05
    )


def test_velocities_enter_through_the_damping_and_the_null_space(arm):
    plant, q, X_WT, J, tau_g = arm
    D = spd(3, [80.0] * 3 + [4.0] * 3)
    K_null, D_null = 10.0, 2.0
    dut = make(plant, q, (K_null, D_null), damping=D)
    v = np.array([0.05, -0.1, 0.08, 0.12, -0.04, 0.2, -0.15])
    V_desired = np.array([0.01, -0.02, 0.03, 0.05, 0.02, -0.04])  # (w; v) in W
    context = dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(context, np.r_[q, v])
    dut.get_input_port_desired_tool_pose().FixValue(context, X_WT)
    dut.get_input_port_desired_tool_spatial_velocity().FixValue(context, V_desired)
    dut.get_input_port_desired_wrench().FixValue(context, np.zeros(6))
    tau = dut.get_output_port_joint_torques().Eval(context)
    # At the target pose: J^T D (V_d - J v) + N^T (-D_null v) - tau_g.
    task = drake_order(D) @ (V_desired - J @ v)
    N_T = np.eye(7) - J.T @ np.linalg.solve(J @ J.T, J)
    expected = J.T @ task + N_T @ (-D_null * v) - tau_g
    np.testing.assert_allclose(tau, expected, atol=1e-9)


def test_the_feedforward_is_the_law_at_zero_grasp_wrench(arm):
    # tau = feedforward + J^T F_W, with the target displaced, the joints
    # moving and the posture term on, so that every part of the law is in
    # the feedforward; a tool turned in O (not a half-turn) so that F_W is
    # the wrench rotated through R_WO = R_WT R_OT^T.
    from pydrake.math import RotationMatrix

    plant, q, X_WT, J, tau_g = arm
    R_OT = rotation_about([0.3, -0.5, 0.8], 0.7)
    dut = make(plant, q, (10.0, 2.0), R_OT=RotationMatrix(R_OT))
    offset = RigidTransform(RollPitchYaw(0.01, -0.02, 0.015), [0.003, -0.002, 0.001])
    X_desired = RigidTransform(
        offset.rotation() @ X_WT.rotation(), X_WT.translation() + offset.translation()
    )
    v = np.array([0.02, -0.05, 0.04, 0.06, -0.02, 0.1, -0.07])
    h_O = np.array([1.5, -0.7, 9.0, 0.3, -0.25, 0.1])
    context = dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(context, np.r_[q, v])
    dut.get_input_port_desired_tool_pose().FixValue(context, X_desired)
    dut.get_input_port_desired_tool_spatial_velocity().FixValue(context, np.zeros(6))
    dut.get_input_port_desired_wrench().FixValue(context, h_O)
    tau = dut.get_output_port_joint_torques().Eval(context)
    feedforward = dut.get_output_port_feedforward_torques().Eval(context)
    R_WO = X_WT.rotation().matrix() @ R_OT.T
    J_T_F = J[:3].T @ (R_WO @ h_O[3:]) + J[3:].T @ (R_WO @ h_O[:3])
    assert np.all(np.abs(tau) < plant.GetEffortUpperLimits())  # not clipped
    np.testing.assert_allclose(tau, feedforward + J_T_F, atol=1e-9)
    assert np.abs(feedforward + tau_g).max() > 0.5  # impedance and posture in it
    ports = {dut.get_input_port(i).get_name(): i for i in range(dut.num_input_ports())}
    output = dut.get_output_port_feedforward_torques().get_index()
    assert not dut.HasDirectFeedthrough(ports["desired_wrench"], output)
    assert dut.HasDirectFeedthrough(ports["arm_state"], output)


def test_the_posture_is_a_parameter_of_the_context(arm):
    plant, q, X_WT, J, _ = arm
    q_other = q + np.array([0.2, -0.1, 0.15, 0.05, -0.2, 0.1, 0.3])
    built_with, set_later = (
        make(plant, q_other, (10.0, 2.0)),
        make(plant, q, (10.0, 2.0)),
    )
    state = np.r_[q, np.zeros(7)]
    expected, _ = evaluate(built_with, state, X_WT, np.zeros(6))
    context = set_later.CreateDefaultContext()
    set_later.set_posture(context, q_other)
    set_later.get_input_port_arm_state().FixValue(context, state)
    set_later.get_input_port_desired_tool_pose().FixValue(context, X_WT)
    set_later.get_input_port_desired_tool_spatial_velocity().FixValue(
        context, np.zeros(6)
    )
    set_later.get_input_port_desired_wrench().FixValue(context, np.zeros(6))
    tau = set_later.get_output_port_joint_torques().Eval(context)
    np.testing.assert_array_equal(tau, expected)
    unchanged, _ = evaluate(set_later, state, X_WT, np.zeros(6))
    assert np.abs(unchanged - tau).max() > 0.1
    with pytest.raises(ValueError, match="q_nominal must have shape"):
        set_later.set_posture(context, q[:6])


def test_joint_damping_is_compensated_as_D_v(arm):
    plant, q, X_WT, _, _ = arm
    v = np.array([0.3, -0.2, 0.5, -0.4, 0.1, 0.25, -0.35])
    D = np.array([10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 0.0])  # xarm7.urdf's, one 0
    h_O = np.array([0.5, -0.3, 10.0, 0.4, 0.1, -0.2])
    state = np.r_[q, v]
    plain, clipped = evaluate(make(plant, q), state, X_WT, h_O)
    damped, clipped_damped = evaluate(make(plant, q, joint_damping=D), state, X_WT, h_O)
    # Within the effort limits, exactly tau + D v (the passive -D v undone).
    assert not clipped.any() and not clipped_damped.any()
    np.testing.assert_allclose(damped - plain, D * v, rtol=1e-12, atol=1e-12)
    zero, _ = evaluate(make(plant, q, joint_damping=np.zeros(7)), state, X_WT, h_O)
    np.testing.assert_array_equal(zero, plain)
    with pytest.raises(ValueError, match=r"joint_damping must be >= 0"):
        make(plant, q, joint_damping=-np.ones(7) * 1e-9)
    with pytest.raises(ValueError, match=r"joint_damping must have shape \(7,\)"):
        make(plant, q, joint_damping=D[:6])


def test_the_feedforward_carries_the_damping_compensation(arm):
    plant, q, X_WT, _, _ = arm
    v = np.linspace(-0.3, 0.4, 7)
    D = np.linspace(1.0, 4.0, 7)

    def feedforward(dut):
        context = dut.CreateDefaultContext()
        dut.get_input_port_arm_state().FixValue(context, np.r_[q, v])
        dut.get_input_port_desired_tool_pose().FixValue(context, X_WT)
        velocity = dut.get_input_port_desired_tool_spatial_velocity()
        velocity.FixValue(context, np.zeros(6))
        return dut.get_output_port_feedforward_torques().Eval(context)

    np.testing.assert_allclose(
        feedforward(make(plant, q, joint_damping=D)) - feedforward(make(plant, q)),
        D * v,
        rtol=1e-12,
        atol=1e-12,
    )
