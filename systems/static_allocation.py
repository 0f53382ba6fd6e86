"""Static load allocation of an object wrench to N rigid grasps (pure numpy).

Implements Sec. III of Zambelli Bais et al., "Dynamic load distribution in
cooperative manipulation tasks" (IROS 2015), and its LeafSystem
``StaticAllocator`` (the ``!WeightedInverse`` strategy), with the corrections of
errata items 1, 2, 3 and 3b (``docs/errata.md``): the weighted generalized inverse of
the grasp matrix (eq. 6), its split into a nominal part and a compensation
part with separate weights (eqs. 10-13), and the weights that put the
virtual center of mass on the real one (Proposition 1).

Notation:
    O        object frame, origin at the object's center of mass.
    G_i      grasp frame i; r_i = p_OGi_O, stacked as p_OGs_O, shape (N, 3), m.
    F_O      desired object wrench h_o = (f_o; t_o) at O, expressed in O, N, N·m.
    h        arm wrenches (f_1, t_1, ..., f_N, t_N), each applied by arm i to
             the object at G_i, expressed in O, shape (6N,), N and N·m.
    beta     load shares, each in (0, 1), sum 1 (eq. 4).
    lam      compensation weights lambda, each in [0, 1], sum 1 (eq. 13).
    Delta    p_OO*_O, the virtual center of mass O* from O (eq. 7), m.

Closed forms only: the largest matrix inverted is 3x3, the cost is linear in
N, and no SVD or least squares of the 6x6N grasp matrix is ever formed.
"""

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem
from scipy.optimize import linprog

from coopdrake.systems.argument_checks import (
    as_compensation_weights,
    as_float_array,
    as_load_shares,
    as_points,
    as_vector,
    as_wrenches,
)
from coopdrake.systems.grasp import skew

#: Smallest share Proposition 1 accepts as strictly positive.
ZERO_OFFSET_MIN_SHARE = 1e-9
#: Residual |R beta| (m, per m of grasp distance) below which Delta = 0 holds.
ZERO_OFFSET_TOLERANCE = 1e-9


def _inverse_spd_3x3(A: list) -> list:
    """Inverse of a symmetric positive definite 3x3 matrix, as nested lists.

    By its adjugate in Python floats: several times cheaper than
    np.linalg.inv for a 3x3, and I + T is always well conditioned (its
    eigenvalues are >= 1).
    """
    (a, b, c), (_, d, e), (_, _, f) = A
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    s = 1.0 / (a * c00 + b * c01 + c * c02)
    return [
        [c00 * s, c01 * s, c02 * s],
        [c01 * s, c11 * s, c12 * s],
        [c02 * s, c12 * s, c22 * s],
    ]


class _Moments:
    """Virtual center of mass and coupling matrix of one weight vector w.

    Delta = sum_i w_i r_i (eq. 7) and K = (I + T)^-1 with
    T = I^t - S(Delta)^T S(Delta) (below eq. 6). T is the weighted inertia
    tensor of the grasp points about Delta: with
    M = sum_i w_i (r_i - Delta)(r_i - Delta)^T = sum_i w_i r_i r_i^T - Delta Delta^T,
    T = tr(M) I - M, so I + T is positive definite.

    ``weighted_points`` (N, 4) holds the rows w_i (r_i, 1): one product of it
    with the homogeneous points gives every moment at once, and one product
    with a 4x36 matrix gives the blocks of the allocation (see
    ``_weighted_blocks``). Delta and K are Python lists: the 3x3 algebra is
    cheapest in floats.
    """

    __slots__ = ("Delta", "K", "weighted_points", "spread")

    def __init__(self, points_homogeneous: np.ndarray, weights: np.ndarray):
        self.weighted_points = points_homogeneous * weights[:, None]
        (
            (s00, s01, s02, dx),
            (_, s11, s12, dy),
            (_, _, s22, dz),
            _,
        ) = (points_homogeneous.T @ self.weighted_points).tolist()
        m00, m11, m22 = s00 - dx * dx, s11 - dy * dy, s22 - dz * dz
        m01, m02, m12 = s01 - dx * dy, s02 - dx * dz, s12 - dy * dz
        trace = m00 + m11 + m22
        self.Delta = [dx, dy, dz]
        # tr(M): weighted mean squared distance of the grasps from Delta, m^2.
        self.spread = trace
        self.K = _inverse_spd_3x3(
            [
                [1.0 + trace - m00, -m01, -m02],
                [-m01, 1.0 + trace - m11, -m12],
                [-m02, -m12, 1.0 + trace - m22],
            ]
        )


def _homogeneous(p_OGs_O: np.ndarray) -> np.ndarray:
    """The (N, 4) rows (r_i, 1)."""
    points = np.ones((p_OGs_O.shape[0], 4))
    points[:, :3] = p_OGs_O
    return points


def _moments_of(p_OGs_O, beta):
    """Checks grasp points and load shares; returns them with their moments.

    Returns (p_OGs_O, beta, homogeneous points, moments of beta). The cheap
    derived check (finite, non-zero spread) runs on every call; the exact,
    element-wise checks only when it fails, to name the bad input.
    """
    p_OGs_O = as_float_array(p_OGs_O, "p_OGs_O")
    if (
        p_OGs_O.ndim != 2
        or p_OGs_O.shape[1] != 3
        or p_OGs_O.shape[0] < 2
        or not math.isfinite(p_OGs_O.sum())
    ):
        as_points(p_OGs_O, "p_OGs_O")
    beta = as_load_shares(beta, p_OGs_O.shape[0], "beta")
    points = _homogeneous(p_OGs_O)
    moments = _Moments(points, beta)
    # All points within tolerance t of each other implies spread <= 3 t^2.
    if not moments.spread > 3e-18:
        as_points(p_OGs_O, "p_OGs_O")
    return p_OGs_O, beta, points, moments


def virtual_center_of_mass(p_OGs_O, beta) -> np.ndarray:
    """Returns Delta = sum_i beta_i r_i (eq. 7): p_OO*_O, shape (3,), m."""
    return np.array(_moments_of(p_OGs_O, beta)[3].Delta)


def weighted_generalized_inverse(p_OGs_O, beta) -> np.ndarray:
    """Returns G^+(beta), shape (6N, 6), the optimum of problem (5) (eq. 6).

    h = G^+(beta) h_o minimizes h^T W h, W = blockdiag(I_6 / beta_i), subject
    to G h = h_o. Block row i is
    beta_i [I - S_bar_i K S(Delta), S_bar_i K; -K S(Delta), K] with
    S_bar_i = S(Delta) - S(r_i) and K = K_Delta = (I + T)^-1 (eq. 6).

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.
        beta: load shares, shape (N,), each in (0, 1), sum 1.
    """
    p_OGs_O, beta, points, moments = _moments_of(p_OGs_O, beta)
    K = np.array(moments.K)
    S_Delta = skew(moments.Delta)
    S_bar = S_Delta - skew(p_OGs_O)
    blocks = np.empty((p_OGs_O.shape[0], 6, 6))
    blocks[:, :3, :3] = np.eye(3) - S_bar @ K @ S_Delta
    blocks[:, :3, 3:] = S_bar @ K
    blocks[:, 3:, :3] = -K @ S_Delta
    blocks[:, 3:, 3:] = K
    return (beta[:, None, None] * blocks).reshape(-1, 6)


def nominal_inverse(p_OGs_O, beta) -> np.ndarray:
    """Returns G_0^+(beta), shape (6N, 6), the nominal part of eq. (12).

    Block row i is beta_i [I, -S(r_i) K_Delta; 0, K_Delta] (eq. 10) with the
    general K_Delta = (I + T)^-1 defined under eq. (6), not the
    (I + I^t)^-1 printed under eq. (10), which holds only for Delta = 0
    (errata item 2).
    """
    p_OGs_O, beta, points, moments = _moments_of(p_OGs_O, beta)
    K = np.array(moments.K)
    blocks = np.zeros((p_OGs_O.shape[0], 6, 6))
    blocks[:, :3, :3] = np.eye(3)
    blocks[:, :3, 3:] = -skew(p_OGs_O) @ K
    blocks[:, 3:, 3:] = K
    return (beta[:, None, None] * blocks).reshape(-1, 6)


def _compensation_operator(moments: _Moments) -> np.ndarray:
    """The 6x6 matrix H with h_Delta = H h_o (eq. 11)."""
    S_Delta = skew(moments.Delta)
    H = np.zeros((6, 6))
    H[:3, 3:] = S_Delta @ np.array(moments.K)
    H[3:, :3] = S_Delta
    return H


def compensation_wrench(F_O, p_OGs_O, beta) -> np.ndarray:
    """Returns h_Delta = (S(Delta) K_Delta t_o; S(Delta) f_o), shape (6,) (eq. 11).

    t_Delta = Delta x f_o (N·m) is the torque about O that the offset of the
    virtual center of mass adds (eq. 8); f_Delta is in N.
    """
    F_O = as_vector(F_O, 6, "F_O")
    moments = _moments_of(p_OGs_O, beta)[3]
    return _compensation_operator(moments) @ F_O


def compensation_matrix(p_OGs_O, beta, lam) -> np.ndarray:
    """Returns C(lambda), shape (6N, 6), of eq. (13) with the corrected sign.

    Block row i is [beta_i I, -lam_i S_bar_lam_i K_lam; 0, -lam_i K_lam]: the
    torque rows carry a minus sign missing from the printed eq. (13) (errata
    item 2). S_bar_lam_i = S(Delta_lam) - S(r_i) and K_lam = (I + T_lam)^-1
    are S_bar and K_Delta with beta replaced by lam.
    """
    p_OGs_O, beta, points, _ = _moments_of(p_OGs_O, beta)
    lam = as_compensation_weights(lam, p_OGs_O.shape[0], "lam")
    moments_lam = _Moments(points, lam)
    K_lam = np.array(moments_lam.K)
    S_bar_lam = skew(moments_lam.Delta) - skew(p_OGs_O)
    blocks = np.zeros((p_OGs_O.shape[0], 6, 6))
    blocks[:, :3, :3] = beta[:, None, None] * np.eye(3)
    blocks[:, :3, 3:] = -lam[:, None, None] * (S_bar_lam @ K_lam)
    blocks[:, 3:, 3:] = -lam[:, None, None] * K_lam
    return blocks.reshape(-1, 6)


#: S(e_x), S(e_y), S(e_z): S(r) X = sum_k r_k S(e_k) X.
_UNIT_SKEWS = skew(np.eye(3))
_I3 = np.eye(3)


def _skew_of(u: list) -> np.ndarray:
    """S(u) of a checked 3-list; skew() without its input checks."""
    x, y, z = u
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


#: Allocation maps kept for repeated parameters (a control loop's case).
ALLOCATION_CACHE_SIZE = 64
_allocation_cache: dict = {}


def _weighted_blocks(moments_beta: _Moments, moments_lam: _Moments) -> np.ndarray:
    """The (N, 6, 6) blocks A_i of eq. (12), linear in the weighted points.

    With beta-weighted rows u_i = beta_i (r_i, 1) and lam-weighted rows
    v_i = lam_i (r_i, 1), block i of G_0^+ + C H_Delta is
    sum_k u_ik N_k + u_i3 N_c - (sum_k v_ik M_k + v_i3 M_c), where
    N_c = [I, S(Delta) K; 0, K], N_k = [0, -S(e_k) K; 0, 0],
    M_c = [S(Delta_lam) K_lam S(Delta), 0; K_lam S(Delta), 0] and
    M_k = [-S(e_k) K_lam S(Delta), 0; 0, 0]: two (N, 4) x (4, 36) products.
    """
    K = np.array(moments_beta.K)
    S_Delta = _skew_of(moments_beta.Delta)
    K_lam_S_Delta = np.array(moments_lam.K) @ S_Delta
    nominal = np.zeros((4, 6, 6))
    nominal[:3, :3, 3:] = -(_UNIT_SKEWS @ K)
    nominal[3, :3, :3] = _I3
    nominal[3, :3, 3:] = S_Delta @ K
    nominal[3, 3:, 3:] = K
    compensation = np.zeros((4, 6, 6))
    compensation[:3, :3, :3] = -(_UNIT_SKEWS @ K_lam_S_Delta)
    compensation[3, :3, :3] = _skew_of(moments_lam.Delta) @ K_lam_S_Delta
    compensation[3, 3:, :3] = K_lam_S_Delta
    if moments_lam is moments_beta:
        blocks = moments_beta.weighted_points @ (nominal - compensation).reshape(4, 36)
    else:
        blocks = moments_beta.weighted_points @ nominal.reshape(
            4, 36
        ) - moments_lam.weighted_points @ compensation.reshape(4, 36)
    return blocks.reshape(-1, 6, 6)


def allocation_matrix(p_OGs_O, beta, lam=None) -> np.ndarray:
    """Returns A, shape (6N, 6), the map of eq. (12): h = A F_O.

    A = G_0^+(beta) + C(lam) H_Delta with the corrections of errata item 2
    (H_Delta: F_O -> h_Delta of eq. 11), built in closed form from the
    weighted grasp points (see ``_weighted_blocks``): linear in N, a 3x3
    inverse at most. A is a right inverse of the grasp matrix (G A = I_6);
    with lam = None (lam = beta) it equals G^+(beta) of eq. (6).

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.
        beta: load shares, shape (N,), each in (0, 1), sum 1 (eq. 4).
        lam: compensation weights, shape (N,), each in [0, 1], sum 1; None
            means lam = beta, i.e. the optimum of problem (5).
    """
    p_OGs_O, beta, points, moments = _moments_of(p_OGs_O, beta)
    moments_lam = moments
    if lam is not None:
        lam = as_compensation_weights(lam, p_OGs_O.shape[0], "lam")
        moments_lam = _Moments(points, lam)
    return _weighted_blocks(moments, moments_lam).reshape(-1, 6)


def _cached_allocation_matrix(p_OGs_O, beta, lam) -> np.ndarray:
    """allocation_matrix, remembered for the last ALLOCATION_CACHE_SIZE
    parameter sets (keyed by their exact bytes; read-only)."""
    p_OGs_O = as_float_array(p_OGs_O, "p_OGs_O")
    beta = as_float_array(beta, "beta")
    lam = None if lam is None else as_float_array(lam, "lam")
    key = (
        p_OGs_O.shape,
        p_OGs_O.tobytes(),
        beta.tobytes(),
        None if lam is None else lam.tobytes(),
    )
    A = _allocation_cache.get(key)
    if A is None:
        A = allocation_matrix(p_OGs_O, beta, lam)
        A.setflags(write=False)
        if len(_allocation_cache) >= ALLOCATION_CACHE_SIZE:
            _allocation_cache.pop(next(iter(_allocation_cache)))
        _allocation_cache[key] = A
    return A


def allocate_wrench(F_O, p_OGs_O, beta, lam=None) -> np.ndarray:
    """Allocates the object wrench F_O to N rigid grasps (eq. 12, corrected).

    h = A F_O with A = ``allocation_matrix(p_OGs_O, beta, lam)``, i.e.
    h = G_0^+(beta) F_O + C(lam) h_Delta with the corrections of errata
    item 2: G h = F_O (eq. 1) for every valid lam, and h is the optimum of
    problem (5), eq. (6), when lam = beta. A depends only on the grasp
    parameters and is remembered for repeated ones, so a loop over wrenches
    with fixed grasps costs one matrix product per call.

    Args:
        F_O: desired object wrench (f_o; t_o) at O, expressed in O, shape (6,)
            or a batch (T, 6); N and N·m.
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.
        beta: load shares, shape (N,), each in (0, 1), sum 1 (eq. 4).
        lam: compensation weights, shape (N,), each in [0, 1], sum 1; None
            means lam = beta.

    Returns:
        The arm wrenches (f_1, t_1, ..., f_N, t_N) each arm applies to the
        object at its grasp point, expressed in O: shape (6N,), or (T, 6N)
        for a batch.
    """
    F_O = as_float_array(F_O, "F_O")
    if F_O.ndim != 1 or F_O.shape != (6,) or not math.isfinite(F_O.sum()):
        F_O = as_wrenches(F_O, "F_O")
    A = _cached_allocation_matrix(p_OGs_O, beta, lam)
    return A @ F_O if F_O.ndim == 1 else F_O @ A.T


def zero_offset_weights(p_OGs_O) -> np.ndarray:
    """Returns load shares beta > 0, sum 1, with Delta = 0 (Proposition 1).

    Delta = R beta = 0 with beta > 0 and sum 1 (eq. 9) has a solution exactly
    when O lies in the relative interior of the convex hull of the grasp
    points (errata item 3b). When the solution is not unique (four or more
    points around O, or collinear points), the rule is: the analytic center
    of the solution polytope, the beta maximizing sum_i ln beta_i. It is
    unique and strictly positive, and it is the uniform split whenever
    uniform shares already give Delta = 0.

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.

    Raises:
        ValueError: when no strictly positive solution exists, saying why.
    """
    p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
    count = p_OGs_O.shape[0]
    A_eq = np.vstack((p_OGs_O.T, np.ones(count)))
    # Largest smallest share t: maximize t s.t. R beta = 0, sum = 1, beta >= t.
    result = linprog(
        c=np.r_[np.zeros(count), -1.0],
        A_ub=np.hstack((-np.eye(count), np.ones((count, 1)))),
        b_ub=np.zeros(count),
        A_eq=np.hstack((A_eq, np.zeros((4, 1)))),
        b_eq=np.r_[0.0, 0.0, 0.0, 1.0],
        bounds=[(0.0, 1.0)] * count + [(None, None)],
        method="highs",
    )
    if result.status != 0 or -result.fun < ZERO_OFFSET_MIN_SHARE:
        raise ValueError(
            "p_OGs_O: no load shares beta > 0 with sum 1 give Delta = 0: the"
            " object's center of mass O is not in the relative interior of the"
            f" convex hull of the {count} grasp points (Proposition 1, errata item 3b)"
        )
    beta = _analytic_center(A_eq, result.x[:count])
    residual = np.abs(p_OGs_O.T @ beta).max()
    if residual > ZERO_OFFSET_TOLERANCE * max(1.0, np.abs(p_OGs_O).max()):
        raise ValueError(
            f"p_OGs_O: Delta = 0 is met only to {residual:.3g} m; the grasp"
            " points are too ill-conditioned for Proposition 1"
        )
    return beta


def _analytic_center(A_eq: np.ndarray, beta_feasible: np.ndarray) -> np.ndarray:
    """Maximizes sum ln beta over {A_eq beta = A_eq beta_feasible} by Newton.

    The start is strictly positive; steps stay in the null space of A_eq and
    inside the positive orthant, so every iterate is feasible.
    """
    _, singular_values, Vt = np.linalg.svd(A_eq)
    rank = int((singular_values > 1e-12 * singular_values[0]).sum())
    Z = Vt[rank:].T
    beta = beta_feasible.copy()
    for _ in range(100 if Z.shape[1] else 0):
        gradient = Z.T @ (1.0 / beta)
        direction = np.linalg.solve((Z.T * beta**-2) @ Z, gradient)
        decrement = gradient @ direction
        if decrement < 1e-24:
            break
        step = Z @ direction
        # The longest step that keeps every share positive, then backtrack.
        shrinking = step < 0.0
        scale = min(1.0, 0.99 * np.min(-beta[shrinking] / step[shrinking]))
        objective = np.log(beta).sum()
        while (
            np.log(beta + scale * step).sum() < objective + 0.25 * scale * decrement
            and scale > 1e-12
        ):
            scale *= 0.5
        beta = beta + scale * step
    return beta


class StaticAllocator(LeafSystem):
    """The static allocation of eq. (12) as a strategy: h = A F_O.

    .. pydrake_system::

        name: StaticAllocator
        input_ports:
        - object_wrench
        output_ports:
        - grasp_wrenches
        - reference_wrenches

    - ``object_wrench`` (6): F_O = (f_o; t_o) at O, expressed in O, N and N·m.
    - ``grasp_wrenches`` (6N): h = A F_O, (f_i; t_i) each arm applies at its
      grasp G_i, in O, with A = ``allocation_matrix(p_OGs_O, beta, lam)``
      computed once here, so G h = F_O holds exactly (eq. 1) and a step
      costs one matrix-vector product.
    - ``reference_wrenches`` (6N): the same h (this strategy is the
      weighted inverse the others start from), logged as
      ``static_arm_wrenches``.

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.
        beta: load shares, shape (N,), each in (0, 1), sum 1 (eq. 4).
        lam: compensation weights, shape (N,), each in [0, 1], sum 1; None
            means lam = beta (the optimum of problem (5), eq. 6).
    """

    def __init__(self, p_OGs_O, beta, lam=None):
        super().__init__()
        self._allocation = allocation_matrix(p_OGs_O, beta, lam)
        self.p_OGs_O = np.array(p_OGs_O, dtype=float)
        self.num_grasps = self.p_OGs_O.shape[0]
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        self._grasp_wrenches = self.DeclareVectorOutputPort(
            "grasp_wrenches",
            6 * self.num_grasps,
            self._calc_grasp_wrenches,
            prerequisites_of_calc={self._object_wrench.ticket()},
        )
        self._reference_wrenches = self.DeclareVectorOutputPort(
            "reference_wrenches",
            6 * self.num_grasps,
            lambda context, output: output.set_value(
                self._grasp_wrenches.Eval(context)
            ),
            prerequisites_of_calc={self._grasp_wrenches.cache_entry().ticket()},
        )

    @property
    def allocation(self) -> np.ndarray:
        """The (6N, 6) matrix A of eq. (12); a copy."""
        return self._allocation.copy()

    def get_input_port_object_wrench(self):
        return self._object_wrench

    def get_output_port_grasp_wrenches(self):
        return self._grasp_wrenches

    def get_output_port_reference_wrenches(self):
        return self._reference_wrenches

    def _calc_grasp_wrenches(self, context, output: BasicVector):
        output.set_value(self._allocation @ self._object_wrench.Eval(context))
