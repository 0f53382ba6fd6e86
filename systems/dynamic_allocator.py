"""DynamicAllocator: load allocation in the null space of the grasp matrix.

The pure numpy functions implement Sec. IV-B of Zambelli Bais et al. (IROS
2015) with errata items 5 and 5b: the allocated wrench h_tilde = h + G_perp w
(eq. 16), the saturation (19), the weight U (18), the cost V (17), the flow
of w (20a), and the Lyapunov function phi of that flow (errata item 5b; V itself
is not one).

Notation:
    h        static arm wrenches (f_1, t_1, ..., f_N, t_N) at the grasp points,
             expressed in O, shape (6N,), N and N·m.
    h_tilde  dynamically allocated arm wrenches, same frames and units.
    hbar     per-component wrench limits, shape (6N,), N and N·m, >= 0.
    w        allocator state, shape (6N,), N and N·m.
    G_perp   I - G^+ G, the (oblique) projector onto ker G along range G^+,
             with G^+ the right inverse of the static allocation (errata item 5).
    epsilon  margin in (0, 1): U grows toward 1 / (epsilon hbar) at the limit.

Zero limits: a limit of 0 means "this axis cannot carry load". It is raised
to ``MIN_WRENCH_LIMIT`` before any division, so U stays finite; the flow then
drives that axis to (nearly) zero with a rate of about K / (epsilon *
MIN_WRENCH_LIMIT): a stiff flow, for an implicit integrator (see
DynamicAllocator and ``max_stable_euler_step``).
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    ContinuousStateIndex,
    LeafSystem,
    ValueProducer,
)

from coopdrake.systems.argument_checks import as_float_array, as_square_matrix
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.static_allocation import allocation_matrix

#: Floor (N or N·m) for limits, so a zero limit never divides by zero.
MIN_WRENCH_LIMIT = 1e-6


def null_space_projector(p_OGs_O, beta, lam=None) -> np.ndarray:
    """Returns G_perp = I - A G, shape (6N, 6N), used in eq. (16).

    A = allocation_matrix(p_OGs_O, beta, lam) is the static allocation's right
    inverse (errata item 5), so G G_perp = 0 and G_perp has rank 6N - 6.
    """
    return projector_of(allocation_matrix(p_OGs_O, beta, lam), p_OGs_O)


def projector_of(A, p_OGs_O) -> np.ndarray:
    """G_perp = I - A G of a right inverse A (6N, 6) of G(p_OGs_O)."""
    return np.eye(A.shape[0]) - A @ grasp_matrix(p_OGs_O)


def check_epsilon(epsilon) -> float:
    """Returns epsilon as a float, or raises unless 0 < epsilon < 1."""
    number = float(as_float_array(epsilon, "epsilon"))
    if not 0.0 < number < 1.0:
        raise ValueError(f"epsilon must lie in (0, 1), got {number}")
    return number


def check_gain(K, size: int) -> np.ndarray:
    """Returns the allocator gain K as a (size, size) SPD matrix.

    K is a positive scalar (K I) or a symmetric positive definite matrix.
    """
    K = as_float_array(K, "K")
    if K.ndim == 0:
        if not (math.isfinite(K) and K > 0.0):
            raise ValueError(f"K must be > 0 (a scalar gain), got {float(K)}")
        return float(K) * np.eye(size)
    K = as_square_matrix(K, size, "K")
    if not np.allclose(K, K.T, rtol=1e-12, atol=1e-12 * np.abs(K).max()):
        raise ValueError("K must be symmetric")
    smallest = np.linalg.eigvalsh(K)[0]
    if not smallest > 0.0:
        raise ValueError(
            f"K must be positive definite, its smallest eigenvalue is {smallest:.3g}"
        )
    return K


def check_limits(hbar, size: int, name: str = "wrench_limits") -> np.ndarray:
    """Returns limits (size,) floored at MIN_WRENCH_LIMIT; finite and >= 0."""
    hbar = as_float_array(hbar, name)
    if hbar.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {hbar.shape}")
    if not (np.isfinite(hbar).all() and hbar.min() >= 0.0):
        raise ValueError(
            f"{name} must be finite and >= 0 (0: the axis cannot carry load),"
            f" got {hbar.tolist()}"
        )
    return np.maximum(hbar, MIN_WRENCH_LIMIT)


def saturate(h_tilde: np.ndarray, hbar: np.ndarray) -> np.ndarray:
    """sat(h_tilde) of eq. (19): each component clipped to [-hbar_k, hbar_k]."""
    return np.clip(h_tilde, -hbar, hbar)


def allocation_weights(h_tilde, hbar, epsilon: float) -> np.ndarray:
    """The diagonal of U(h_tilde, hbar) of eq. (18), 1/N or 1/(N·m), shape (6N,).

    U_k = 1 / ((1 + epsilon) hbar_k - |sat(h_tilde)_k|), between
    1 / ((1 + epsilon) hbar_k) and 1 / (epsilon hbar_k).
    """
    return 1.0 / ((1.0 + epsilon) * hbar - np.minimum(np.abs(h_tilde), hbar))


def allocation_cost(h_tilde, hbar, epsilon: float) -> float:
    """V = h_tilde^T U h_tilde (eq. 17), in N (N·m for torque axes)."""
    return float(h_tilde**2 @ allocation_weights(h_tilde, hbar, epsilon))


def lyapunov_value(h_tilde, hbar, epsilon: float) -> float:
    """phi(h_tilde), the Lyapunov function of the flow (20) (errata item 5b).

    phi = sum_k integral_0^{h_tilde_k} s / ((1 + eps) hbar_k - |sat(s)|) ds, in
    closed form with a = (1 + eps) hbar, x = |h_tilde_k|, m = min(x, hbar):
    phi_k = -m - a ln(1 - m / a) + (x > hbar) (x^2 - hbar^2) / (2 eps hbar).
    Its gradient is U(h_tilde) h_tilde, so along (20)
    d phi / dt = -(U h)^T G_perp K G_perp^T (U h) <= 0.
    """
    x = np.abs(h_tilde)
    a = (1.0 + epsilon) * hbar
    m = np.minimum(x, hbar)
    beyond = np.maximum(x**2 - hbar**2, 0.0) / (2.0 * epsilon * hbar)
    return float(np.sum(-m - a * np.log1p(-m / a) + beyond))


def lyapunov_hessian(h_tilde, hbar, epsilon: float) -> np.ndarray:
    """Diagonal of the Hessian of phi at h_tilde: d(U_k h_k)/dh_k, shape (6N,).

    (1 + eps) hbar / ((1 + eps) hbar - |h|)^2 inside the limit, 1 / (eps hbar)
    beyond it (phi is C^1, its second derivative jumps at |h| = hbar).
    """
    x = np.abs(h_tilde)
    a = (1.0 + epsilon) * hbar
    inside = a / (a - np.minimum(x, hbar)) ** 2
    return np.where(x < hbar, inside, 1.0 / (epsilon * hbar))


def allocator_flow(w, h, hbar, G_perp, K, epsilon: float) -> np.ndarray:
    """w_dot = -K G_perp^T U(h_tilde) h_tilde with h_tilde = h + G_perp w (eq. 20a).

    Args:
        w: allocator state (6N,). h: static arm wrenches (6N,). hbar: limits
        (6N,), already floored (see check_limits). G_perp: (6N, 6N).
        K: (6N, 6N) SPD gain. epsilon: in (0, 1).
    """
    h_tilde = h + G_perp @ w
    return -K @ (G_perp.T @ (allocation_weights(h_tilde, hbar, epsilon) * h_tilde))


def max_stable_euler_step(K, hbar, epsilon: float, G_perp) -> float:
    """Largest explicit-Euler step (s) for which the linearized flow is stable.

    The flow's Jacobian is -K G_perp^T H G_perp with H <= 1 / (epsilon hbar);
    explicit Euler is stable while dt * rho < 2, rho its spectral radius. This
    returns 2 / rho at the largest H (every axis at its limit), a
    conservative bound.
    """
    size = G_perp.shape[0]
    K = check_gain(K, size)
    hbar = np.maximum(np.asarray(hbar, dtype=float), MIN_WRENCH_LIMIT)
    jacobian = K @ G_perp.T @ np.diag(1.0 / (epsilon * hbar)) @ G_perp
    return 2.0 / np.abs(np.linalg.eigvals(jacobian)).max()


class DynamicAllocator(LeafSystem):
    """The ``!DynamicNullSpace`` strategy: the static allocation h = A F_O
    (eq. 12) moved in ker G away from the wrench limits (eq. 20).

    .. pydrake_system::

        name: DynamicAllocator
        input_ports:
        - object_wrench
        - wrench_limits
        output_ports:
        - grasp_wrenches
        - reference_wrenches
        - allocation_cost
        - lyapunov_value
        - saturation
        - state

    Continuous state w (6N) with w_dot = -K G_perp^T U(h_tilde) h_tilde
    (eq. 20a), w(0) = 0. Ports (wrench stacks are (f_1, t_1, ..., f_N, t_N)
    at the grasp points, expressed in O, N and N·m):

    - ``object_wrench`` (6): F_O = (f_o; t_o) at O, in O.
    - ``wrench_limits`` (6N): hbar >= 0 per component, same order; 0 means
      the axis cannot carry load (floored at MIN_WRENCH_LIMIT). NaN, inf or
      negative limits raise ValueError when evaluated.
    - ``grasp_wrenches`` (6N): h_tilde = h + G_perp w (eqs. 16, 20b); G
      h_tilde = G h = F_O exactly. Depends on the state and ``object_wrench``
      only.
    - ``reference_wrenches`` (6N): h = A F_O, the static allocation (logged
      as ``static_arm_wrenches``).
    - ``allocation_cost`` (1): V of eq. (17).
    - ``lyapunov_value`` (1): phi of errata item 5b, non-increasing along (20).
    - ``saturation`` (6N): |h_tilde_k| / hbar_k, 1 at the limit.
    - ``state`` (6N): w, N and N·m.

    Integration: beside a 1 kHz discrete plant, a fixed-step explicit Euler
    at the plant period (``SimulatorConfig(integration_scheme=
    "explicit_euler", max_step_size=1e-3, use_error_control=False)`` with
    ``ApplySimulatorConfig``, the scenario's default): one derivative
    evaluation per step, stable while the step is below
    ``max_stable_euler_step`` (e.g. K = 100, epsilon = 0.05 and limits >= 2 N
    or N·m at 1 ms). Small or zero limits make the flow stiff (rates up to
    K / (epsilon hbar)): then use the error-controlled ``"implicit_euler"``;
    Drake's default RK3 crawls there.

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.
        beta: load shares (N,), each in (0, 1), sum 1.
        K: positive scalar or (6N, 6N) symmetric positive definite gain.
        epsilon: margin in (0, 1) of eq. (18).
        lam: compensation weights of the static allocation, whose right
            inverse A also builds G_perp = I - A G (errata item 5); None
            means lam = beta.
    """

    def __init__(self, p_OGs_O, beta, K, epsilon, lam=None):
        super().__init__()
        self._A = allocation_matrix(p_OGs_O, beta, lam)
        self._G_perp = projector_of(self._A, p_OGs_O)
        size = self._G_perp.shape[0]
        self._epsilon = check_epsilon(epsilon)
        self._K = check_gain(K, size)
        self._flow = -self._K @ self._G_perp.T
        self.num_grasps = size // 6

        self.DeclareContinuousState(size)
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        self._wrench_limits = self.DeclareVectorInputPort("wrench_limits", size)
        self._declare_outputs(size)

    def _declare_outputs(self, size: int) -> None:
        reads_h = {self._object_wrench.ticket()}
        reads_h_tilde = {self.xc_ticket()} | reads_h
        reads_limits = reads_h_tilde | {self._wrench_limits.ticket()}
        # Checked and floored limits, recomputed only when the input changes.
        self._floored_limits = self.DeclareCacheEntry(
            "floored_wrench_limits",
            ValueProducer(
                allocate=AbstractValue.Make(np.zeros(size)).Clone,
                calc=lambda context, value: value.set_value(
                    check_limits(self._wrench_limits.Eval(context), size)
                ),
            ),
            {self._wrench_limits.ticket()},
        )
        # Output ports are cached: the other outputs and the derivatives read
        # h and h_tilde through these.
        self._reference_wrenches = self.DeclareVectorOutputPort(
            "reference_wrenches",
            size,
            lambda context, output: output.set_value(
                self._A @ self._object_wrench.Eval(context)
            ),
            prerequisites_of_calc=reads_h,
        )
        self._grasp_wrenches = self.DeclareVectorOutputPort(
            "grasp_wrenches",
            size,
            self._calc_grasp_wrenches,
            prerequisites_of_calc=reads_h_tilde,
        )
        self._allocation_cost = self.DeclareVectorOutputPort(
            "allocation_cost",
            1,
            self._calc_allocation_cost,
            prerequisites_of_calc=reads_limits,
        )
        self._lyapunov_value = self.DeclareVectorOutputPort(
            "lyapunov_value",
            1,
            self._calc_lyapunov_value,
            prerequisites_of_calc=reads_limits,
        )
        self._saturation = self.DeclareVectorOutputPort(
            "saturation",
            size,
            self._calc_saturation,
            prerequisites_of_calc=reads_limits,
        )
        self._state = self.DeclareStateOutputPort("state", ContinuousStateIndex(0))

    @property
    def G_perp(self) -> np.ndarray:
        """The (6N, 6N) projector G_perp of eq. (16); a copy."""
        return self._G_perp.copy()

    @property
    def K(self) -> np.ndarray:
        """The (6N, 6N) gain K of eq. (20a); a copy."""
        return self._K.copy()

    @property
    def epsilon(self) -> float:
        return self._epsilon

    def get_input_port_object_wrench(self):
        return self._object_wrench

    def get_input_port_wrench_limits(self):
        return self._wrench_limits

    def get_output_port_grasp_wrenches(self):
        return self._grasp_wrenches

    def get_output_port_reference_wrenches(self):
        return self._reference_wrenches

    def get_output_port_allocation_cost(self):
        return self._allocation_cost

    def get_output_port_lyapunov_value(self):
        return self._lyapunov_value

    def get_output_port_saturation(self):
        return self._saturation

    def get_output_port_state(self):
        return self._state

    def _h_tilde_and_limits(self, context):
        return self._grasp_wrenches.Eval(context), self._floored_limits.Eval(context)

    def _calc_grasp_wrenches(self, context, output: BasicVector):
        w = context.get_continuous_state_vector().CopyToVector()
        output.set_value(self._reference_wrenches.Eval(context) + self._G_perp @ w)

    def _calc_allocation_cost(self, context, output: BasicVector):
        h_tilde, hbar = self._h_tilde_and_limits(context)
        output.SetAtIndex(0, allocation_cost(h_tilde, hbar, self._epsilon))

    def _calc_lyapunov_value(self, context, output: BasicVector):
        h_tilde, hbar = self._h_tilde_and_limits(context)
        output.SetAtIndex(0, lyapunov_value(h_tilde, hbar, self._epsilon))

    def _calc_saturation(self, context, output: BasicVector):
        h_tilde, hbar = self._h_tilde_and_limits(context)
        output.set_value(np.abs(h_tilde) / hbar)

    def DoCalcTimeDerivatives(self, context, derivatives):
        h_tilde, hbar = self._h_tilde_and_limits(context)
        U_h = allocation_weights(h_tilde, hbar, self._epsilon) * h_tilde
        derivatives.get_mutable_vector().set_value(self._flow @ U_h)
