import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from coopdrake.systems.object_trajectory_source import (
    ObjectTrajectorySource,
    minimum_jerk,
)

X_WO = RigidTransform([0.45, 0.0, 0.4])
X_OGS = [RigidTransform([0, -0.4, 0]), RigidTransform([0, 0.4, 0])]


def outputs_at(dut, time):
    context = dut.CreateDefaultContext()
    context.SetTime(time)
    return (
        dut.get_output_port_object_pose().Eval(context),
        dut.get_output_port_object_spatial_velocity().Eval(context),
        dut.get_output_port_object_spatial_acceleration().Eval(context),
        [dut.get_output_port_grasp_pose(i).Eval(context) for i in range(2)],
        [dut.get_output_port_grasp_spatial_velocity(i).Eval(context) for i in range(2)],
    )


def test_minimum_jerk_starts_and_ends_at_rest():
    assert minimum_jerk(0.5, 0.5, 3.0) == (0.0, 0.0, 0.0)
    assert minimum_jerk(3.5, 0.5, 3.0) == (1.0, 0.0, 0.0)
    s, s_dot, s_ddot = minimum_jerk(2.0, 0.5, 3.0)
    assert s == pytest.approx(0.5) and s_dot == pytest.approx(1.875 / 3.0)
    assert s_ddot == pytest.approx(0.0, abs=1e-12)


def test_a_hold_never_moves():
    dut = ObjectTrajectorySource(X_WO, X_OGS)
    pose, velocity, acceleration, grasps, grasp_velocities = outputs_at(dut, 7.0)
    assert pose.IsExactlyEqualTo(X_WO)
    np.testing.assert_array_equal(velocity, 0.0)
    np.testing.assert_array_equal(acceleration, 0.0)
    assert grasps[1].IsNearlyEqualTo(RigidTransform([0.45, 0.4, 0.4]), 1e-15)


def test_carry_velocity_and_acceleration_are_the_derivatives():
    displacement = np.array([0.0, 0.2, 0.2])
    dut = ObjectTrajectorySource(X_WO, X_OGS, displacement, start=0.5, duration=3.0)
    step = 1e-5
    for time in (0.7, 1.4, 2.0, 3.1):
        before, after = outputs_at(dut, time - step), outputs_at(dut, time + step)
        pose, velocity, acceleration, grasps, grasp_velocities = outputs_at(dut, time)
        finite_velocity = (after[0].translation() - before[0].translation()) / (
            2 * step
        )
        finite_acceleration = (after[1] - before[1]) / (2 * step)
        np.testing.assert_allclose(velocity[3:], finite_velocity, atol=1e-8)
        np.testing.assert_allclose(acceleration[3:], finite_acceleration[3:], atol=1e-6)
        np.testing.assert_array_equal(velocity[:3], 0.0)
        assert grasps[0].IsNearlyEqualTo(pose @ X_OGS[0], 1e-15)
        np.testing.assert_array_equal(grasp_velocities[0], velocity)
    final = outputs_at(dut, 4.0)[0]
    np.testing.assert_allclose(final.translation(), X_WO.translation() + displacement)


def test_bad_timing_is_named():
    with pytest.raises(ValueError, match="duration > 0"):
        ObjectTrajectorySource(X_WO, X_OGS, [0, 0, 0.1], duration=0.0)


def test_pose_vector_is_the_pose_as_quaternion_and_position():
    X_WO_tilted = RigidTransform(RollPitchYaw(0.3, -0.2, 1.1), [0.45, 0.0, 0.4])
    dut = ObjectTrajectorySource(X_WO_tilted, X_OGS, [0.0, 0.0, 0.1], duration=1.0)
    context = dut.CreateDefaultContext()
    context.SetTime(0.5)
    vector = dut.get_output_port_object_pose_vector().Eval(context)
    pose = dut.get_output_port_object_pose().Eval(context)
    np.testing.assert_allclose(vector[:4], pose.rotation().ToQuaternion().wxyz())
    np.testing.assert_allclose(vector[4:], [0.45, 0.0, 0.45], atol=1e-15)
