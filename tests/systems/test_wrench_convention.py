import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix

from coopdrake.systems.wrench_convention import (
    acting_on_drake_order,
    rotated_to_drake_order,
    spatial_force_from_wrench,
    wrench_from_spatial_force,
)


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
