import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from coopdrake.systems.payload_limits import (
    PayloadLimits,
    eq14_capacity,
    joint_torque_box_scale,
    payload_capacity,
    wrench_limit_profile,
)
from tests.oracles import capacity_by_inverse_dynamics, inverse_dynamics_torques

L1, L2 = 0.5, 0.3  # m
TAU_MAX = np.array([10.0, 4.0])  # N·m
PLANAR_ARM_SDF = f"""<?xml version="1.0"?>
<sdf version="1.7"><model name="planar">
  <link name="base"/>
  <joint name="weld" type="fixed"><parent>world</parent><child>base</child></joint>
  <link name="upper"><inertial><mass>1</mass><pose>{L1 / 2} 0 0 0 0 0</pose>
    <inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz>
    <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>
  <joint name="shoulder" type="revolute"><parent>base</parent><child>upper</child>
    <axis><xyz>0 0 1</xyz><limit><effort>{TAU_MAX[0]}</effort></limit></axis></joint>
  <link name="lower"><pose>{L1} 0 0 0 0 0</pose><inertial><mass>1</mass>
    <inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz>
    <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial></link>
  <joint name="elbow" type="revolute"><parent>upper</parent><child>lower</child>
    <axis><xyz>0 0 1</xyz><limit><effort>{TAU_MAX[1]}</effort></limit></axis></joint>
  <frame name="tool" attached_to="lower">
    <pose relative_to="lower">{L2} 0 0 0 0 0</pose></frame>
</model></sdf>"""


def planar_jacobian(q1: float, q2: float) -> np.ndarray:
    """By hand: tool velocity (v_x, v_y, v_z, w_x, w_y, w_z) per joint rate."""
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    return np.array(
        [
            [-L1 * s1 - L2 * s12, -L2 * s12],
            [L1 * c1 + L2 * c12, L2 * c12],
            [0.0, 0.0],
            [0.0, 0.0],
            [0.0, 0.0],
            [1.0, 1.0],
        ]
    )


def test_capacity_of_a_two_link_planar_arm_by_hand():
    q1, q2 = 0.3, 0.6
    J = planar_jacobian(q1, q2)
    # f_x alone needs tau = (J_x1 f, J_x2 f): the tighter joint decides.
    f_x = min(TAU_MAX[0] / abs(J[0, 0]), TAU_MAX[1] / abs(J[0, 1]))
    f_y = min(TAU_MAX[0] / abs(J[1, 0]), TAU_MAX[1] / abs(J[1, 1]))
    t_z = min(TAU_MAX[0], TAU_MAX[1])
    expected = [f_x, f_y, np.inf, np.inf, np.inf, t_z]
    np.testing.assert_allclose(payload_capacity(J, TAU_MAX), expected)
    assert f_x == pytest.approx(4.0 / (L2 * np.sin(0.9)))


def test_capacity_keeps_every_joint_within_its_limit_with_one_at_it():
    rng = np.random.default_rng(2)
    J = rng.normal(size=(6, 7))
    tau_max = rng.uniform(10.0, 300.0, 7)
    capacity = payload_capacity(J, tau_max)
    for axis in range(6):
        torques = np.abs(J.T @ (capacity[axis] * np.eye(6)[axis]))
        assert np.all(torques <= tau_max * (1 + 1e-12))
        assert np.isclose(torques / tau_max, 1.0).any()


def test_eq_14_agrees_only_for_an_uncoupled_arm():
    tau_max = np.arange(1.0, 7.0)
    J = np.diag([2.0, 1.0, 0.5, 1.0, 4.0, 1.0])
    np.testing.assert_allclose(eq14_capacity(J, tau_max), payload_capacity(J, tau_max))
    coupled = np.eye(6)
    coupled[0, 1] = coupled[1, 0] = 1.0
    coupled[1, 1] = -1.0
    # J^-T tau puts joints 1 and 2 at their limits with only |f_y| = 0.5 N,
    # though f_y alone can reach min(1, 2) = 1 N.
    assert eq14_capacity(coupled, tau_max)[1] == pytest.approx(0.5)
    assert payload_capacity(coupled, tau_max)[1] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "J, tau_max, message",
    [
        (np.ones((5, 2)), [1.0, 1.0], r"J must have shape \(6, n\)"),
        (np.ones((7, 2)), [1.0, 1.0], r"J must have shape \(6, n\)"),
        (np.ones(6), [1.0], r"J must have shape \(6, n\)"),
        (np.ones((6, 2, 1)), [1.0, 1.0], r"J must have shape \(6, n\)"),
        (np.ones((6, 2)), [1.0], r"tau_max must have shape \(2,\)"),
        (np.ones((6, 2)), [1.0, 1.0, 1.0], r"tau_max must have shape \(2,\)"),
        (np.ones((6, 2)), [1.0, 0.0], "tau_max must be finite and > 0"),
        (np.ones((6, 2)), [1.0, -3.0], "tau_max must be finite and > 0"),
        (np.full((6, 2), np.nan), [1.0, 1.0], "J must be finite"),
    ],
)
def test_bad_input_is_named(J, tau_max, message):
    with pytest.raises(ValueError, match=message):
        payload_capacity(J, tau_max)


def make_planar_plant():
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(PLANAR_ARM_SDF, "sdf")
    plant.Finalize()
    return plant


def test_payload_limits_system_uses_the_tool_jacobian_in_the_object_frame():
    plant = make_planar_plant()
    q = np.array([0.3, 0.6])
    R_WT = RotationMatrix.MakeZRotation(q.sum()).matrix()
    J_W = planar_jacobian(*q)
    cases = [(None, R_WT.T), (RotationMatrix.MakeZRotation(q.sum()), np.eye(3))]
    for R_OT, R_OW in cases:
        dut = PayloadLimits(plant, plant.GetFrameByName("tool"), R_OT)
        context = dut.CreateDefaultContext()
        dut.get_input_port_arm_state().FixValue(context, np.r_[q, 0.0, 0.0])
        rotate = np.kron(np.eye(2), R_OW)
        expected = payload_capacity(rotate @ J_W, TAU_MAX)
        expected = np.minimum(expected, 1e4)
        np.testing.assert_allclose(
            dut.get_output_port_wrench_limits().Eval(context), expected, rtol=1e-9
        )


def test_payload_limits_contexts_are_independent():
    plant = make_planar_plant()
    dut = PayloadLimits(plant, plant.GetFrameByName("tool"))
    first, second = dut.CreateDefaultContext(), dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(first, [0.3, 0.6, 0, 0])
    dut.get_input_port_arm_state().FixValue(second, [1.0, -0.4, 0, 0])
    limits_first = dut.get_output_port_wrench_limits().Eval(first).copy()
    dut.get_output_port_wrench_limits().Eval(second)
    np.testing.assert_array_equal(
        dut.get_output_port_wrench_limits().Eval(first), limits_first
    )
    assert not np.allclose(
        limits_first, dut.get_output_port_wrench_limits().Eval(second)
    )


def test_payload_limits_need_a_finalized_plant():
    with pytest.raises(ValueError, match="finalized"):
        PayloadLimits(MultibodyPlant(0.0), None)


def test_limit_profile_steps_and_ramps():
    profile = wrench_limit_profile(
        [50.0, 40.0], [(1.0, 0.0, 1, 12.0), (2.0, 1.0, 0, 20.0)]
    )
    values = profile.vector_values([0.0, 0.999, 1.001, 2.0, 2.5, 3.0, 10.0])
    np.testing.assert_allclose(values[1], [40, 40, 12, 12, 12, 12, 12], atol=1e-9)
    np.testing.assert_allclose(values[0], [50, 50, 50, 50, 35, 20, 20], atol=1e-9)


def test_limit_profile_rejects_overlaps_and_bad_values():
    with pytest.raises(ValueError, match="must not overlap"):
        wrench_limit_profile([1.0, 1.0], [(0.0, 2.0, 0, 0.5), (1.0, 0.0, 1, 0.5)])
    with pytest.raises(ValueError, match="index"):
        wrench_limit_profile([1.0, 1.0], [(0.0, 0.0, 5, 0.5)])
    with pytest.raises(ValueError, match="initial_limits"):
        wrench_limit_profile([1.0, -1.0])


def test_the_capacity_is_the_effort_the_arm_s_weight_leaves_at_the_edge():
    generator = np.random.default_rng(4)
    J = generator.normal(size=(6, 7))
    J[4, 5] = 0.0  # joint 6 does not resist t_y
    tau_max = np.array([87.0, 87.0, 60.0, 40.0, 12.0, 12.0, 9.0])
    tau_g = np.array([-5.0, 70.0, 0.0, -39.0, 1.0, 12.0, -0.5])  # joint 6: none left
    capacity = payload_capacity(J, tau_max, tau_g)
    for axis in range(6):
        # Just inside, and just outside (1e-9 N past a capacity of 0).
        edges = ((capacity[axis] * (1.0 - 1e-9), True),
                 (max(capacity[axis] * (1.0 + 1e-6), 1e-9), False))  # fmt: skip
        for value, inside in edges:
            torques = [-tau_g + J[axis] * sign * value for sign in (1.0, -1.0)]
            within = all(np.all(np.abs(tau) <= tau_max) for tau in torques)
            assert within == inside, (axis, value)
    # Joint 6 has no effort left: every axis it resists has no capacity.
    assert np.all(capacity[[0, 1, 2, 3, 5]] == 0.0) and capacity[4] > 0.0
    np.testing.assert_array_equal(
        payload_capacity(J, tau_max), payload_capacity(J, tau_max, np.zeros(7))
    )
    for wrong in (tau_g[:6], np.r_[tau_g, 0.0]):
        with pytest.raises(ValueError, match=r"tau_g must have shape \(7,\)"):
            payload_capacity(J, tau_max, wrong)


def planar_arm_in_its_plane_s_gravity():
    """(plant, tool frame, q, R_OT): the planar arm with gravity in its plane,
    at a posture and tool orientation that align no axes."""
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(PLANAR_ARM_SDF, "sdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, -9.81, 0.0])
    plant.Finalize()
    R_OT = RotationMatrix(RollPitchYaw(0.4, -0.9, 1.3))
    return plant, plant.GetFrameByName("tool"), np.array([0.3, 0.6]), R_OT


def test_the_system_leaves_gravity_and_caps_the_force_at_the_rating():
    plant, tool, q, R_OT = planar_arm_in_its_plane_s_gravity()
    expected = np.minimum(capacity_by_inverse_dynamics(plant, tool, q, R_OT), 1e4)
    dut = PayloadLimits(plant, tool, R_OT)
    context = dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(context, np.r_[q, 0.0, 0.0])
    limits = dut.get_output_port_wrench_limits().Eval(context)
    np.testing.assert_allclose(limits, expected, rtol=1e-9)
    assert limits[:3].max() > 5.0
    rated = PayloadLimits(plant, tool, R_OT, max_force=5.0)
    context = rated.CreateDefaultContext()
    rated.get_input_port_arm_state().FixValue(context, np.r_[q, 0.0, 0.0])
    capped = rated.get_output_port_wrench_limits().Eval(context)
    np.testing.assert_allclose(capped[:3], np.minimum(expected[:3], 5.0), rtol=1e-9)
    np.testing.assert_allclose(capped[3:], expected[3:], rtol=1e-9)
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="max_force must be finite and > 0 N"):
            PayloadLimits(plant, tool, max_force=bad)


def corners(box: np.ndarray) -> np.ndarray:
    """Every corner of the box |h_k| <= box_k (64, 6)."""
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6)).reshape(6, -1).T
    return signs * box


def test_no_corner_of_the_joint_torque_box_saturates_a_joint():
    generator = np.random.default_rng(11)
    J = generator.normal(size=(6, 7))
    tau_max = np.array([87.0, 87.0, 60.0, 40.0, 12.0, 12.0, 9.0])
    tau_g = np.array([-5.0, 40.0, 0.0, -19.0, 1.0, 3.0, -0.5])
    box = payload_capacity(J, tau_max, tau_g)
    margin = 0.05
    s = joint_torque_box_scale(J, tau_max, tau_g, box, margin)
    assert 0.0 < s < 1.0
    # The torque that holds the arm is -tau_g; each corner adds J^T h.
    torques = -tau_g + corners(s * box) @ J
    usage = np.abs(torques) / ((1.0 - margin) * tau_max)
    assert usage.max() == pytest.approx(1.0, abs=1e-12)  # one joint at its edge
    # Item 4's box alone saturates a joint at some corner.
    assert (np.abs(-tau_g + corners(box) @ J) / tau_max).max() > 1.0
    # Room everywhere: 1. No room at a joint: 0. Nothing resisted: 1.
    assert joint_torque_box_scale(J, 1e6 * tau_max, tau_g, box, margin) == 1.0
    starved = tau_g.copy()
    starved[3] = -tau_max[3]
    assert joint_torque_box_scale(J, tau_max, starved, box, margin) == 0.0
    assert joint_torque_box_scale(0 * J, tau_max, tau_g, box, margin) == 1.0
    # A joint no wrench loads does not bind, even with no room left.
    idle = J.copy()
    idle[:, 2] = 0.0
    no_room = tau_g.copy()
    no_room[2] = -tau_max[2]
    assert joint_torque_box_scale(idle, tau_max, no_room, box, margin) == (
        joint_torque_box_scale(idle, tau_max, tau_g, box, margin)
    )
    # Small efforts (every joint's demand below 1 N·m) bind all the same.
    small = joint_torque_box_scale(J, tau_max / 100, tau_g / 100, box / 100, margin)
    assert (np.abs(J).T @ (box / 100)).max() < 1.0
    usage = np.abs(-tau_g / 100 + corners(small * box / 100) @ J) / (
        (1.0 - margin) * tau_max / 100
    )
    assert usage.max() == pytest.approx(1.0, abs=1e-12)


def test_the_system_s_joint_torque_box_is_held_by_inverse_dynamics():
    plant, tool, q, R_OT = planar_arm_in_its_plane_s_gravity()
    margin = 0.1
    dut = PayloadLimits(plant, tool, R_OT, margin=margin)
    context = dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(context, np.r_[q, 0.0, 0.0])
    box = dut.get_output_port_wrench_limits().Eval(context)
    # Axes no joint resists keep their cap; every corner of the rest holds.
    resisted = box < 1e4 * (1 - 1e-12)
    inner = np.where(resisted, box, 0.0)
    usage = [
        np.abs(inverse_dynamics_torques(plant, tool, q, R_OT, h))
        / ((1 - margin) * TAU_MAX)
        for h in corners(inner)
    ]
    assert np.max(usage) == pytest.approx(1.0, abs=1e-9)
    per_axis = np.minimum(capacity_by_inverse_dynamics(plant, tool, q, R_OT), 1e4)
    assert np.all(box <= per_axis * (1 + 1e-12))
    for bad in (-0.1, 1.0, 1.5, np.nan):
        with pytest.raises(ValueError, match=r"margin must be in \[0, 1\)"):
            PayloadLimits(plant, tool, margin=bad)
    PayloadLimits(plant, tool, margin=0.0)  # no reserve: allowed
