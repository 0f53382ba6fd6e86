"""Each check of experiments/checks.py passes on a clean log and fails on the
fault it is there to catch (synthetic logs: no simulation needed)."""

import dataclasses

import numpy as np
import pytest

from coopdrake.diagrams.scenario import DynamicNullSpace, WeightedInverse
from coopdrake.experiments.checks import Check, case_checks, sample_windows
from coopdrake.experiments.commands import capacity_drop_scenario
from coopdrake.experiments.settings import CaseScenario
from coopdrake.systems.static_allocation import allocate_wrench

P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
ARMS = ("arm1", "arm2")
F_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])


def clean_log(dynamic: bool = False, samples: int = 201) -> dict:
    """A 2 s hold sampled every 0.01 s that meets every check."""
    times = np.linspace(0.0, 2.0, samples)
    h = allocate_wrench(F_O, P_OGS_O, [0.7, 0.3])
    pose = np.r_[1.0, 0.0, 0.0, 0.0, 0.45, 0.0, 0.4]
    log = {
        "time": times,
        "desired_object_wrench": np.tile(F_O, (samples, 1)),
        "arm_wrenches": np.tile(h, (samples, 1)),
        "object.state": np.tile(np.r_[pose, np.zeros(6)], (samples, 1)),
        "object.desired_pose": np.tile(pose, (samples, 1)),
    }
    for index, name in enumerate(ARMS):
        log[f"{name}.desired_wrench"] = np.tile(
            h[6 * index : 6 * index + 6], (samples, 1)
        )
        log[f"{name}.measured_wrench"] = log[f"{name}.desired_wrench"] + 1e-3
        log[f"{name}.torque_saturated"] = np.zeros((samples, 7))
    # Before the plant's first step the sensors read only the tool's weight.
    for name in ARMS:
        log[f"{name}.measured_wrench"][0] = [0.0, 0.0, -2.943, 0.0, 0.0, 0.0]
    if dynamic:
        log["wrench_limits"] = np.tile([50.0] * 3 + [10.0] * 3, (samples, 2))
        log["allocator.lyapunov_value"] = np.linspace(1.0, 0.5, samples)[:, None]
    return log


def evaluate(log, scenario=None):
    scenario = scenario or static_scenario(2.0)
    windows = sample_windows(
        log["time"],
        time_step=scenario.time_step,
        motion_end=0.0,
        window=scenario.checks.averaging_window_s,
    )
    checks, arms = case_checks(scenario, log, ARMS, P_OGS_O, windows)
    return {check.name: check for check in checks}, arms


def failed(log, scenario=None) -> set[str]:
    checks, _ = evaluate(log, scenario)
    return {name for name, check in checks.items() if not check.passed}


def static_scenario(duration: float):
    shares = WeightedInverse(beta=[0.7, 0.3])
    return CaseScenario(allocation=shares, duration=duration)


def dynamic_scenario():
    base = CaseScenario(allocation=DynamicNullSpace(), duration=2.0)
    return capacity_drop_scenario(base)


def test_a_clean_log_passes_every_check():
    checks, arms = evaluate(clean_log())
    assert set(checks) == {
        "finite",
        "torque_clipped_fraction",
        "object_position_error_m",
        "grasp_residual",
        "arm1.force_error_N",
        "arm1.torque_error_Nm",
        "arm2.force_error_N",
        "arm2.torque_error_Nm",
    }
    assert all(check.passed for check in checks.values())
    # The t = 0 sample (-2.943 N) is not averaged.
    assert arms[0]["measured"][2] == pytest.approx(arms[0]["desired"][2] + 1e-3)
    assert checks["grasp_residual"].value < 1e-13


def test_a_nan_fails_finite():
    log = clean_log()
    log["arm1.state"] = np.zeros((201, 14))
    log["arm1.state"][50, 3] = np.nan
    assert failed(log) == {"finite"}


def test_clipping_after_the_grace_period_fails_and_before_it_does_not():
    log = clean_log()
    log["arm2.torque_saturated"][10:20, 3] = 1.0  # 0.1-0.19 s
    assert failed(log) == set()
    log["arm2.torque_saturated"][100, 3] = 1.0
    checks, _ = evaluate(log)
    assert checks["torque_clipped_fraction"].value == pytest.approx(1 / 181)
    assert not checks["torque_clipped_fraction"].passed


def test_a_tracking_error_fails_the_position_check():
    log = clean_log()
    log["object.state"][120, 6] += 6e-3
    assert failed(log) == {"object_position_error_m"}
    checks, _ = evaluate(log)
    assert checks["object_position_error_m"].value == pytest.approx(6e-3)


@pytest.mark.parametrize(
    "column, offset, check",
    [(2, 0.6, "arm1.force_error_N"), (3, 0.06, "arm1.torque_error_Nm")],
)
def test_a_wrench_offset_at_rest_fails_its_arm_check(column, offset, check):
    log = clean_log()
    log["arm1.measured_wrench"][101:, column] += offset  # the last second
    assert failed(log) == {check}
    log = clean_log()
    log["arm1.measured_wrench"][1:100, column] += offset  # before it: not at rest
    assert failed(log) == set()


def test_a_short_run_averages_what_it_has_after_the_first_step():
    log = {key: value[:51] for key, value in clean_log().items()}  # 0.5 s
    _, arms = evaluate(log, static_scenario(0.5))
    assert arms[1]["measured"][2] == pytest.approx(arms[1]["desired"][2] + 1e-3)


def test_an_allocation_off_the_object_wrench_fails_the_residual():
    log = clean_log()
    log["arm_wrenches"][30, 2] += 1e-6
    assert failed(log) == {"grasp_residual"}


def test_dynamic_allocation_checks_limits_after_settling_and_phi():
    scenario = dynamic_scenario()  # arm 2's f_z limit change ends at 1 s
    log = clean_log(dynamic=True)
    assert failed(log, scenario) == set()
    log["arm_wrenches"][120, 8] = 60.0  # 1.2 s: settling (until 1.5 s)
    log["arm2.measured_wrench"][120, 2] = 60.0
    checks, _ = evaluate(log, scenario)
    assert {"allocated_limit_ratio", "measured_limit_ratio"} <= {
        name for name, check in checks.items() if check.passed
    }
    log["arm_wrenches"][170, 8] = 60.0  # after settling: over (1 + eps) 50 N
    log["arm2.measured_wrench"][170, 2] = 60.0
    assert {"allocated_limit_ratio", "measured_limit_ratio"} <= failed(log, scenario)


def test_phi_may_rise_only_while_limits_or_the_object_wrench_change():
    scenario = dynamic_scenario()
    log = clean_log(dynamic=True)
    # The check judges phi from the allocation and the limits: h_tilde moves
    # away from the optimum at 0.79 -> 0.8 s, with the limits fixed.
    log["arm_wrenches"][80:, 2] += 2.0
    log["arm_wrenches"][80:, 8] -= 2.0
    assert "lyapunov_rise" in failed(log, scenario)
    log["wrench_limits"][80:, 8] = 12.0  # a limit changed at that sample
    log["wrench_limits"][81:, 8] = 11.0  # and again at the next
    checks, _ = evaluate(log, scenario)
    assert checks["lyapunov_rise"].passed


def test_nan_values_never_pass():
    assert not Check("x", float("nan"), 1.0).passed
    assert Check("x", float("nan"), 1.0).to_json()["value"] == "nan"


def test_a_run_that_ends_while_moving_averages_its_last_window():
    times = np.linspace(0.0, 2.0, 201)
    windows = sample_windows(times, time_step=1e-3, motion_end=3.0, window=1.0)
    assert windows.at_rest.sum() == 101 and windows.at_rest[-1]  # 1.0 ... 2.0 s
    windows = sample_windows(times, time_step=1e-3, motion_end=1.5, window=1.0)
    assert windows.at_rest.sum() == 51 and not windows.at_rest[149]


def weakening_log():
    """arm2's f_z limit falls 50 -> 20 N over 0.5-1.5 s and its share of the
    load falls with it (arm1 takes what arm2 sheds)."""
    log = clean_log(dynamic=True)
    times = log["time"]
    fall = np.clip((times - 0.5) / 1.0, 0.0, 1.0)
    log["wrench_limits"][:, 8] = 50.0 - 30.0 * fall
    shed = 2.0 * fall
    log["arm_wrenches"][:, 2] += shed
    log["arm_wrenches"][:, 8] -= shed
    return log


def test_a_weakening_arm_s_share_may_not_rise_while_its_limit_falls():
    scenario = dynamic_scenario()
    log = weakening_log()
    checks, _ = evaluate(log, scenario)
    assert checks["arm2.f_z_share_rise_while_weakening"].value == 0.0
    assert checks["arm2.f_z_share_rise_while_weakening"].passed
    log["arm_wrenches"][101:, 8] += 0.05  # 1.01 s: the share rises once
    log["arm_wrenches"][101:, 2] -= 0.05
    checks, _ = evaluate(log, scenario)
    rise = checks["arm2.f_z_share_rise_while_weakening"]
    total = log["arm_wrenches"][101, 2] + log["arm_wrenches"][101, 8]
    # Net of that sample's shedding, 2 N/s over 0.01 s.
    assert rise.value == pytest.approx((0.05 - 0.02) / total, rel=0.01)
    assert not rise.passed


def test_the_share_check_needs_a_limit_that_falls_by_a_tenth():
    log = weakening_log()
    log["wrench_limits"][:, 8] = 50.0 - 4.0 * np.clip(log["time"] - 0.5, 0.0, 1.0)
    checks, _ = evaluate(log, dynamic_scenario())  # 50 -> 46 N: 8 %
    assert not any(name.endswith("share_rise_while_weakening") for name in checks)
    # A rise while the limit is constant is not the check's business either.
    log = weakening_log()
    log["arm_wrenches"][180:, 8] += 0.05  # 1.8 s: after the fall
    checks, _ = evaluate(log, dynamic_scenario())
    assert checks["arm2.f_z_share_rise_while_weakening"].passed


def limited_log(ratio: float) -> dict:
    """A dynamic-allocation log whose arm 2 f_z sits at ``ratio`` times its
    limit from t = 1.6 s on (the allocated and the measured wrench alike)."""
    log = clean_log(dynamic=True)
    late = log["time"] >= 1.6
    limit = log["wrench_limits"][0, 6 + 2]
    log["arm_wrenches"][late, 6 + 2] = ratio * limit
    log["arm2.measured_wrench"][late, 2] = ratio * limit
    return log


@pytest.mark.parametrize("ratio", [1.0, 1.03, 1.06])
def test_the_limit_ratio_carries_the_margin_epsilon(ratio):
    # epsilon = 0.05: |h| = 1.03 hbar is within (1 + eps) hbar, 1.06 is not.
    checks, _ = evaluate(limited_log(ratio), dynamic_scenario())
    for name in ("allocated_limit_ratio", "measured_limit_ratio"):
        assert checks[name].value == pytest.approx(ratio, rel=1e-12)
        assert checks[name].limit == 1.05
        assert checks[name].passed == (ratio <= 1.05)


def test_a_run_too_short_for_the_limits_to_settle_fails_their_checks():
    scenario = dataclasses.replace(dynamic_scenario(), duration=1.2)
    log = clean_log(dynamic=True)
    log = {key: value[log["time"] <= 1.2] for key, value in log.items()}
    checks, _ = evaluate(log, scenario)  # settled from 1.5 s: never
    for name in ("allocated_limit_ratio", "measured_limit_ratio"):
        assert checks[name].value == np.inf and not checks[name].passed


def test_a_position_spike_mid_run_is_seen():
    log = clean_log()
    spike = np.argmin(np.abs(log["time"] - 0.5))  # long before the rest window
    log["object.state"][spike, 4] += 0.012
    checks, _ = evaluate(log)
    check = checks["object_position_error_m"]
    assert check.value == pytest.approx(0.012, rel=1e-12) and not check.passed
