import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from coopdrake.systems.grasp import grasp_matrix, skew
from coopdrake.systems.static_allocation import (
    ZERO_OFFSET_MIN_SHARE,
    allocate_wrench,
    allocation_matrix,
    compensation_matrix,
    compensation_wrench,
    nominal_inverse,
    virtual_center_of_mass,
    weighted_generalized_inverse,
    zero_offset_weights,
)
from tests.strategies import grasps, shares, wrenches

TABLE_P_OGS_O = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
TABLE_F_O = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
TABLE_BETA = np.array([0.7, 0.3])
SEC_V_P_OGS_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
SEC_V_H_O = np.array([0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0])


def weighted_least_norm(F_O, p_OGs_O, beta):
    """min h^T W h s.t. G h = F_O with W = blockdiag(I_6 / beta_i), by numpy.

    Substituting h = W^(-1/2) y gives the minimum-norm solution of an
    underdetermined system, which lstsq returns.
    """
    scale = np.repeat(np.sqrt(beta), 6)
    y = np.linalg.lstsq(grasp_matrix(p_OGs_O) * scale, F_O, rcond=None)[0]
    return scale * y


def weighted_least_norm_qp(F_O, p_OGs_O, beta):
    """Problem (5) as a QP through Drake's MathematicalProgram (Clarabel)."""
    count = len(beta)
    prog = MathematicalProgram()
    h = prog.NewContinuousVariables(6 * count, "h")
    prog.AddQuadraticCost(
        np.diag(np.repeat(2.0 / np.asarray(beta), 6)), np.zeros(6 * count), h, True
    )
    prog.AddLinearEqualityConstraint(grasp_matrix(p_OGs_O), F_O, h)
    result = ClarabelSolver().Solve(prog)
    assert result.is_success()
    return result.GetSolution(h)


# Table I (errata items 1 and 2 give row A unrounded): (h_1, h_2) per row.
TABLE_I = {
    "A": (None, [0, 6.087, 0, 0, 0, 1.522], [0, 3.913, 0, 0, 0, 0.652]),
    "B": ([0.5, 0.5], [0, 6, 0, 0, 0, 1], [0, 4, 0, 0, 0, 1]),
    "C": ([1.0, 0.0], [0, 7, 0, 0, 0, 4], [0, 3, 0, 0, 0, 0]),
}
# Table I as printed, to half of its last printed digit.
PRINTED_ROW_A = ([0, 6.1, 0, 0, 0, 1.52], [0, 3.9, 0, 0, 0, 0.65])


@pytest.mark.parametrize("row", sorted(TABLE_I))
def test_table_i_rows(row):
    lam, h_1, h_2 = TABLE_I[row]
    h = allocate_wrench(TABLE_F_O, TABLE_P_OGS_O, TABLE_BETA, lam)
    np.testing.assert_allclose(h, np.r_[h_1, h_2], atol=0.005)


def test_table_i_row_a_matches_its_printed_rounding():
    h = allocate_wrench(TABLE_F_O, TABLE_P_OGS_O, TABLE_BETA).reshape(2, 6)
    np.testing.assert_allclose(h[:, 1], [6.1, 3.9], atol=0.05)
    np.testing.assert_allclose(h[:, 5], [1.52, 0.65], atol=0.005)


def test_section_iii_c_offset_and_disturbance_torque():
    Delta = virtual_center_of_mass(TABLE_P_OGS_O, TABLE_BETA)
    np.testing.assert_allclose(Delta, [-0.4, 0, 0], atol=1e-15)
    # eq. (8): t_Delta = Delta x f_o = (0, 0, -4) N·m (errata item 3).
    h_Delta = compensation_wrench(TABLE_F_O, TABLE_P_OGS_O, TABLE_BETA)
    np.testing.assert_allclose(h_Delta, [0, 0, 0, 0, 0, -4.0], atol=1e-12)


@pytest.mark.parametrize(
    "beta, lam, f_z, t_x",
    [
        ([0.5, 0.5], None, (16.702, 16.702), (0.0, 0.0)),
        ([0.7, 0.3], None, (22.591, 10.812), (3.298, 1.413)),
        ([0.7, 0.3], [1.0, 0.0], (23.382, 10.021), (5.344, 0.0)),
    ],
)
def test_section_v_desired_wrenches(beta, lam, f_z, t_x):
    h = allocate_wrench(SEC_V_H_O, SEC_V_P_OGS_O, beta, lam).reshape(2, 6)
    np.testing.assert_allclose(h[:, 2], f_z, atol=5e-4)
    np.testing.assert_allclose(h[:, 3], t_x, atol=5e-4)
    np.testing.assert_allclose(h[:, [0, 1, 4, 5]], 0.0, atol=1e-12)


@given(st.data())
def test_eq_6_is_the_optimum_of_problem_5(data):
    p_OGs_O = data.draw(grasps())
    beta = data.draw(shares(len(p_OGs_O)))
    F_O = data.draw(wrenches())
    h = allocate_wrench(F_O, p_OGs_O, beta)
    np.testing.assert_allclose(h, weighted_least_norm(F_O, p_OGs_O, beta), atol=1e-9)
    np.testing.assert_allclose(
        weighted_generalized_inverse(p_OGs_O, beta) @ F_O, h, atol=1e-9
    )


@given(st.data())
def test_eq_6_equals_a_drake_qp_of_problem_5(data):
    p_OGs_O = data.draw(grasps(max_count=8))
    beta = data.draw(shares(len(p_OGs_O)))
    F_O = data.draw(wrenches())
    h = allocate_wrench(F_O, p_OGs_O, beta)
    np.testing.assert_allclose(h, weighted_least_norm_qp(F_O, p_OGs_O, beta), atol=1e-6)


@given(st.data())
def test_allocation_realises_the_object_wrench_for_any_lambda(data):
    p_OGs_O = data.draw(grasps())
    count = len(p_OGs_O)
    beta = data.draw(shares(count))
    lam = data.draw(shares(count, allow_zero=True))
    F_O = data.draw(wrenches())
    h = allocate_wrench(F_O, p_OGs_O, beta, lam)
    residual = np.abs(grasp_matrix(p_OGs_O) @ h - F_O).max()
    assert residual <= 1e-9 * max(1.0, np.abs(F_O).max())


@given(st.data())
def test_closed_form_equals_the_matrices_of_eqs_10_to_13(data):
    p_OGs_O = data.draw(grasps())
    count = len(p_OGs_O)
    beta = data.draw(shares(count))
    lam = data.draw(shares(count, allow_zero=True))
    F_O = data.draw(wrenches())
    expected = nominal_inverse(p_OGs_O, beta) @ F_O + compensation_matrix(
        p_OGs_O, beta, lam
    ) @ compensation_wrench(F_O, p_OGs_O, beta)
    np.testing.assert_allclose(
        allocate_wrench(F_O, p_OGs_O, beta, lam), expected, atol=1e-9
    )
    np.testing.assert_allclose(
        allocation_matrix(p_OGs_O, beta, lam) @ F_O, expected, atol=1e-9
    )


@given(st.data())
def test_lambda_equal_to_beta_is_eq_6(data):
    p_OGs_O = data.draw(grasps())
    beta = data.draw(shares(len(p_OGs_O)))
    F_O = data.draw(wrenches())
    np.testing.assert_allclose(
        allocate_wrench(F_O, p_OGs_O, beta, beta),
        allocate_wrench(F_O, p_OGs_O, beta),
        atol=1e-10,
    )


def test_nominal_inverse_is_eq_10_when_delta_is_zero():
    p_OGs_O = np.array([[1.0, 0.2, 0], [-1.0, -0.2, 0]])
    beta = np.array([0.5, 0.5])
    I_t = sum(b * skew(r) @ skew(r).T for b, r in zip(beta, p_OGs_O, strict=True))
    K = np.linalg.inv(np.eye(3) + I_t)
    expected = np.vstack(
        [
            np.block([[b * np.eye(3), -b * skew(r) @ K], [np.zeros((3, 3)), b * K]])
            for b, r in zip(beta, p_OGs_O, strict=True)
        ]
    )
    np.testing.assert_allclose(nominal_inverse(p_OGs_O, beta), expected, atol=1e-15)


def test_allocation_is_a_right_inverse():
    rng = np.random.default_rng(3)
    p_OGs_O = rng.normal(size=(5, 3))
    beta = np.full(5, 0.2)
    lam = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    A = allocation_matrix(p_OGs_O, beta, lam)
    np.testing.assert_allclose(grasp_matrix(p_OGs_O) @ A, np.eye(6), atol=1e-12)


def test_batched_allocation_equals_one_by_one():
    rng = np.random.default_rng(4)
    F_Os = rng.normal(size=(7, 6))
    p_OGs_O = rng.normal(size=(3, 3))
    beta, lam = [0.2, 0.3, 0.5], [1.0, 0.0, 0.0]
    batch = allocate_wrench(F_Os, p_OGs_O, beta, lam)
    assert batch.shape == (7, 18)
    for F_O, h in zip(F_Os, batch, strict=True):
        np.testing.assert_allclose(
            h, allocate_wrench(F_O, p_OGs_O, beta, lam), atol=1e-12
        )


# Proposition 1 (errata item 3b).
def test_zero_offset_weights_of_an_opposite_pair():
    c = 2.5
    beta = zero_offset_weights([[-c, 0.0, 0.0], [1.0, 0.0, 0.0]])
    # r_1 = -c r_2 gives beta = (1, c) / (1 + c).
    np.testing.assert_allclose(beta, np.array([1.0, c]) / (1.0 + c), atol=1e-12)


def test_zero_offset_weights_of_a_non_opposite_pair_raise():
    with pytest.raises(ValueError, match="relative interior of the convex hull"):
        zero_offset_weights([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def test_zero_offset_weights_of_three_coplanar_points_around_o():
    p_OGs_O = np.array([[1.0, 0.0, 0.0], [-0.5, 0.8, 0.0], [-0.5, -0.4, 0.0]])
    beta = zero_offset_weights(p_OGs_O)
    np.testing.assert_allclose(beta @ p_OGs_O, 0.0, atol=1e-12)
    # Unique: the barycentric coordinates of O in the triangle.
    A = np.vstack((p_OGs_O[:, :2].T, np.ones(3)))
    np.testing.assert_allclose(beta, np.linalg.solve(A, [0, 0, 1]), atol=1e-9)


def test_zero_offset_weights_of_three_points_spanning_r3_raise():
    with pytest.raises(ValueError, match="Proposition 1"):
        zero_offset_weights([[1.0, 0.1, 0.0], [-0.5, 0.8, 0.2], [-0.5, -0.4, -0.3]])


def test_zero_offset_weights_of_a_tetrahedron_around_o():
    p_OGs_O = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) + [
        0.2,
        0,
        0,
    ]
    beta = zero_offset_weights(p_OGs_O)
    np.testing.assert_allclose(beta @ p_OGs_O, 0.0, atol=1e-12)
    A = np.vstack((p_OGs_O.T, np.ones(4)))
    np.testing.assert_allclose(beta, np.linalg.solve(A, [0, 0, 0, 1]), atol=1e-9)
    assert np.all(beta > 0)


def test_zero_offset_weights_of_six_points_pick_the_analytic_center():
    p_OGs_O = np.array(
        [
            [1.0, 0, 0],
            [-2.0, 0, 0],
            [0, 1.0, 0],
            [0, -0.5, 0],
            [0, 0, 1.0],
            [0, 0, -3.0],
        ]
    )
    beta = zero_offset_weights(p_OGs_O)
    assert np.all(beta > 0)
    assert abs(beta.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(beta @ p_OGs_O, 0.0, atol=1e-12)
    # Optimality of max sum ln(beta): 1 / beta is orthogonal to the feasible
    # directions, i.e. it lies in the row space of [R; 1^T].
    A = np.vstack((p_OGs_O.T, np.ones(6)))
    multipliers = np.linalg.lstsq(A.T, 1.0 / beta, rcond=None)[0]
    np.testing.assert_allclose(A.T @ multipliers, 1.0 / beta, rtol=1e-12)


def test_coplanar_grasps_pick_the_analytic_center_of_their_plane():
    # Five grasps in one plane through O (a plate held at its rim): [R; 1^T]
    # has rank 3, so the solutions form a 2-D polytope, not a point.
    p_OGs_O = np.array(
        [[1.0, 0.0, 0.0], [-1.0, 0.2, 0.0], [0.1, 1.0, 0.0], [0.0, -1.5, 0.0],
         [0.5, 0.5, 0.0]]
    )  # fmt: skip
    beta = zero_offset_weights(p_OGs_O)
    assert np.all(beta > 0) and abs(beta.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(beta @ p_OGs_O, 0.0, atol=1e-12)
    A = np.vstack((p_OGs_O.T, np.ones(5)))
    assert np.linalg.matrix_rank(A) == 3
    multipliers = np.linalg.lstsq(A.T, 1.0 / beta, rcond=None)[0]
    np.testing.assert_allclose(A.T @ multipliers, 1.0 / beta, rtol=1e-12)


def test_zero_offset_weights_are_uniform_when_uniform_works():
    p_OGs_O = np.vstack((np.eye(3), -np.eye(3)))
    np.testing.assert_allclose(
        zero_offset_weights(p_OGs_O), np.full(6, 1 / 6), atol=1e-9
    )


GOOD_P = [[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]]


@pytest.mark.parametrize(
    "F_O, p_OGs_O, beta, lam, message",
    [
        (SEC_V_H_O, GOOD_P, [0.5, 0.3, 0.2], None, r"beta must have shape \(2,\)"),
        (SEC_V_H_O, GOOD_P, [1.0, 0.0], None, r"beta must lie in \(0, 1\)"),
        (SEC_V_H_O, GOOD_P, [0.7, 0.5], None, "beta must sum to 1, got 1.2"),
        (SEC_V_H_O, GOOD_P, [np.nan, 0.5], None, "beta must be finite"),
        (SEC_V_H_O, GOOD_P, [0.5, 0.5], [1.2, -0.2], r"lam must lie in \[0, 1\]"),
        (SEC_V_H_O, GOOD_P, [0.5, 0.5], [0.5, 0.6], "lam must sum to 1"),
        (SEC_V_H_O, GOOD_P, [0.5, 0.5], [1.0], r"lam must have shape \(2,\)"),
        (SEC_V_H_O, [[0.0, 0.0, 0.0]], [1.0], None, "at least 2 points"),
        (SEC_V_H_O, [[0.0, 0.0], [0.0, 1.0]], [0.5, 0.5], None, r"shape \(N, 3\)"),
        (
            SEC_V_H_O,
            [[np.inf, 0, 0], [0, 1.0, 0]],
            [0.5, 0.5],
            None,
            "p_OGs_O must be finite",
        ),
        (SEC_V_H_O, [[0.1, 0.2, 0], [0.1, 0.2, 0]], [0.5, 0.5], None, "coincide"),
        ([0.0, 0.0, 1.0], GOOD_P, [0.5, 0.5], None, r"F_O must have shape \(6,\)"),
        ([0.0, 0.0, np.nan, 0, 0, 0], GOOD_P, [0.5, 0.5], None, "F_O must be finite"),
    ],
)
def test_bad_input_is_named(F_O, p_OGs_O, beta, lam, message):
    with pytest.raises(ValueError, match=message):
        allocate_wrench(F_O, p_OGs_O, beta, lam)


def test_the_matrix_functions_check_input_too():
    with pytest.raises(ValueError, match="beta must sum to 1"):
        weighted_generalized_inverse(GOOD_P, [0.6, 0.6])
    with pytest.raises(ValueError, match="lam must sum to 1"):
        compensation_matrix(GOOD_P, [0.5, 0.5], [0.2, 0.2])
    with pytest.raises(ValueError, match="coincide"):
        zero_offset_weights([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@pytest.mark.parametrize(
    "p_OGs_O, shape",
    [
        ([0.0, -0.4, 0.0], "(3,)"),  # one point, not a list of them
        (np.zeros((2, 3, 3)) + [[[0.0, -0.4, 0.0]], [[0.0, 0.4, 0.0]]], "(2, 3, 3)"),
        ([[0.0, -0.4], [0.0, 0.4]], "(2, 2)"),
    ],
)
def test_grasp_points_of_the_wrong_shape_are_named(p_OGs_O, shape):
    F_O = [0.0, 0.0, 33.4, 0.0, 0.0, 0.0]
    message = rf"p_OGs_O must have shape \(N, 3\), got {re.escape(shape)}"
    with pytest.raises(ValueError, match=message):
        allocate_wrench(F_O, p_OGs_O, [0.5, 0.5])


def test_o_on_the_hull_s_boundary_has_no_zero_offset_shares():
    # O on the segment between the first two grasps: Delta = 0 forces the
    # third share to 0, a feasible program with no strictly positive share.
    p_OGs_O = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.3, 1.0, 0.0]]
    with pytest.raises(ValueError, match="not in the relative interior"):
        zero_offset_weights(p_OGs_O)
    inside = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.3, 1.0, 0.0], [0.0, -1.0, 0.0]]
    beta = zero_offset_weights(inside)  # a fourth grasp below: O inside
    assert beta.min() > ZERO_OFFSET_MIN_SHARE
