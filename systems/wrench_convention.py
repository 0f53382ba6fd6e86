"""The one place where wrench 6-vectors change order at the plant boundary.

coopdrake's wrenches are (force; torque), the papers' order and that of the
grasp matrix (2). Drake's SpatialForce, and the rows of its spatial-velocity
Jacobians, are (torque; force) and (angular; translational). Convert only
here.

Units: N and N·m.
"""

import numpy as np
from pydrake.multibody.math import SpatialForce

#: Axis names of a wrench in coopdrake's (force; torque) order.
WRENCH_AXES = ("f_x", "f_y", "f_z", "t_x", "t_y", "t_z")


def rotated_to_drake_order(R_WO, wrench_O) -> np.ndarray:
    """(t_W; f_W): the wrench (f_O; t_O) rotated by R_WO, in Drake's order."""
    # The rows (t_O, f_O), each rotated: one product, no copy to ravel.
    rows_in_drake_order = np.asarray(wrench_O, dtype=float).reshape(2, 3)[::-1]
    return (rows_in_drake_order @ np.asarray(R_WO).T).ravel()


def acting_on_drake_order(matrix) -> np.ndarray:
    """B with B (t; f) = matrix (f; t): a map of (force; torque) wrenches made
    to take Drake's SpatialForce coefficients (``get_coeffs()``) instead."""
    return np.roll(np.asarray(matrix, dtype=float), 3, axis=-1)


def in_wrench_order(drake_ordered) -> np.ndarray:
    """(translational; rotational): a 6-vector in Drake's order (V_WA_W =
    (w; v), a SpatialForce's (t; f) coefficients), or the rows of a (6, n)
    spatial-velocity Jacobian, in coopdrake's order."""
    rows = np.asarray(drake_ordered, dtype=float)
    return np.concatenate((rows[3:], rows[:3]))


def rotated_in_wrench_order(R_AW, J_V_W) -> np.ndarray:
    """(R_AW J[3:]; R_AW J[:3]): a (6, n) spatial-velocity Jacobian in W
    (rows (angular; translational)) re-expressed in A, rows in coopdrake's
    (translational; rotational) order."""
    R_AW = np.asarray(R_AW)
    return np.concatenate((R_AW @ J_V_W[3:], R_AW @ J_V_W[:3]))


def gain_in_drake_order(gain) -> np.ndarray:
    """A (translation; rotation) 6x6 gain acting on Drake's (rotation;
    translation) errors: its blocks swapped, P K P^T."""
    return np.roll(np.roll(np.asarray(gain, dtype=float), 3, axis=0), 3, axis=1)


def wrench_from_spatial_force(F: SpatialForce) -> np.ndarray:
    """A Drake SpatialForce as a (force; torque) 6-vector."""
    return np.concatenate((F.translational(), F.rotational()))


def spatial_force_from_wrench(wrench) -> SpatialForce:
    """A (force; torque) 6-vector as a Drake SpatialForce."""
    wrench = np.asarray(wrench, dtype=float)
    return SpatialForce(tau=wrench[3:], f=wrench[:3])


def wrench_rotation(R_AB) -> np.ndarray:
    """The 6x6 map blockdiag(R_AB, R_AB) taking a (force; torque) wrench
    expressed in B to the same wrench expressed in A (same point)."""
    return np.kron(np.eye(2), np.asarray(R_AB, dtype=float).reshape(3, 3))
