"""StaticAllocator: the static load allocation of eq. (12) as a Drake system.

Notation:
    O    object frame, origin at the object's center of mass.
    G_i  grasp frame i, at p_OGi_O (rows of p_OGs_O, m).
    Wrenches are (force; torque) in N and N·m, expressed in O; the arm stack
    is (f_1, t_1, ..., f_N, t_N), each the wrench arm i applies to the
    object at G_i.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.static_allocation import allocation_matrix


class StaticAllocator(LeafSystem):
    """Maps the desired object wrench to desired arm wrenches (eq. 12).

    .. pydrake_system::

        name: StaticAllocator
        input_ports:
        - desired_object_wrench
        output_ports:
        - desired_arm_wrenches

    - ``desired_object_wrench`` (6): F_O = (f_o; t_o) at O, expressed in O,
      N and N·m.
    - ``desired_arm_wrenches`` (6N): h = A F_O, with A =
      ``allocation_matrix(p_OGs_O, beta, lam)`` computed once here, so G h =
      F_O holds exactly (eq. 1) and the per-step cost is one matrix-vector
      product.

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
        self._desired_object_wrench = self.DeclareVectorInputPort(
            "desired_object_wrench", 6
        )
        self._desired_arm_wrenches = self.DeclareVectorOutputPort(
            "desired_arm_wrenches",
            6 * self.num_grasps,
            self._calc_desired_arm_wrenches,
            prerequisites_of_calc={self._desired_object_wrench.ticket()},
        )

    @property
    def allocation(self) -> np.ndarray:
        """The (6N, 6) matrix A of eq. (12); a copy."""
        return self._allocation.copy()

    def get_input_port_desired_object_wrench(self):
        return self._desired_object_wrench

    def get_output_port_desired_arm_wrenches(self):
        return self._desired_arm_wrenches

    def _calc_desired_arm_wrenches(self, context, output: BasicVector):
        F_O = self._desired_object_wrench.Eval(context)
        output.set_value(self._allocation @ F_O)
