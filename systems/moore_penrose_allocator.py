"""MoorePenroseAllocator: least-norm end-effector wrenches, h = G^+ h_o.

The allocation of Walker, Freeman and Marcus (1991) and of Uchiyama and
Dauchez: of all h with G h = h_o (eq. 1), the one of least norm in the
metric sum_i |f_i|^2 + |t_i / L|^2, where the length L (``length_m``) makes
torques comparable with forces. It ignores wrench limits.

Notation:
    O    object frame, origin at the object's center of mass.
    G_i  grasp frame i, at p_OGi_O (rows of p_OGs_O, m).
    Wrenches are (force; torque) in N and N·m, expressed in O; the arm stack
    is (f_1, t_1, ..., f_N, t_N).
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.argument_checks import as_points
from coopdrake.systems.grasp import grasp_matrix


def moore_penrose_matrix(p_OGs_O, length_m: float) -> np.ndarray:
    """A (6N, 6) with h = A h_o the least-norm solution of G h = h_o in the
    metric |f|^2 + |t / L|^2 per arm.

    With S = diag(1, 1, 1, 1/L, 1/L, 1/L) (per arm, and for h_o), the
    scaled problem S_o h_o = (S_o G S^-1)(S h) has the plain pseudoinverse
    solution, so A = S^-1 (S_o G S^-1)^+ S_o; G A = I holds (G has full row
    rank for non-collinear grasps, or two or more grasps at distinct points).

    Raises:
        ValueError: for length_m not finite and > 0.
    """
    if not (np.isfinite(length_m) and length_m > 0.0):
        raise ValueError(f"length_m must be finite and > 0 m, got {length_m}")
    p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
    count = p_OGs_O.shape[0]
    scale = np.r_[np.ones(3), np.full(3, 1.0 / length_m)]
    S_o = np.diag(scale)
    S_inverse = np.diag(1.0 / np.tile(scale, count))
    G = grasp_matrix(p_OGs_O)
    return S_inverse @ np.linalg.pinv(S_o @ G @ S_inverse) @ S_o


class MoorePenroseAllocator(LeafSystem):
    """h = A h_o with A = ``moore_penrose_matrix(p_OGs_O, length_m)``, once.

    .. pydrake_system::

        name: MoorePenroseAllocator
        input_ports:
        - object_wrench
        output_ports:
        - grasp_wrenches

    - ``object_wrench`` (6): h_o = (f; t) at O, in O, N and N·m.
    - ``grasp_wrenches`` (6N): (f_i; t_i) each arm applies at G_i, in O.
    """

    def __init__(self, p_OGs_O, length_m: float = 1.0):
        super().__init__()
        self._A = moore_penrose_matrix(p_OGs_O, length_m)
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        self._grasp_wrenches = self.DeclareVectorOutputPort(
            "grasp_wrenches",
            self._A.shape[0],
            self._calc_grasp_wrenches,
            prerequisites_of_calc={self._object_wrench.ticket()},
        )

    def get_input_port_object_wrench(self):
        return self._object_wrench

    def get_output_port_grasp_wrenches(self):
        return self._grasp_wrenches

    def _calc_grasp_wrenches(self, context, output: BasicVector):
        output.set_value(self._A @ self._object_wrench.Eval(context))
