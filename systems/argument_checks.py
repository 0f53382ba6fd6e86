"""Input checks shared by the numpy math and the LeafSystems.

Every check raises ``ValueError`` (or ``TypeError`` for non-numeric input)
whose message names the parameter and the rule it broke, so a bad grasp or
weight vector fails at the call that received it, never as a NaN later.

Notation: N is the number of grasps; points are in m, wrenches in N and N·m.
"""

import math

import numpy as np

#: Tolerance on sum(beta) = 1 and sum(lambda) = 1 (dimensionless).
WEIGHT_SUM_TOLERANCE = 1e-9


def as_float_array(value, name: str) -> np.ndarray:
    """Returns ``value`` as a float64 array, or raises TypeError naming it."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be numeric, got {value!r}") from error


def require_finite(array: np.ndarray, name: str) -> None:
    """Raises ValueError when ``array`` holds a NaN or an infinity."""
    # One reduction on the fast path; the element search only on failure.
    if not math.isfinite(array.sum()) and not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got {array.tolist()}")


def as_vector(value, size: int, name: str) -> np.ndarray:
    """Returns a finite float vector of shape (size,)."""
    array = as_float_array(value, name)
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    require_finite(array, name)
    return array


def as_square_matrix(value, size: int, name: str) -> np.ndarray:
    """Returns a finite float matrix of shape (size, size)."""
    array = as_float_array(value, name)
    if array.shape != (size, size):
        raise ValueError(f"{name} must have shape ({size}, {size}), got {array.shape}")
    require_finite(array, name)
    return array


def as_wrenches(value, name: str) -> np.ndarray:
    """Returns a finite wrench (6,) or a batch of wrenches (T, 6)."""
    array = as_float_array(value, name)
    if array.ndim not in (1, 2) or array.shape[-1] != 6:
        raise ValueError(f"{name} must have shape (6,) or (T, 6), got {array.shape}")
    require_finite(array, name)
    return array


#: Grasp points closer than this (m) on every axis count as one point.
COINCIDENT_POINTS_TOLERANCE = 1e-9


def as_points(value, name: str, *, min_count: int = 2) -> np.ndarray:
    """Returns finite points of shape (N, 3), N >= min_count, not all equal.

    Points count as equal when they lie within
    ``COINCIDENT_POINTS_TOLERANCE`` of each other on every axis.
    """
    array = as_float_array(value, name)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {array.shape}")
    if array.shape[0] < min_count:
        raise ValueError(
            f"{name} must hold at least {min_count} points, got {array.shape[0]}"
        )
    require_finite(array, name)
    if np.ptp(array, axis=0).max() <= COINCIDENT_POINTS_TOLERANCE:
        raise ValueError(
            f"{name}: all {array.shape[0]} points coincide at {array[0].tolist()};"
            " the grasps must be at distinct points"
        )
    return array


def _as_weights(value, count: int, name: str) -> tuple[np.ndarray, float, float, float]:
    """Returns (weights, min, max, sum) of a finite (count,) vector."""
    weights = as_float_array(value, name)
    if weights.shape != (count,):
        raise ValueError(
            f"{name} must have shape ({count},), one entry per grasp, got"
            f" {weights.shape}"
        )
    # Python reductions: several times cheaper than numpy's for small N.
    entries = weights.tolist()
    total = sum(entries)
    if not math.isfinite(total):
        raise ValueError(f"{name} must be finite, got {entries}")
    return weights, min(entries), max(entries), total


def as_load_shares(value, count: int, name: str = "beta") -> np.ndarray:
    """Returns load shares beta: shape (count,), each in (0, 1), sum 1 (eq. 4)."""
    beta, smallest, largest, total = _as_weights(value, count, name)
    if not (smallest > 0.0 and largest < 1.0):
        raise ValueError(
            f"every entry of {name} must lie in (0, 1), got {beta.tolist()}"
        )
    if not abs(total - 1.0) <= WEIGHT_SUM_TOLERANCE:
        raise ValueError(f"{name} must sum to 1, got {total:.12g}")
    return beta


def as_compensation_weights(value, count: int, name: str = "lam") -> np.ndarray:
    """Returns compensation weights lambda: shape (count,), in [0, 1], sum 1."""
    lam, smallest, largest, total = _as_weights(value, count, name)
    if not (smallest >= 0.0 and largest <= 1.0):
        raise ValueError(
            f"every entry of {name} must lie in [0, 1], got {lam.tolist()}"
        )
    if not abs(total - 1.0) <= WEIGHT_SUM_TOLERANCE:
        raise ValueError(
            f"{name} must sum to 1 (else G h != h_o, eq. 1), got {total:.12g}"
        )
    return lam
