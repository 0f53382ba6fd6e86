"""GraspHandover and ContactForceSensor, each alone."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams.cooperative_plant import build_cooperative_plant
from coopdrake.diagrams.squeeze_stack import add_contact_sensor
from coopdrake.systems.contact_force_sensor import forces_on_object_O, split_force
from coopdrake.systems.grasp_handover import GraspHandover, handover_ramp
from tests.cases import planned


def test_the_ramp_hands_the_weight_over_smoothly():
    assert handover_ramp(0.0, 0.3) == 0.0 and handover_ramp(0.3, 0.3) == 1.0
    assert handover_ramp(0.15, 0.3) == pytest.approx(0.5)
    levers = np.array([[0.0, -0.02, 0.0], [0.0, 0.02, 0.0]])
    dut = GraspHandover(2, levers, BodyIndex(5), weight=14.7, duration=0.3)
    context = dut.CreateDefaultContext()
    forces = np.array([0.0, 10.0, 7.0, 0.0, -10.0, 7.0])
    dut.get_input_port_contact_forces().FixValue(context, forces)
    context.SetTime(0.15)
    wrench = dut.get_output_port_desired_wrench(0).Eval(context)
    np.testing.assert_allclose(wrench[:3], 0.5 * forces[:3])
    # The moment that puts the force at the contact point, not at T.
    np.testing.assert_allclose(wrench[3:], np.cross(levers[0], 0.5 * forces[:3]))
    (support,) = dut.get_output_port_support_force().Eval(context)
    assert int(support.body_index) == 5
    np.testing.assert_allclose(support.F_Bq_W.translational(), [0, 0, 0.5 * 14.7])
    context.SetTime(1.0)
    (support,) = dut.get_output_port_support_force().Eval(context)
    np.testing.assert_allclose(support.F_Bq_W.translational(), 0.0)


def test_bad_handover_parameters_are_named():
    with pytest.raises(ValueError, match="weight and duration must be > 0"):
        GraspHandover(2, np.zeros((2, 3)), BodyIndex(5), weight=14.7, duration=0.0)


def test_split_force_at_the_face_normal():
    normal, tangential = split_force(np.array([3.0, 4.0, 12.0]), np.array([0, 1, 0]))
    assert normal == 4.0 and tangential == pytest.approx(np.hypot(3.0, 12.0))


def test_the_contact_sensor_reads_the_fingertips_in_the_object_frame():
    scenario = planned(command="squeeze-box")
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, scenario)
    plant = cooperative.plant
    sensor = add_contact_sensor(builder, cooperative)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sensor_context = sensor.GetMyContextFromRoot(context)
    tips = sensor.get_output_port_fingertip_positions().Eval(sensor_context)
    # Fingertip centers one radius outside the contact points, along -N.
    expected = cooperative.p_OCs_O - 0.02 * cooperative.normals_O
    np.testing.assert_allclose(tips.reshape(2, 3), expected, atol=1e-9)
    # Push the object 1 mm toward arm 2's fingertip and take one step (a
    # discrete plant reports the contacts of its last step): only contact 2
    # presses, along its normal.
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for arm in cooperative.arms:
        plant.get_actuation_input_port(arm.model_instance).FixValue(
            plant_context, np.zeros(7)
        )
    X_WO = cooperative.X_WO
    plant.SetFreeBodyPose(
        plant_context,
        cooperative.object_body,
        type(X_WO)(X_WO.rotation(), X_WO.translation() + [0.0, 0.001, 0.0]),
    )
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(scenario.time_step)
    sensor_context = sensor.GetMyContextFromRoot(simulator.get_context())
    normal = sensor.get_output_port_normal_forces().Eval(sensor_context)
    tangential = sensor.get_output_port_tangential_forces().Eval(sensor_context)
    forces = sensor.get_output_port_contact_forces().Eval(sensor_context).reshape(2, 3)
    assert normal[0] == 0.0
    assert normal[1] > 1.0  # pressed 1 mm into a 3e4 N/m fingertip
    along = cooperative.normals_O[1]
    assert forces[1] @ along == pytest.approx(normal[1])
    assert np.linalg.norm(forces[1] - normal[1] * along) == pytest.approx(tangential[1])


def test_the_object_gets_minus_the_force_when_it_is_body_a():
    # A tilted, turned box: R_WO = RotZ(40 deg) RotX(25 deg).
    R_WO = (
        RotationMatrix(RollPitchYaw(0.0, 0.0, np.radians(40.0)))
        @ RotationMatrix(RollPitchYaw(np.radians(25.0), 0.0, 0.0))
    ).matrix()
    f_on_object_W = np.array([1.0, -2.0, 3.0])
    object_index, tips = 7, {3: 0, 4: 1}
    as_body_b = forces_on_object_O([(3, 7, f_on_object_W)], object_index, tips, R_WO)
    as_body_a = forces_on_object_O([(7, 4, -f_on_object_W)], object_index, tips, R_WO)
    expected_O = R_WO.T @ f_on_object_W
    np.testing.assert_allclose(as_body_b, [expected_O, [0.0, 0.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(as_body_a, [[0.0, 0.0, 0.0], expected_O], atol=1e-15)
    # Contacts that do not touch the object, or other bodies, are not counted.
    others = [(3, 4, f_on_object_W), (9, 7, f_on_object_W)]
    assert not forces_on_object_O(others, object_index, tips, R_WO).any()
