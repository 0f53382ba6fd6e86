"""The one place where wrench 6-vectors change order at the plant boundary.

coopdrake's wrenches are (force; torque), the papers' order and that of the
grasp matrix (2). Drake's SpatialForce, and the rows of its spatial-velocity
Jacobians, are (torque; force) and (angular; translational). Convert only
here.

Units: N and N·m.
"""

import numpy as np
from pydrake.multibody.math import SpatialForce


def wrench_from_drake_order(F_drake) -> np.ndarray:
    """(torque; force) -> (force; torque); works on (..., 6) arrays."""
    F_drake = np.asarray(F_drake, dtype=float)
    return np.concatenate((F_drake[..., 3:], F_drake[..., :3]), axis=-1)


def wrench_to_drake_order(wrench) -> np.ndarray:
    """(force; torque) -> (torque; force); works on (..., 6) arrays."""
    wrench = np.asarray(wrench, dtype=float)
    return np.concatenate((wrench[..., 3:], wrench[..., :3]), axis=-1)


def wrench_from_spatial_force(F: SpatialForce) -> np.ndarray:
    """A Drake SpatialForce as a (force; torque) 6-vector."""
    return np.concatenate((F.translational(), F.rotational()))


def spatial_force_from_wrench(wrench) -> SpatialForce:
    """A (force; torque) 6-vector as a Drake SpatialForce."""
    wrench = np.asarray(wrench, dtype=float)
    return SpatialForce(tau=wrench[3:], f=wrench[:3])
