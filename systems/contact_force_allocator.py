"""ContactForceAllocator: point-contact forces for a desired object wrench.

Notation: O object frame at the center of mass (also the frame the forces
are expressed in); contact points p_OCs_O (N, 3) in m; inner unit normals
(N, 3); forces in N; wrenches (force; torque) about O in N and N·m.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from coopdrake.systems.argument_checks import as_points
from coopdrake.systems.contact_forces import (
    MOVING_FORCE_MODES,
    HoldForceSolver,
    allocate_moving_forces,
    check_contacts,
)
from coopdrake.systems.grasp import point_contact_grasp_matrix

#: |W f_m - F_O| (N, N·m) above which the moving part cannot realise F_O.
WRENCH_RESIDUAL_TOLERANCE = 1e-6


def _check_options(hold_margin: float, moving_forces: str) -> None:
    if not (np.isfinite(hold_margin) and hold_margin >= 0.0):
        raise ValueError(f"hold_margin must be finite and >= 0, got {hold_margin}")
    if moving_forces not in MOVING_FORCE_MODES:
        raise ValueError(
            f"moving_forces must be one of {', '.join(MOVING_FORCE_MODES)}, got"
            f" {moving_forces!r}"
        )


class ContactForceAllocator(LeafSystem):
    """Moving part (minimum-norm through W) plus the optimal hold part (SOCP).

    .. pydrake_system::

        name: ContactForceAllocator
        input_ports:
        - object_wrench
        output_ports:
        - contact_forces
        - hold_forces
        - feasible

    - ``object_wrench`` (6): F_O = (f; t) the contacts must produce
      about O, expressed in O, N and N·m.
    - ``contact_forces`` (3N): f_i = f_i^m + S f_i^h, expressed in O, N:
      f^m = W^+ F_O (precomputed pseudo-inverse) or, with ``paper_shares``,
      alpha_i f (eqs. 15-28, ``paper_shares``), f^h the least hold force
      for that f^m (``HoldForceSolver``: the exact SOCP of problem (7) with
      Clarabel, or the paper's direction method) and S the hold margin.
    - ``hold_forces`` (3N): S f^h, N, in O.
    - ``feasible`` (1): 1.0 when some hold force puts every contact force
      inside its friction cone and W f^m = F_O; 0.0 when no squeeze can hold
      the object (then both force outputs hold the moving part alone, and
      zeros). A margin S < 1 commands less than the least hold force on
      purpose: ``feasible`` still says whether the object could be held.

    One solve per new input value (about a millisecond for the SOCP); the
    outputs share it.

    Args:
        p_OCs_O: contact points (N, 3), m, in O.
        normals: inner unit normals (N, 3), in O.
        eta: 1 / sqrt(1 + mu^2), scalar or (N,) (eq. 4).
        method: "socp" or "paper".
        hold_margin: S >= 0, the factor on the hold force.
        moving_forces: "minimum_norm" or "paper_shares" (then F_O's moment
            is met only in orientations that balance it: errata item C6).
    """

    def __init__(
        self,
        p_OCs_O,
        normals,
        eta,
        *,
        method: str = "socp",
        hold_margin: float = 1.0,
        moving_forces: str = "minimum_norm",
    ):
        super().__init__()
        self._p_OCs_O = as_points(p_OCs_O, "p_OCs_O")
        count = self._p_OCs_O.shape[0]
        if np.shape(normals) != self._p_OCs_O.shape:
            raise ValueError(
                f"normals must have shape {self._p_OCs_O.shape}, one per point, got"
                f" {np.shape(normals)}"
            )
        self._normals, self._eta, _ = check_contacts(normals, eta, np.zeros((count, 3)))
        # Built once: the contacts are fixed (the solver checks ``method``).
        self._hold_force = HoldForceSolver(
            self._p_OCs_O, self._normals, self._eta, method
        )
        _check_options(hold_margin, moving_forces)
        self._hold_margin = float(hold_margin)
        self._moving_forces = moving_forces
        self._count = count
        self._W = point_contact_grasp_matrix(self._p_OCs_O)
        self._W_pinv = np.linalg.pinv(self._W)
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        reads = {self._object_wrench.ticket()}
        self._solution = self.DeclareCacheEntry(
            "contact_force_solution",
            ValueProducer(
                # (forces, hold forces, feasible, the F_O they are for).
                allocate=AbstractValue.Make(
                    np.r_[np.zeros(6 * count + 1), np.full(6, np.nan)]
                ).Clone,
                calc=self._calc_solution,
            ),
            reads,
        )
        self._contact_forces = self.DeclareVectorOutputPort(
            "contact_forces",
            3 * count,
            self._calc_contact_forces,
            prerequisites_of_calc={self._solution.ticket()},
        )
        self._hold_forces = self.DeclareVectorOutputPort(
            "hold_forces",
            3 * count,
            self._calc_hold_forces,
            prerequisites_of_calc={self._solution.ticket()},
        )
        self._feasible = self.DeclareVectorOutputPort(
            "feasible",
            1,
            self._calc_feasible,
            prerequisites_of_calc={self._solution.ticket()},
        )

    def get_input_port_object_wrench(self):
        return self._object_wrench

    def get_output_port_contact_forces(self):
        return self._contact_forces

    def get_output_port_hold_forces(self):
        return self._hold_forces

    def get_output_port_feasible(self):
        return self._feasible

    def _calc_solution(self, context, value):
        F_O = self._object_wrench.Eval(context)
        # The input is recomputed every step once its source depends on time
        # (a carry), often to the same value: solve only when it changed.
        if np.array_equal(value.get_value()[-6:], F_O):
            return
        f_moving = allocate_moving_forces(
            self._moving_forces, F_O, self._p_OCs_O, self._W_pinv, self._hold_force
        )
        realisable = np.abs(self._W @ f_moving.ravel() - F_O).max() <= (
            WRENCH_RESIDUAL_TOLERANCE * max(1.0, np.abs(F_O).max())
        )
        hold = self._hold_force.solve(f_moving)
        feasible = realisable and hold.feasible
        held = self._hold_margin * hold.forces if feasible else 0.0 * f_moving
        value.set_value(
            np.concatenate(
                ((f_moving + held).ravel(), held.ravel(), (float(feasible),), F_O)
            )
        )

    def _calc_contact_forces(self, context, output: BasicVector):
        output.set_value(self._solution.Eval(context)[: 3 * self._count])

    def _calc_hold_forces(self, context, output: BasicVector):
        output.set_value(
            self._solution.Eval(context)[3 * self._count : 6 * self._count]
        )

    def _calc_feasible(self, context, output: BasicVector):
        output.SetAtIndex(0, self._solution.Eval(context)[6 * self._count])
