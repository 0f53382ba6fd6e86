import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity

from coopdrake.systems.wrench_convention import (
    acting_on_drake_order,
    gain_in_drake_order,
    in_wrench_order,
    rotated_in_wrench_order,
    rotated_to_drake_order,
    spatial_force_from_wrench,
    wrench_from_spatial_force,
    wrench_rotation,
)

#: A rotation that is not its own inverse, about a skew axis.
R_AW = RotationMatrix(AngleAxis(0.7, np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)))
#: (f; t) with every entry different.
WRENCH = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])


def test_spatial_force_round_trip_swaps_the_halves():
    wrench = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])  # (f; t)
    F = spatial_force_from_wrench(wrench)
    np.testing.assert_array_equal(F.get_coeffs(), [4, 5, 6, 1, 2, 3])  # (t; f)
    np.testing.assert_array_equal(wrench_from_spatial_force(F), wrench)


def test_rotated_to_drake_order_rotates_both_halves():
    R_WO = RotationMatrix(RollPitchYaw(0.3, -0.2, 1.1)).matrix()
    wrench_O = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    np.testing.assert_allclose(
        rotated_to_drake_order(R_WO, wrench_O),
        np.concatenate((R_WO @ wrench_O[3:], R_WO @ wrench_O[:3])),
        atol=1e-15,
    )


def test_acting_on_drake_order_takes_spatial_force_coefficients():
    # A map of (f; t) wrenches, not symmetric in the halves.
    A = np.arange(36.0).reshape(6, 6)
    wrench = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    F = spatial_force_from_wrench(wrench)
    np.testing.assert_allclose(
        acting_on_drake_order(A) @ F.get_coeffs(), A @ wrench, rtol=1e-15
    )


def test_acting_on_drake_order_takes_a_row_functional_too():
    c = np.array([0.5, -1.0, 2.0, 3.0, -4.0, 0.25])  # c (f; t), a 1-D map
    F = spatial_force_from_wrench(WRENCH)
    assert acting_on_drake_order(c) @ F.get_coeffs() == c @ WRENCH
    stacked = np.stack([c, 2 * c])  # and a stack of such maps
    np.testing.assert_array_equal(acting_on_drake_order(stacked)[1], 2 * (
        acting_on_drake_order(c)
    ))  # fmt: skip


def test_in_wrench_order_puts_the_translational_half_first():
    V = SpatialVelocity(w=[0.1, -0.2, 0.3], v=[1.0, 2.0, -3.0])
    np.testing.assert_array_equal(
        in_wrench_order(V.get_coeffs()), [1.0, 2.0, -3.0, 0.1, -0.2, 0.3]
    )
    J = np.arange(42.0).reshape(6, 7)  # the rows of a (6, 7) Jacobian
    np.testing.assert_array_equal(in_wrench_order(J), np.vstack([J[3:], J[:3]]))


def test_a_jacobian_re_expressed_in_a_maps_as_drake_re_expresses():
    rng = np.random.default_rng(7)
    J_V_W = rng.normal(size=(6, 7))  # rows (w; v), in W
    v = rng.normal(size=7)
    V_W = SpatialVelocity(J_V_W @ v)
    V_A = V_W.Rotate(R_AW)  # Drake's own re-expression
    np.testing.assert_allclose(
        rotated_in_wrench_order(R_AW.matrix(), J_V_W) @ v,
        np.r_[V_A.translational(), V_A.rotational()],
        atol=1e-14,
    )


def test_a_gain_in_drake_order_acts_on_errors_in_drake_order():
    K = np.arange(1.0, 37.0).reshape(6, 6)  # (trans; rot), not symmetric
    error = np.array([0.01, -0.02, 0.03, 0.4, -0.5, 0.6])  # (trans; rot)
    drake_error = np.r_[error[3:], error[:3]]  # (rot; trans)
    wrench = K @ error
    np.testing.assert_allclose(
        gain_in_drake_order(K) @ drake_error, np.r_[wrench[3:], wrench[:3]], rtol=1e-15
    )


def test_a_wrench_rotation_rotates_force_and_torque_alike():
    R = R_AW.matrix()
    M = wrench_rotation(R)
    np.testing.assert_array_equal(M[:3, :3], R)
    np.testing.assert_array_equal(M[3:, 3:], R)
    assert not M[:3, 3:].any() and not M[3:, :3].any()
    np.testing.assert_allclose(
        M @ WRENCH, np.r_[R @ WRENCH[:3], R @ WRENCH[3:]], atol=1e-15
    )
    np.testing.assert_array_equal(wrench_rotation(R.ravel()), M)  # 9 values
