"""The checks' windows, rules and thresholds at the values where they turn:
just inside, at the edge, just outside (each edge as documented)."""

import dataclasses
import math

import numpy as np
import pytest

from coopdrake.diagrams import signals
from coopdrake.experiments.checks import (
    LIMIT_DRIFT_PER_SAMPLE,
    MIN_REST_SAMPLES,
    WEAKENING_RATIO,
    Check,
    check_sampling,
    f_z_shares,
    lyapunov_max_rise,
    sample_windows,
    share_rise_while_weakening,
    weakening_arm,
)
from coopdrake.experiments.settings import CaseScenario
from coopdrake.systems.dynamic_allocator import lyapunov_value


def test_a_check_passes_at_its_limit_and_fails_just_past_it_or_on_nan():
    assert Check("x", 0.25, 0.25).passed
    assert not Check("x", math.nextafter(0.25, 1.0), 0.25).passed
    assert not Check("x", math.nan, 0.25).passed
    assert Check("x", math.nan, 0.25).to_json()["value"] == "nan"


def test_the_windows_at_their_edges():
    step, end, window = 1e-3, 0.5, 0.2
    edge = step * (1.0 - 1e-9)  # the first step's time, to round-off
    times = np.array([0.0, 0.999e-3, edge, 0.3, 0.49, 0.5, 0.8, 0.9, 1.0])
    windows = sample_windows(times, time_step=step, motion_end=end, window=window)
    # Stepped from the first step's time on (to 1e-9 relative), not before.
    assert windows.stepped.tolist() == [False, False] + [True] * 7
    # At rest: after the motion (its end included) and within the last
    # window (its start, 1.0 - 0.2 = 0.8 s, included).
    assert windows.at_rest.tolist() == [False] * 6 + [True, True, True]
    # A run that ends while moving: the last window, moving or not.
    moving = sample_windows(times, time_step=step, motion_end=2.0, window=window)
    assert moving.at_rest.tolist() == [False] * 6 + [True, True, True]
    longer = sample_windows(times, time_step=step, motion_end=end, window=0.6)
    assert longer.at_rest.tolist() == [False] * 5 + [True] * 4  # from 0.5 s


def sampled(period: float, window: float, duration: float = 2.0) -> CaseScenario:
    scenario = CaseScenario(duration=duration, log_period=period)
    return dataclasses.replace(
        scenario,
        checks=dataclasses.replace(scenario.checks, averaging_window_s=window),
    )


def test_the_averaging_window_needs_its_samples_exactly():
    window = (MIN_REST_SAMPLES - 1) * 0.01  # 10 samples at 0.01 s, both ends
    check_sampling(sampled(0.01, window))
    with pytest.raises(ValueError, match=f"leaves {MIN_REST_SAMPLES - 1} samples"):
        check_sampling(sampled(0.01 * (1 + 1e-6), window))
    step = CaseScenario().time_step
    check_sampling(sampled(step, 0.5))  # the log period at the plant's step
    with pytest.raises(ValueError, match="must be at least the time_step"):
        check_sampling(sampled(step * (1 - 1e-6), 0.5))


@pytest.mark.parametrize(
    "final, weakening",
    [(WEAKENING_RATIO * 40.0, 1), (WEAKENING_RATIO * 40.0 + 1e-6, None)],
)
def test_an_arm_weakens_when_its_limit_ends_at_the_ratio_or_below(final, weakening):
    limits = np.tile([50.0, 50.0, 40.0, 10.0, 10.0, 10.0] * 2, (3, 1))
    limits[:, 8] = [40.0, 39.0, final]  # arm 2's f_z
    limits[:, 2] = [40.0, 45.0, 44.0]  # arm 1's rises
    log = {signals.WRENCH_LIMITS: limits}
    assert weakening_arm(log, np.ones(3, dtype=bool)) == weakening


@pytest.mark.parametrize(
    "limit, fall, counted",
    [
        (90.0, 0.999 * LIMIT_DRIFT_PER_SAMPLE * 90.0, False),  # a settling drift
        (90.0, 1.001 * LIMIT_DRIFT_PER_SAMPLE * 90.0, True),  # a fall
        (0.5, 1.001 * LIMIT_DRIFT_PER_SAMPLE, True),  # below 1 N: of 1 N
        (0.5, 0.999 * LIMIT_DRIFT_PER_SAMPLE, False),
    ],
)
def test_a_share_rise_counts_where_the_limit_falls_by_the_fraction(
    limit, fall, counted
):
    # The limit is the one after the fall: 90 N falling to 90 N - fall.
    limits = np.tile([50.0, 50.0, 40.0, 10.0, 10.0, 10.0] * 2, (3, 1))
    limits[:, 8] = [limit + 2 * fall, limit + fall, limit]
    h = np.zeros((3, 12))
    h[:, 2] = [30.0, 29.0, 28.0]  # arm 2's share rises: 10/40, 10/39, 10/38
    h[:, 8] = 10.0
    log = {signals.WRENCH_LIMITS: limits, signals.ARM_WRENCHES: h}
    rise = share_rise_while_weakening(log, 1, np.ones(3, dtype=bool))
    assert rise == (pytest.approx(10 / 38 - 10 / 39) if counted else 0.0)


def test_shares_are_nan_only_where_the_arms_carry_no_f_z():
    h = np.zeros((3, 12))
    h[0, [2, 8]] = [30.0, 10.0]
    h[1, [2, 8]] = [1e-9, 0.0]  # at the threshold: no f_z
    h[2, [2, 8]] = [2e-9, 0.0]  # just above it
    shares = f_z_shares({signals.ARM_WRENCHES: h}, np.ones(3, dtype=bool))
    np.testing.assert_allclose(shares[0], [0.75, 0.25])
    assert np.isnan(shares[1]).all()
    np.testing.assert_allclose(shares[2], [1.0, 0.0])


def settled_log(samples: int, drift: float) -> dict:
    """Two arms holding 33.4 N at rest (h_tilde constant), their limits
    falling by ``drift`` of themselves per sample, as configuration limits
    do while the arms settle."""
    h = np.tile([0.1, -0.2, 16.7, 0.3, 0.0, -0.1, -0.1, 0.2, 16.7, -0.3, 0.0, 0.1],
                (samples, 1))  # fmt: skip
    base = np.tile([60.0, 55.0, 70.0, 9.0, 8.0, 7.0], 2)
    limits = base * (1.0 - drift) ** np.arange(samples)[:, None]
    wrench = np.tile([0.0, 0.0, 33.4, 0.0, 0.0, 0.0], (samples, 1))
    return {signals.ARM_WRENCHES: h, signals.WRENCH_LIMITS: limits,
            signals.DESIRED_OBJECT_WRENCH: wrench}  # fmt: skip


def test_phi_s_rise_is_net_of_the_limits_drift():
    log = settled_log(6, 1e-6)
    pairs = zip(log[signals.ARM_WRENCHES], log[signals.WRENCH_LIMITS], strict=True)
    phis = [lyapunov_value(h, hbar, 0.05) for h, hbar in pairs]
    # The raw phi rises as the limits fall (the false alarm of 2.2e-7) ...
    assert np.diff(phis).min() > 0.0
    # ... but at fixed limits h_tilde did not move: no rise.
    assert lyapunov_max_rise(log, 0.05) == 0.0


def test_a_real_rise_of_phi_fails_relative_to_phi():
    log = settled_log(6, 1e-6)
    log[signals.ARM_WRENCHES][3:, 2] += 0.5  # h_tilde moves off the optimum
    log[signals.ARM_WRENCHES][3:, 8] -= 0.5
    h, hbar = log[signals.ARM_WRENCHES], log[signals.WRENCH_LIMITS]
    before = lyapunov_value(h[2], hbar[2], 0.05)
    expected = (lyapunov_value(h[3], hbar[2], 0.05) - before) / before
    assert expected > 1e-3
    assert lyapunov_max_rise(log, 0.05) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("drift, counted", [(0.999e-4, True), (1.001e-4, False)])
def test_a_limit_step_is_no_drift(drift, counted):
    log = settled_log(4, drift)
    log[signals.ARM_WRENCHES][2:, 2] += 0.5
    log[signals.ARM_WRENCHES][2:, 8] -= 0.5
    assert (lyapunov_max_rise(log, 0.05) > 0.0) == counted


def test_phi_s_rise_does_not_count_while_the_object_wrench_steps():
    log = settled_log(4, 0.0)
    log[signals.ARM_WRENCHES][2:, 2] += 0.5
    log[signals.ARM_WRENCHES][2:, 8] -= 0.5
    assert lyapunov_max_rise(log, 0.05) > 0.0
    log[signals.DESIRED_OBJECT_WRENCH][2:, 2] = 33.5
    assert lyapunov_max_rise(log, 0.05) == 0.0
