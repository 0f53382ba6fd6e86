"""LimitQPAllocator: the weighted inverse, moved in ker G to respect the
wrench limits and their rates (eqs. 14-15), by a QP solved every step.

    h = h_ref + Z y,  Z an orthonormal basis of ker G (so G h = h_o holds to
    round-off whatever y is), h_ref the weighted inverse's (eqs. 6, 10-13),
    y = argmin |Z y|^2 = |y|^2 subject to
        |h_k| <= hbar_k                      (magnitude, eq. 14)
        |h_k - h_prev,k| <= max_rate_k dt    (rate, eq. 15; when given).

When no h with G h = h_o meets both, the rate stays a hard limit and the
magnitude becomes a soft one: y, s = argmin |s|^2 + DELTA |y|^2 subject to
the rate and -hbar - s <= h <= hbar + s, s >= 0 (the least excess over the
limits), and the ``infeasible`` output is 1.

Notation: O object frame; wrenches (force; torque) in N and N·m, in O,
stacked (f_1, t_1, ..., f_N, t_N); rates N/s and N·m/s; dt the period, s.
"""

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions
from pydrake.systems.framework import LeafSystem

from coopdrake.systems.dynamic_allocator import check_limits
from coopdrake.systems.grasp import grasp_matrix, grasp_null_space
from coopdrake.systems.static_allocation import allocation_matrix

#: Clarabel's tolerances: the limits hold to about 1e-9 relative (its
#: defaults, 1e-8, would leave 1e-6 only just).
TOLERANCES = {
    "tol_gap_abs": 1e-12,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-12,
    "tol_ktratio": 1e-10,
}
#: Weight of |y|^2 in the soft program: it only makes the answer unique.
DELTA = 1e-9


class LimitQPProgram:
    """The two programs (hard, soft) for fixed grasps, built once; ``solve``
    re-bounds them for each step's h_ref, hbar and h_prev."""

    def __init__(self, p_OGs_O, max_rate=None, period: float = 1e-3):
        self._Z = grasp_null_space(grasp_matrix(p_OGs_O))
        size, free = self._Z.shape
        self._rate = None if max_rate is None else np.asarray(max_rate) * period
        self._solver = ClarabelSolver()
        self._options = SolverOptions()
        for name, value in TOLERANCES.items():
            self._options.SetOption(self._solver.solver_id(), name, value)
        self._hard = MathematicalProgram()
        self._y = self._hard.NewContinuousVariables(free, "y")
        self._hard.AddQuadraticCost(2.0 * np.eye(free), np.zeros(free), self._y, True)
        infinite = np.full(size, np.inf)
        self._hard_box = self._hard.AddLinearConstraint(
            self._Z, -infinite, infinite, self._y
        ).evaluator()
        self._soft = MathematicalProgram()
        self._ys = self._soft.NewContinuousVariables(free, "y")
        self._s = self._soft.NewContinuousVariables(size, "s")
        self._soft.AddQuadraticCost(
            2.0 * np.eye(free) * DELTA, np.zeros(free), self._ys, True
        )
        self._soft.AddQuadraticCost(2.0 * np.eye(size), np.zeros(size), self._s, True)
        self._soft.AddBoundingBoxConstraint(0.0, np.inf, self._s)
        self._soft_rate = self._soft.AddLinearConstraint(
            self._Z, -infinite, infinite, self._ys
        ).evaluator()
        eye = np.eye(size)
        # Z y - s <= hbar - h_ref and Z y + s >= -hbar - h_ref.
        self._soft_upper = self._soft.AddLinearConstraint(
            np.hstack((self._Z, -eye)), -infinite, infinite, [*self._ys, *self._s]
        ).evaluator()
        self._soft_lower = self._soft.AddLinearConstraint(
            np.hstack((self._Z, eye)), -infinite, infinite, [*self._ys, *self._s]
        ).evaluator()

    def solve(self, h_ref, hbar, h_prev) -> tuple[np.ndarray, bool]:
        """(h, infeasible): the allocation of the module docstring."""
        lower, upper = -hbar, hbar.copy()
        rate_lower, rate_upper = -np.inf, np.inf
        if self._rate is not None:
            rate_lower, rate_upper = h_prev - self._rate, h_prev + self._rate
        lower, upper = np.maximum(lower, rate_lower), np.minimum(upper, rate_upper)
        if np.all(lower <= h_ref) and np.all(h_ref <= upper):
            # y = 0 is feasible, so it is the least |y|: no solve (and none of
            # the solver's round-off).
            return h_ref.copy(), False
        if np.all(lower <= upper):
            self._hard_box.UpdateLowerBound(lower - h_ref)
            self._hard_box.UpdateUpperBound(upper - h_ref)
            result = self._solver.Solve(self._hard, None, self._options)
            if result.is_success():
                return h_ref + self._Z @ result.GetSolution(self._y), False
        infinite = np.full(h_ref.shape, np.inf)
        self._soft_rate.UpdateLowerBound(
            np.broadcast_to(rate_lower - h_ref, h_ref.shape)
        )
        self._soft_rate.UpdateUpperBound(
            np.broadcast_to(rate_upper - h_ref, h_ref.shape)
        )
        self._soft_upper.UpdateLowerBound(-infinite)
        self._soft_upper.UpdateUpperBound(hbar - h_ref)
        self._soft_lower.UpdateLowerBound(-hbar - h_ref)
        self._soft_lower.UpdateUpperBound(infinite)
        result = self._solver.Solve(self._soft, None, self._options)
        if not result.is_success():  # the tight tolerances, out of reach?
            result = self._solver.Solve(self._soft)
        if not result.is_success():
            raise RuntimeError(
                f"LimitQP: the soft program failed too ({result.get_solution_result()})"
            )
        return h_ref + self._Z @ result.GetSolution(self._ys), True


def check_max_rate(max_rate, count: int) -> np.ndarray | None:
    """max_rate as (6N,), from 6 values (every arm alike) or 6N; None when
    empty.

    Raises:
        ValueError: for a wrong length, or a value not finite and > 0.
    """
    if max_rate is None or len(max_rate) == 0:
        return None
    rate = np.asarray(max_rate, dtype=float)
    if rate.shape == (6,):
        rate = np.tile(rate, count)
    if rate.shape != (6 * count,):
        raise ValueError(
            f"max_rate must have 6 entries (every arm) or {6 * count}, got {rate.size}"
        )
    if not (np.isfinite(rate).all() and rate.min() > 0.0):
        raise ValueError(
            f"max_rate must be finite and > 0 (N/s, N·m/s), got {rate.tolist()}"
        )
    return rate


class LimitQPAllocator(LeafSystem):
    """The QP allocation of the module docstring, every ``period`` s.

    .. pydrake_system::

        name: LimitQPAllocator
        input_ports:
        - object_wrench
        - wrench_limits
        output_ports:
        - grasp_wrenches
        - reference_wrenches
        - infeasible

    - ``object_wrench`` (6): h_o at O, in O; ``wrench_limits`` (6N): hbar.
    - ``grasp_wrenches`` (6N): h, the discrete state (h_prev of the next
      step), starting at h_ref; ``reference_wrenches`` (6N): h_ref;
      ``infeasible`` (1): 1 while the limits could not all be met.

    Args:
        p_OGs_O, beta, lam: the weighted inverse's grasps and weights.
        max_rate: (6N,) N/s and N·m/s, or None (no rate limit).
        period: the update period dt, s.
    """

    def __init__(self, p_OGs_O, beta, lam=None, max_rate=None, period: float = 1e-3):
        super().__init__()
        self._A = allocation_matrix(p_OGs_O, beta, lam)
        size = self._A.shape[0]
        self._program = LimitQPProgram(p_OGs_O, max_rate, period)
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        self._wrench_limits = self.DeclareVectorInputPort("wrench_limits", size)
        # State: (h; infeasible flag).
        self._state = self.DeclareDiscreteState(size + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self._grasp_wrenches = self.DeclareVectorOutputPort(
            "grasp_wrenches",
            size,
            lambda context, output: output.set_value(
                context.get_discrete_state(self._state).value()[:-1]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self._reference = self.DeclareVectorOutputPort(
            "reference_wrenches",
            size,
            lambda context, output: output.set_value(
                self._A @ self._object_wrench.Eval(context)
            ),
            prerequisites_of_calc={self._object_wrench.ticket()},
        )
        self._infeasible = self.DeclareVectorOutputPort(
            "infeasible",
            1,
            lambda context, output: output.set_value(
                context.get_discrete_state(self._state).value()[-1:]
            ),
            prerequisites_of_calc={self.xd_ticket()},
        )

    def get_input_port_object_wrench(self):
        return self._object_wrench

    def get_input_port_wrench_limits(self):
        return self._wrench_limits

    def get_output_port_grasp_wrenches(self):
        return self._grasp_wrenches

    def get_output_port_reference_wrenches(self):
        return self._reference

    def get_output_port_infeasible(self):
        return self._infeasible

    def _initialize(self, context, state):
        h_ref = self._A @ self._object_wrench.Eval(context)
        state.get_mutable_vector(self._state).SetFromVector(np.r_[h_ref, 0.0])

    def _update(self, context, state):
        h_ref = self._A @ self._object_wrench.Eval(context)
        hbar = check_limits(self._wrench_limits.Eval(context), h_ref.size)
        h_prev = context.get_discrete_state(self._state).value()[:-1]
        h, infeasible = self._program.solve(h_ref, hbar, h_prev)
        state.get_mutable_vector(self._state).SetFromVector(np.r_[h, float(infeasible)])
