import numpy as np
import pytest
from hypothesis import given

from coopdrake.systems.grasp import (
    cross,
    grasp_matrix,
    grasp_null_space,
    point_contact_grasp_matrix,
    skew,
)
from tests.strategies import grasps


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(0)
    u, w = rng.normal(size=(2, 3))
    np.testing.assert_allclose(skew(u) @ w, np.cross(u, w), atol=1e-15)
    np.testing.assert_array_equal(skew(u), -skew(u).T)


def test_cross_is_numpy_s_cross_product_bit_for_bit():
    rng = np.random.default_rng(1)
    for u, w in rng.normal(size=(100, 2, 3)):
        np.testing.assert_array_equal(cross(u, w), np.cross(u, w))


def test_skew_stacks():
    u = np.arange(6.0).reshape(2, 3)
    assert skew(u).shape == (2, 3, 3)
    np.testing.assert_array_equal(skew(u)[1], skew(u[1]))


def test_grasp_matrix_matches_eq_2_by_blocks():
    p_OGs_O = np.array([[-1.0, 0.0, 0.0], [0.0, 2.0, 0.5]])
    G = grasp_matrix(p_OGs_O)
    assert G.shape == (6, 12)
    for i, r in enumerate(p_OGs_O):
        block = G[:, 6 * i : 6 * i + 6]
        np.testing.assert_array_equal(block[:3, :3], np.eye(3))
        np.testing.assert_array_equal(block[:3, 3:], np.zeros((3, 3)))
        np.testing.assert_array_equal(block[3:, :3], skew(r))
        np.testing.assert_array_equal(block[3:, 3:], np.eye(3))


def test_grasp_matrix_sums_forces_and_moments_about_O():
    p_OGs_O = np.array([[0.0, -0.4, 0.0], [0.0, 0.4, 0.0]])
    h = np.array([0, 0, 10.0, 0, 0, 0, 0, 0, 5.0, 1.0, 0, 0])
    # Forces add up; the torque about O is sum r_i x f_i + t_i.
    expected = np.r_[0, 0, 15.0, -4.0 + 2.0 + 1.0, 0, 0]
    np.testing.assert_allclose(grasp_matrix(p_OGs_O) @ h, expected, atol=1e-12)


def test_point_contact_grasp_matrix_is_chen_eq_30():
    # Chen & Papavassilopoulos object A: r_1 = (-1, 0, 0), r_2 = (2, 0, 0).
    W = point_contact_grasp_matrix([[-1.0, 0, 0], [2.0, 0, 0]])
    expected = np.array(
        [
            [1, 0, 0, 1, 0, 0],
            [0, 1, 0, 0, 1, 0],
            [0, 0, 1, 0, 0, 1],
            [0, 0, 0, 0, 0, 0],
            [0, 0, 1, 0, 0, -2],
            [0, -1, 0, 0, 2, 0],
        ]
    )
    np.testing.assert_array_equal(W, expected)


def test_point_contact_grasp_matrix_rotates_lever_arms():
    R_WO = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    p_OCs_O = np.array([[1.0, 0, 0], [-1.0, 0.5, 0]])
    W = point_contact_grasp_matrix(p_OCs_O, R_WO)
    np.testing.assert_allclose(W[3:, :3], skew(R_WO @ p_OCs_O[0]))
    with pytest.raises(ValueError, match="R_WO must be a rotation"):
        point_contact_grasp_matrix(p_OCs_O, 2 * np.eye(3))


@given(grasps())
def test_null_space_is_orthonormal_and_complete(p_OGs_O):
    G = grasp_matrix(p_OGs_O)
    Z = grasp_null_space(G)
    count = p_OGs_O.shape[0]
    assert Z.shape == (6 * count, 6 * count - 6)
    np.testing.assert_allclose(G @ Z, 0.0, atol=1e-12)
    np.testing.assert_allclose(Z.T @ Z, np.eye(Z.shape[1]), atol=1e-12)


def test_point_contact_null_space_of_object_a_is_the_squeeze():
    Z = grasp_null_space(point_contact_grasp_matrix([[-1.0, 0, 0], [2.0, 0, 0]]))
    assert Z.shape == (6, 1)
    np.testing.assert_allclose(np.abs(Z[:, 0]), np.r_[1, 0, 0, 1, 0, 0] / np.sqrt(2))


@pytest.mark.parametrize(
    "points, message",
    [
        ([[0.0, 0, 0]], "at least 2 points"),
        ([[0.0, 0], [1, 1]], r"shape \(N, 3\)"),
        ([[0.0, 0, np.nan], [1, 0, 0]], "must be finite"),
        ([[0.2, 0.1, 0], [0.2, 0.1, 0]], "coincide"),
        ([["a", 0, 0], [1, 0, 0]], "must be numeric"),
    ],
)
def test_bad_grasp_points_are_named(points, message):
    with pytest.raises((ValueError, TypeError), match=message):
        grasp_matrix(points)
