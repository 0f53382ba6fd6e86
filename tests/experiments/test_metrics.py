"""The comparison metrics against hand computations on synthetic logs."""

import math

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from coopdrake.diagrams import signals
from coopdrake.experiments.metrics import (
    internal_wrench_metrics,
    limit_metrics,
    motion_metrics,
    rotation_angles,
    saturation_metrics,
    stacked_norms,
    torque_metrics,
)

TIMES = np.arange(0.0, 1.0001, 0.1)  # 11 samples, 0.1 s apart
ALL = np.ones(len(TIMES), dtype=bool)


def test_stacked_norms_take_all_forces_and_all_torques_together():
    h = np.array([[3.0, 0, 0, 0, 0, 1.0, 0, 4.0, 0, 0, 2.0, 0]])
    force, torque = stacked_norms(h)
    assert force[0] == 5.0 and torque[0] == math.sqrt(5.0)


def test_rotation_angles_are_the_angle_between_the_orientations():
    R = RotationMatrix(RollPitchYaw(0.3, -0.2, 1.1))
    turned = R.multiply(RotationMatrix.MakeZRotation(0.25))  # about the body's z
    a = R.ToQuaternion().wxyz()
    b = turned.ToQuaternion().wxyz()
    angles = rotation_angles(np.array([a, a, -a]), np.array([b, a, b]))
    np.testing.assert_allclose(angles, [0.25, 0.0, 0.25], atol=1e-12)


def test_torque_ratios_peak_per_arm_and_effort_is_the_sum_of_squares():
    log = {
        "a.joint_torques": np.tile([10.0, -20.0], (len(TIMES), 1)),
        "b.joint_torques": np.tile([30.0], (len(TIMES), 1)),
    }
    log["b.joint_torques"][3] = -60.0  # a spike during start-up is skipped
    log["b.joint_torques"][4] = 45.0  # after start-up, before rest: a peak
    log["b.joint_torques"][7] = 20.0  # the first sample at rest
    after = TIMES >= 0.35  # from sample 4
    rest = TIMES >= 0.65  # from sample 7
    metrics = torque_metrics(log, ["a", "b"], [[100.0, 40.0], [100.0]], rest, after)
    assert metrics["peak_torque_ratio"] == 0.5
    assert metrics["peak_torque_ratio.a"] == 0.5
    assert metrics["peak_torque_ratio.b"] == 0.45
    # By hand: samples 7 to 10, arm b at 0.2 once and 0.3 three times.
    b_squared = (0.2**2 + 3 * 0.3**2) / 4
    assert math.isclose(metrics["effort_at_rest"], 0.1**2 + 0.5**2 + b_squared)


def test_internal_wrench_metrics_take_each_decomposition_in_its_window():
    count = len(TIMES)
    zero_offset = np.zeros((count, 12))
    zero_offset[:, 0], zero_offset[:, 6] = 3.0, -3.0  # 3 N pull per grasp
    zero_offset[:, 3] = 4.0  # and 4 N·m
    zero_offset[2, 0] = 50.0  # a start-up spike
    zero_offset[5, 1] = 20.0  # the peak after start-up, before rest
    zero_offset[8, 0] = 6.0  # at rest: once |(6, 0, 0) + ...| = 6 N
    moore_penrose = zero_offset * 0.5  # another decomposition, other numbers
    moore_penrose[9, 0] = 1.0
    log = {
        signals.INTERNAL_WRENCH: zero_offset,
        signals.INTERNAL_WRENCH_PINV: moore_penrose,
    }
    after, rest = TIMES >= 0.25, TIMES >= 0.75  # from samples 3 and 8
    metrics = internal_wrench_metrics(log, rest, after)

    # Plain loops over the samples, each norm of all forces together.
    def norms(h, columns):
        return [math.sqrt(sum(h[k, c] ** 2 for c in columns)) for k in range(count)]

    forces = norms(zero_offset, [0, 1, 2, 6, 7, 8])
    torques = norms(zero_offset, [3, 4, 5, 9, 10, 11])
    forces_mp = norms(moore_penrose, [0, 1, 2, 6, 7, 8])
    at_rest = [k for k in range(count) if TIMES[k] >= 0.75]
    assert at_rest == [8, 9, 10]
    mean = lambda values: sum(values[k] for k in at_rest) / len(at_rest)  # noqa: E731
    assert math.isclose(metrics["internal_force_N"], mean(forces))
    assert math.isclose(metrics["internal_torque_Nm"], mean(torques))
    assert math.isclose(metrics["internal_force_mp_N"], mean(forces_mp))
    assert math.isclose(
        metrics["internal_force_peak_N"], max(forces[k] for k in range(3, count))
    )
    assert metrics["internal_force_peak_N"] < 50.0  # the spike is skipped


def test_limit_ratios_settled_peak_and_time_over_one():
    limits = np.full((len(TIMES), 6), 10.0)
    h = np.zeros((len(TIMES), 6))
    h[:, 2] = 9.0
    h[4:6, 2] = -10.6  # 1.06 for two samples (0.2 s), before settling
    h[8:, 2] = 10.0  # exactly at the limit after settling: not over
    log = {
        "wrench_limits": limits,
        "arm_wrenches": h,
        "a.measured_wrench": h * 1.01,
    }
    settled = TIMES >= 0.75
    metrics = limit_metrics(log, ["a"], settled, ALL, 0.1)
    assert metrics["limit_ratio_settled"] == 1.0
    assert math.isclose(metrics["limit_ratio_peak"], 1.06)
    assert math.isclose(metrics["measured_limit_ratio_settled"], 1.01)
    assert math.isclose(metrics["time_over_limit_s"], 0.2)
    unsettled = limit_metrics(log, ["a"], np.zeros_like(ALL), ALL, 0.1)
    assert math.isnan(unsettled["limit_ratio_settled"])


def test_motion_errors_and_wrench_rates():
    identity = np.tile([1.0, 0, 0, 0], (len(TIMES), 1))
    state = np.hstack([identity, np.zeros((len(TIMES), 9))])
    state[6, 4:7] = [0.003, 0.004, 0.0]  # 5 mm mid-run
    half_turn = RotationMatrix.MakeXRotation(0.02).ToQuaternion().wxyz()
    state[2, :4] = half_turn
    h = np.zeros((len(TIMES), 12))
    h[5:, 8] = 2.0  # arm 2's f_z steps 2 N in one 0.1 s sample: 20 N/s
    h[7:, 10] = 5.0  # its t_y: 50 N·m/s
    log = {
        "time": TIMES,
        "object.state": state,
        "object.desired_pose": np.hstack([identity, np.zeros((len(TIMES), 3))]),
        "arm_wrenches": h,
    }
    metrics = motion_metrics(log, ALL)
    assert math.isclose(metrics["object_position_error_peak_m"], 0.005)
    assert math.isclose(metrics["object_rotation_error_peak_rad"], 0.02)
    assert math.isclose(metrics["wrench_rate_peak"], 20.0)
    assert math.isclose(metrics["torque_rate_peak"], 50.0)


def test_clipped_fraction_and_infeasible_time():
    clipped = np.zeros((len(TIMES), 2), dtype=bool)
    clipped[[2, 9], 1] = True
    log = {"a.torque_saturated": clipped}
    after = TIMES >= 0.45  # 6 samples, one clipped
    metrics = saturation_metrics(log, ["a"], after, 0.1)
    assert math.isclose(metrics["torque_clipped_fraction"], 1 / 6)
    assert metrics["qp_infeasible_s"] == 0.0
    log["allocator.infeasible"] = np.array([[0], [1], [1], [0]])
    assert math.isclose(
        saturation_metrics(log, ["a"], after, 0.1)["qp_infeasible_s"], 0.2
    )
