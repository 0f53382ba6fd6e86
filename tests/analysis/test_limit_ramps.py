"""The rate bound against the allocator subsystem under falling limits, and
the convexity certificate (which fails for a U that is not monotone)."""

import numpy as np
import pytest

from coopdrake.analysis import limit_ramps
from coopdrake.analysis.limit_ramps import (
    RampCase,
    hessian_certificate,
    measured_boundary,
    predicted_boundary,
    ramp_peak,
)

LIMITS = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
LIMITS[8] = 40.0
#: The capacity drop as a ramp: arm 2's f_z limit 40 -> 12 N, the beam.
CASE = RampCase(
    p_OGs_O=np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]),
    beta=(0.5, 0.5),
    F_O=np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0]),
    initial_limits=LIMITS,
    index=8,
    final_limit=12.0,
)


def test_below_the_bound_the_allocation_tracks_above_it_lags():
    bound = predicted_boundary(CASE, 100.0)
    slow, fast = ramp_peak(CASE, 100.0, 0.5 * bound), ramp_peak(CASE, 100.0, 2 * bound)
    assert slow["peak_ratio"] <= 1.05 and slow["time_over_s"] == 0.0
    assert fast["peak_ratio"] > 1.05 and fast["time_over_s"] > 0.0


def test_the_measured_boundary_is_the_bound_within_a_few_per_cent():
    bound = predicted_boundary(CASE, 100.0)
    found = measured_boundary(CASE, 100.0, bound)
    assert found["high"] / found["low"] <= 1.05
    # The bound errs high, by about 2 %: the arms taking the shed load see
    # their own weights U h grow, which the model holds at their start.
    assert 0.95 * bound < found["boundary"] < bound
    assert ramp_peak(CASE, 100.0, found["low"])["peak_ratio"] <= 1.05
    assert ramp_peak(CASE, 100.0, found["high"])["peak_ratio"] > 1.05


@pytest.mark.parametrize("arms", [2, 3])
def test_phi_is_convex_in_w_at_a_thousand_sampled_states(arms):
    certificate = hessian_certificate(arms, 1000)
    assert certificate["samples"] == 1000
    assert certificate["min_relative_eigenvalue"] >= -1e-9


def test_a_weight_that_falls_with_the_wrench_breaks_the_certificate(monkeypatch):
    def falling(h_tilde, hbar, epsilon):  # U h then falls beyond half the limit
        return ((1.0 + epsilon) * hbar - np.minimum(np.abs(h_tilde), hbar)) / hbar**2

    monkeypatch.setattr(limit_ramps, "allocation_weights", falling)
    assert hessian_certificate(2, 200)["min_relative_eigenvalue"] < -1e-9
