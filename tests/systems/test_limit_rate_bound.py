"""The rate bound's one-dimensional model: its weight, its endless-ramp
limit, its scaling in K and its edge cases."""

import math

import numpy as np
import pytest

from coopdrake.systems.dynamic_allocator import null_space_projector
from coopdrake.systems.limit_rate_bound import (
    endless_ramp_rate,
    limit_fall_rate_bound,
    ramp_coefficients,
    ratio_along_profile,
    ratio_along_ramp,
    ratio_weight,
    slowest_overload_stretch,
)
from coopdrake.systems.static_allocation import allocate_wrench

EPS = 0.05
P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
H = allocate_wrench([0.0, 0.0, 33.4, 0.0, 0.0, 0.0], P_OGS_O, [0.5, 0.5], None)
LIMITS = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
LIMITS[8] = 40.0
G_PERP = null_space_projector(P_OGS_O, [0.5, 0.5])


def test_the_weight_is_u_h_as_a_function_of_the_ratio():
    np.testing.assert_allclose(
        ratio_weight([0.0, 0.5, 1.0, 1.0 + EPS, 2.0], EPS),
        [0.0, 0.5 / (0.5 + EPS), 1.0 / EPS, (1.0 + EPS) / EPS, 2.0 / EPS],
    )


def test_the_coefficients_are_those_of_the_flow():
    M_kk, c, rho0 = ramp_coefficients(H, LIMITS, 8, G_PERP, 100.0, EPS)
    M = 100.0 * G_PERP @ G_PERP.T
    assert M_kk == pytest.approx(M[8, 8])
    g = H / ((1 + EPS) * LIMITS - np.minimum(np.abs(H), LIMITS))
    assert c == pytest.approx(M[8] @ g - M[8, 8] * g[8])
    assert rho0 == pytest.approx(H[8] / 40.0)
    # The flow itself: d|h_8|/dt = -(M g)_8 = -(M_kk g_8 + c).
    assert -(M @ g)[8] == pytest.approx(-(M_kk * g[8] + c))


def test_the_coupling_takes_the_sign_of_the_limited_entry():
    # Mixed signs and every entry nonzero; a plain loop as the oracle.
    h = H + np.array([1.5, -2.0, 0.0, 0.7, -0.3, 0.2, -1.1, 0.4, 0.0, -0.5, 0.6, -0.1])
    for k in (2, 8, 4, 10):  # f_z of each arm (> 0), and a t_y (< 0 on arm 2)
        for flipped in (h, -h):
            M_kk, c, rho0 = ramp_coefficients(flipped, LIMITS, k, G_PERP, 100.0, EPS)
            M = 100.0 * G_PERP @ G_PERP.T
            rho = np.abs(flipped) / LIMITS
            g = [  # U(h) h, eqs. (18)-(19), entry by entry
                flipped[j] / ((1 + EPS) * LIMITS[j] - min(abs(flipped[j]), LIMITS[j]))
                for j in range(12)
            ]
            coupling = sum(M[k, j] * g[j] for j in range(12) if j != k)
            assert c == pytest.approx(np.sign(flipped[k]) * coupling, rel=1e-12)
            assert M_kk == pytest.approx(M[k, k]) and rho0 == pytest.approx(rho[k])
        # The model is even in h: flipping every entry changes nothing.
        assert ramp_coefficients(-h, LIMITS, k, G_PERP, 100.0, EPS) == pytest.approx(
            ramp_coefficients(h, LIMITS, k, G_PERP, 100.0, EPS)
        )
    assert ramp_coefficients(h, LIMITS, 10, G_PERP, 100.0, EPS)[1] != 0.0


def test_an_endless_ramp_is_followed_just_below_its_rate_and_not_above():
    M_kk, c, rho0 = ramp_coefficients(H, LIMITS, 8, G_PERP, 100.0, EPS)
    rate = endless_ramp_rate(M_kk, c, EPS)
    assert ratio_along_ramp(0.98 * rate, M_kk, c, rho0, EPS, 30.0) < 1.0 + EPS
    assert ratio_along_ramp(1.02 * rate, M_kk, c, rho0, EPS, 30.0) > 1.0 + EPS


def test_the_bound_meets_one_plus_eps_at_the_ramp_s_end_and_scales_with_k():
    bound = limit_fall_rate_bound(H, LIMITS, 8, G_PERP, 100.0, EPS, 12.0)
    M_kk, c, rho0 = ramp_coefficients(H, LIMITS, 8, G_PERP, 100.0, EPS)
    peak = ratio_along_ramp(bound, M_kk, c, rho0, EPS, math.log(40.0 / 12.0))
    assert peak == pytest.approx(1.0 + EPS, abs=1e-6)
    # A finite ramp can go faster than an endless one.
    assert bound > endless_ramp_rate(M_kk, c, EPS)
    # K scales time: four times the gain, four times the rate.
    faster = limit_fall_rate_bound(H, LIMITS, 8, G_PERP, 400.0, EPS, 12.0)
    assert faster == pytest.approx(4.0 * bound, rel=1e-5)


def test_a_fall_the_old_wrench_fits_needs_no_bound():
    # 16.7 N fits (1 + eps) 16 N: even a step is tracked.
    assert limit_fall_rate_bound(H, LIMITS, 8, G_PERP, 100.0, EPS, 16.0) == math.inf


def test_a_sampled_linear_profile_is_the_ramp_and_its_stretch_the_rate_ratio():
    M_kk, c, rho0 = ramp_coefficients(H, LIMITS, 8, G_PERP, 100.0, EPS)
    bound = limit_fall_rate_bound(H, LIMITS, 8, G_PERP, 100.0, EPS, 12.0)
    rate = 2.0 * bound
    times = np.linspace(0.0, 28.0 / rate, 400)
    limits = 40.0 - rate * times
    peak = ratio_along_profile(times, limits, M_kk, c, rho0, EPS)
    log_fall = math.log(40.0 / 12.0)
    assert peak == pytest.approx(ratio_along_ramp(rate, M_kk, c, rho0, EPS, log_fall))
    # Played twice as slow, the ramp falls at the bound: just 1 + eps.
    stretch = slowest_overload_stretch(times, limits, M_kk, c, rho0, EPS)
    assert stretch == pytest.approx(2.0, rel=1e-3)


def test_a_profile_no_speed_overloads_needs_no_stretch():
    M_kk, c, rho0 = ramp_coefficients(H, LIMITS, 8, G_PERP, 100.0, EPS)
    times = np.linspace(0.0, 1.0, 50)
    limits = 40.0 - 20.0 * times  # ends at 20 N: 16.7 N fits
    assert slowest_overload_stretch(times, limits, M_kk, c, rho0, EPS) == 0.0
