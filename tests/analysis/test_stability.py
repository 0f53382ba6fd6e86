import numpy as np
import pytest

from coopdrake.analysis.stability import (
    check_stability,
    find_equilibrium,
    flow_jacobian,
)
from coopdrake.systems.dynamic_allocator import allocator_flow, null_space_projector
from coopdrake.systems.static_allocation import allocate_wrench

BEAM_P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
BEAM_H_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def beam_report():
    limits = np.tile([50.0, 50.0, 50.0, 10.0, 10.0, 10.0], 2)
    limits[8] = 12.0
    return check_stability(BEAM_P_OGS_O, [0.5, 0.5], BEAM_H_O, limits, duration=1.0)


def test_equilibrium_is_the_errata_5b_point(beam_report):
    h_star = beam_report.equilibrium_arm_wrenches.reshape(2, 6)
    np.testing.assert_allclose(h_star[:, 2], [26.01, 7.40], atol=0.005)
    np.testing.assert_allclose(h_star[:, 3], [3.72, 3.72], atol=0.005)
    assert beam_report.equilibrium_flow_residual < 1e-9
    assert beam_report.simulated_equilibrium_error < 1e-6


def test_linearization_is_hurwitz_with_a_positive_lyapunov_matrix(beam_report):
    assert beam_report.eigenvalues.size == 6  # 6N - 6 free directions
    assert beam_report.max_real_part < 0.0
    assert beam_report.lyapunov_min_eigenvalue > 0.0
    assert beam_report.jacobian_finite_difference_error < 1e-6


def test_trajectory_keeps_phi_monotone_and_the_object_wrench(beam_report):
    assert beam_report.phi_max_increase <= 1e-10 * beam_report.phi_initial
    assert beam_report.max_grasp_residual < 1e-9
    assert beam_report.settling_time < 0.5
    assert beam_report.ramp_max_limit_ratio <= 1.0
    assert beam_report.is_stable
    assert "stable: True" in beam_report.format()


def test_equilibrium_with_a_matrix_gain_lies_in_its_free_directions():
    rng = np.random.default_rng(5)
    p_OGs_O = rng.uniform(-0.5, 0.5, (3, 3))
    beta = np.array([0.5, 0.3, 0.2])
    h = allocate_wrench(rng.normal(scale=10, size=6), p_OGs_O, beta)
    hbar = np.abs(h) + rng.uniform(1.0, 5.0, 18)
    G_perp = null_space_projector(p_OGs_O, beta)
    K = np.diag(rng.uniform(10.0, 100.0, 18))
    w_star = find_equilibrium(h, hbar, G_perp, K, 0.05)
    assert np.abs(allocator_flow(w_star, h, hbar, G_perp, K, 0.05)).max() < 1e-9
    # w* = K G_perp^T z: reached from w = 0.
    z = np.linalg.lstsq(K @ G_perp.T, w_star, rcond=None)[0]
    np.testing.assert_allclose(K @ G_perp.T @ z, w_star, atol=1e-9)
    eigenvalues = np.linalg.eigvals(flow_jacobian(w_star, h, hbar, G_perp, K, 0.05))
    assert np.sum(np.abs(eigenvalues) < 1e-9) == 6
