import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces, RotationalInertia, SpatialInertia

from coopdrake.systems.object_inverse_dynamics import (
    ObjectInverseDynamics,
    object_wrench,
    pose_error,
    rotation_vector,
)

MASS = 3.405
I_OO_O = np.diag([0.2867, 0.0060, 0.2867])
G_W = np.array([0.0, 0.0, -9.81])


def evaluate(dut, X_WO, V, A, **measured):
    context = dut.CreateDefaultContext()
    dut.get_input_port_desired_pose().FixValue(context, X_WO)
    dut.get_input_port_desired_spatial_velocity().FixValue(context, V)
    dut.get_input_port_desired_spatial_acceleration().FixValue(context, A)
    if measured:
        dut.get_input_port_measured_pose().FixValue(context, measured["pose"])
        dut.get_input_port_measured_spatial_velocity().FixValue(
            context, measured["velocity"]
        )
    return dut.get_output_port_desired_object_wrench().Eval(context)


def drake_inverse_dynamics(R_WO, V, A):
    """The same wrench from a one-body MultibodyPlant (independent oracle)."""
    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody(
        "object",
        SpatialInertia.MakeFromCentralInertia(
            MASS, np.zeros(3), RotationalInertia(*np.diag(I_OO_O))
        ),
    )
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetFreeBodyPose(
        context, body, RigidTransform(RotationMatrix(R_WO), [0, 0, 1])
    )
    plant.SetVelocities(context, V)  # (w_WO_W; v_WO_W)
    tau = plant.CalcInverseDynamics(
        context, A, MultibodyForces(plant)
    ) - plant.CalcGravityGeneralizedForces(context)
    torque_W, force_W = tau[:3], tau[3:]
    return np.concatenate((R_WO.T @ force_W, R_WO.T @ torque_W))


def test_holding_at_rest_needs_the_weight():
    dut = ObjectInverseDynamics(MASS, I_OO_O)
    F_O = evaluate(dut, RigidTransform([0.4, 0, 0.5]), np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(F_O, [0, 0, MASS * 9.81, 0, 0, 0], atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_newton_euler_equals_drake_inverse_dynamics(seed):
    rng = np.random.default_rng(seed)
    R_WO = RotationMatrix(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3))).matrix()
    V = rng.normal(size=6)
    # A free body's generalized acceleration is (w_dot; a of its origin),
    # the spatial acceleration Drake's ports carry.
    A = rng.normal(size=6)
    dut = ObjectInverseDynamics(MASS, I_OO_O)
    F_O = evaluate(dut, RigidTransform(RotationMatrix(R_WO), [0, 0, 1]), V, A)
    np.testing.assert_allclose(F_O, drake_inverse_dynamics(R_WO, V, A), atol=1e-10)
    np.testing.assert_allclose(
        F_O, object_wrench(MASS, I_OO_O, R_WO, V[:3], A[:3], A[3:], G_W), atol=1e-12
    )


def test_object_impedance_adds_k_e_in_the_measured_frame():
    K = np.array([100.0, 100.0, 100.0, 5.0, 5.0, 5.0])
    dut = ObjectInverseDynamics(MASS, I_OO_O, stiffness=K, damping=np.ones(6))
    X_WO = RigidTransform([0.4, 0.0, 0.5])
    measured = RigidTransform([0.4, 0.0, 0.49])  # 1 cm low
    F_O = evaluate(
        dut, X_WO, np.zeros(6), np.zeros(6), pose=measured, velocity=np.zeros(6)
    )
    np.testing.assert_allclose(F_O, [0, 0, MASS * 9.81 + 1.0, 0, 0, 0], atol=1e-12)


def test_unused_measurement_ports_may_stay_unconnected():
    dut = ObjectInverseDynamics(MASS, I_OO_O)
    output = dut.get_output_port_desired_object_wrench().get_index()
    measured = dut.get_input_port_measured_pose().get_index()
    assert not dut.HasDirectFeedthrough(measured, output)


def test_rotation_vector_matches_drake_angle_axis():
    rng = np.random.default_rng(0)
    for _ in range(200):
        R = RotationMatrix(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)))
        angle_axis = R.ToAngleAxis()
        np.testing.assert_allclose(
            rotation_vector(R.matrix()),
            angle_axis.angle() * angle_axis.axis(),
            atol=1e-9,
        )
    np.testing.assert_allclose(rotation_vector(np.eye(3)), 0.0)
    X = RigidTransform(RollPitchYaw(0, 0, 0.1), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(pose_error(X, RigidTransform()), [1, 2, 3, 0, 0, 0.1])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"mass": 0.0}, "mass must be > 0"),
        ({"I_OO_O": np.eye(2)}, r"I_OO_O must have shape \(3, 3\)"),
        ({"stiffness": -np.ones(6)}, "stiffness and damping must be >= 0"),
    ],
)
def test_bad_parameters_are_named(kwargs, message):
    arguments = {"mass": MASS, "I_OO_O": I_OO_O} | kwargs
    mass, inertia = arguments.pop("mass"), arguments.pop("I_OO_O")
    with pytest.raises(ValueError, match=message):
        ObjectInverseDynamics(mass, inertia, **arguments)


#: Skew axes whose largest component lies along x, y and z in turn (the
#: near-pi branch reads the axis from the row of the largest diagonal).
SKEW_AXES = ([0.9, -0.35, 0.25], [-0.3, 0.8, 0.52], [0.21, -0.44, -0.87])
#: Angles at the edges of the log map's branches (small: < 1e-4 rad, near
#: pi: > pi - 1e-4 rad) and between them.
EDGE_ANGLES = (1e-9, 1e-6, 0.99e-4, 1.01e-4, 0.5, 2.9, np.pi - 1e-4,
               np.pi - 1.01e-5, np.pi - 0.99e-5, np.pi - 1e-7)  # fmt: skip


@pytest.mark.parametrize("angle", EDGE_ANGLES)
@pytest.mark.parametrize("axis", SKEW_AXES)
def test_rotation_vector_at_the_edges_of_its_branches(angle, axis):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    R = RotationMatrix(AngleAxis(angle, axis)).matrix()
    expected = angle * axis
    found = rotation_vector(R)
    # To round-off: 1e-15 of theta near 0, 1e-10 rad elsewhere (the
    # branches meet near pi - 1e-5 rad at ~3e-11, NEAR_HALF_TURN).
    tolerance = 1e-15 * angle if angle < 1e-3 else 1e-10
    np.testing.assert_allclose(found, expected, rtol=0, atol=max(tolerance, 1e-22))


@pytest.mark.parametrize("axis", SKEW_AXES)
def test_a_half_turn_s_rotation_vector_turns_back_to_it(axis):
    axis = np.asarray(axis) / np.linalg.norm(axis)
    R = RotationMatrix(AngleAxis(np.pi, axis)).matrix()
    found = rotation_vector(R)  # either sign of the axis is right
    assert np.linalg.norm(found) == pytest.approx(np.pi, abs=1e-9)
    assert abs(abs(found @ axis) - np.pi) <= 1e-8
    back = RotationMatrix(
        AngleAxis(np.linalg.norm(found), found / np.linalg.norm(found))
    )
    np.testing.assert_allclose(back.matrix(), R, atol=1e-12)
