"""Grasp matrices of rigid and point-contact grasps (pure numpy).

Notation:
    O    object frame, origin at the object's center of mass.
    G_i  grasp frame i (rigid grasp) or contact point i (point contact).
    W    world frame (Chen & Papavassilopoulos' base frame).
    p_OGs_O  all grasp points from O, expressed in O, shape (N, 3), m.
    Wrenches are (force; torque) 6-vectors in N and N·m; a stack of N arm
    wrenches is (f_1, t_1, ..., f_N, t_N), shape (6N,).
"""

import numpy as np

from coopdrake.systems.argument_checks import (
    as_float_array,
    as_points,
    as_square_matrix,
)

#: Relative singular-value threshold below which a direction counts as null.
NULL_SPACE_RTOL = 1e-10


def skew(u) -> np.ndarray:
    """Returns S(u), the 3x3 matrix with S(u) w = u x w (IROS'15 eq. 2).

    ``u`` has shape (3,) or (..., 3); the result has shape (..., 3, 3).
    """
    u = as_float_array(u, "u")
    if u.shape[-1:] != (3,):
        raise ValueError(f"u must have shape (3,) or (..., 3), got {u.shape}")
    S = np.zeros(u.shape + (3,))
    S[..., 0, 1] = -u[..., 2]
    S[..., 0, 2] = u[..., 1]
    S[..., 1, 0] = u[..., 2]
    S[..., 1, 2] = -u[..., 0]
    S[..., 2, 0] = -u[..., 1]
    S[..., 2, 1] = u[..., 0]
    return S


def cross(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """u x w of two 3-vectors (no checks: for Calc methods; np.cross costs
    about 15 µs a call on 3-vectors, this about 0.5 µs)."""
    (u0, u1, u2), (w0, w1, w2) = u.tolist(), w.tolist()
    return np.array((u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0))


def grasp_matrix(p_OGs_O) -> np.ndarray:
    """Returns the grasp matrix G, shape (6, 6N), of N rigid grasps (eq. 2).

    G maps the stacked arm wrenches h = (f_1, t_1, ..., f_N, t_N) applied at
    the grasp points to the object wrench at O: h_o = G h (eq. 1), all
    expressed in O.

    Args:
        p_OGs_O: grasp points r_i from O, expressed in O, shape (N, 3), m.
    """
    p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
    count = p_OGs_O.shape[0]
    G = np.zeros((6, 6 * count))
    blocks = G.reshape(6, count, 6)
    blocks[:3, :, :3] = np.eye(3)[:, None, :]
    blocks[3:, :, 3:] = np.eye(3)[:, None, :]
    blocks[3:, :, :3] = skew(p_OGs_O).transpose(1, 0, 2)
    return G


def point_contact_grasp_matrix(p_OCs_O, R_WO=None) -> np.ndarray:
    """Returns W, shape (6, 3N), of N point contacts (Chen eq. 1).

    W maps the stacked contact forces f = (f_1, ..., f_N), expressed in W, to
    the resultant (force; torque) at O expressed in W:
    W = [I_3 ... I_3; S(R_WO r_1) ... S(R_WO r_N)].

    Args:
        p_OCs_O: contact points r_i from O, expressed in O, shape (N, 3), m.
        R_WO: rotation of O in W (3x3); None means W and O are aligned.
    """
    p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
    if R_WO is not None:
        R_WO = as_square_matrix(R_WO, 3, "R_WO")
        if not np.allclose(R_WO.T @ R_WO, np.eye(3), atol=1e-9):
            raise ValueError("R_WO must be a rotation matrix (R^T R = I)")
        p_OCs_O = p_OCs_O @ R_WO.T
    count = p_OCs_O.shape[0]
    W = np.zeros((6, 3 * count))
    blocks = W.reshape(6, count, 3)
    blocks[:3] = np.eye(3)[:, None, :]
    blocks[3:] = skew(p_OCs_O).transpose(1, 0, 2)
    return W


def grasp_null_space(G) -> np.ndarray:
    """Returns an orthonormal basis of ker G as columns, shape (n, n - rank G).

    Works for G (6, 6N) and W (6, 3N) alike; the basis comes from the SVD, so
    directions whose singular value is below ``NULL_SPACE_RTOL`` times the
    largest count as null.
    """
    G = as_float_array(G, "G")
    if G.ndim != 2:
        raise ValueError(f"G must be a matrix, got shape {G.shape}")
    _, singular_values, Vt = np.linalg.svd(G)
    rank = int((singular_values > NULL_SPACE_RTOL * singular_values[0]).sum())
    return Vt[rank:].T.copy()
