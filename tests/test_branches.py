"""Branches the physics tests do not reach by themselves: the log map near
pi, the backtracking line searches, the random-draws sweep plot."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from coopdrake.analysis.stability import find_equilibrium, free_directions
from coopdrake.experiments.sweep import Sweep
from coopdrake.experiments.sweep_plots import plot_sweep
from coopdrake.systems.dynamic_allocator import (
    allocator_flow,
    check_gain,
    null_space_projector,
)
from coopdrake.systems.object_inverse_dynamics import rotation_vector
from coopdrake.systems.static_allocation import allocate_wrench, zero_offset_weights


@pytest.mark.parametrize("gap", [0.0, 1e-7, 5e-5])
def test_the_log_map_near_pi_keeps_the_angle_and_the_axis(gap):
    rng = np.random.default_rng(11)
    for _ in range(10):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.pi - gap
        R = RotationMatrix(AngleAxis(angle, axis)).matrix()
        r = rotation_vector(R)
        assert np.linalg.norm(r) == pytest.approx(angle, abs=1e-9)
        back = RotationMatrix(AngleAxis(np.linalg.norm(r), r / np.linalg.norm(r)))
        np.testing.assert_allclose(back.matrix(), R, atol=1e-8)
        if gap > 0.0:  # the sign is determined away from pi itself
            np.testing.assert_allclose(r, angle * axis, atol=1e-6)


def test_the_analytic_center_of_a_skewed_grasp_set():
    # Five points around O, far from symmetric: the Newton steps backtrack.
    p_OGs_O = np.array(
        [[1.0, 0.0, 0.0], [-0.1, 0.9, 0.0], [-0.1, -0.9, 0.0], [-2.0, 0.1, 0.0],
         [0.05, 0.0, 0.0]]
    )  # fmt: skip
    beta = zero_offset_weights(p_OGs_O)
    assert beta.min() > 0.0 and beta.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(p_OGs_O.T @ beta, 0.0, atol=1e-12)
    # The analytic center: the gradient 1/beta is normal to the solution set.
    A_eq = np.vstack((p_OGs_O.T, np.ones(5)))
    _, s, Vt = np.linalg.svd(A_eq)
    Z = Vt[int((s > 1e-12 * s[0]).sum()) :].T
    np.testing.assert_allclose(Z.T @ (1.0 / beta), 0.0, atol=1e-8)
    h = allocate_wrench([0, 0, 10.0, 0, 0, 0], p_OGs_O, beta)
    np.testing.assert_allclose(h[3::6], 0.0, atol=1e-9)  # no offset torque


def test_the_equilibrium_search_backtracks_beyond_the_limits():
    p_OGs_O = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]
    h = allocate_wrench([0, 0, 33.4, 0, 0, 0], p_OGs_O, [0.5, 0.5])
    hbar = np.array([50.0] * 3 + [10.0] * 3 + [50.0, 50.0, 0.5] + [10.0] * 3)
    G_perp = null_space_projector(p_OGs_O, [0.5, 0.5])
    K = check_gain(100.0, 12)
    w = find_equilibrium(h, hbar, G_perp, K, 0.05)
    assert np.abs(allocator_flow(w, h, hbar, G_perp, K, 0.05)).max() < 1e-7
    assert abs((h + G_perp @ w)[8]) <= 1.05 * 0.5  # arm 2's f_z near its limit
    Q = free_directions(G_perp, K)
    np.testing.assert_allclose(Q @ (Q.T @ w), w, atol=1e-12)


def test_the_random_draws_plot_has_a_box_per_grid_point(tmp_path):
    sweep = Sweep("hold", "", ["beta"], ["impedance.nullspace_stiffness"])
    records = []
    for index in range(6):
        arm = {"name": "arm1", "desired": [0, 0, 10, 1, 0, 0]}
        arm["measured"] = [0, 0, 10 + 0.01 * index, 1, 0, 0]
        records.append(
            {
                "values": {"beta": [0.5, 0.5] if index % 2 else [0.7, 0.3]},
                "summary": {"arms": [arm]},
            }
        )
    records.append({"values": {"beta": [0.5, 0.5]}, "summary": None})  # raised
    written = plot_sweep(sweep, records, tmp_path / "plots")
    assert [path.name for path in written] == ["grid_beta.png", "random_draws.png"]
    assert all(path.stat().st_size > 5000 for path in written)
