"""A custom allocation strategy, as a template: the object wrench split in
fixed proportions, one share per arm (``shares: [0.8, 0.2]``).

The scenario names it by its file, relative to the scenario file, so no
``PYTHONPATH`` is needed (examples/scenarios/beam_proportional_split.yaml):

    allocation: !Custom
      factory: ../strategies/proportional_split.py:proportional_split
      parameters: {shares: [0.8, 0.2]}

The split is the weighted generalized inverse of eq. (12) with beta =
lambda = the shares, so G h = h_o holds exactly; the system declares the
contract's ``wrench_limits`` input, so it is fed the scenario's limits (and
checked against them) and can say how close its split comes to them.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.static_allocation import allocation_matrix


class ProportionalSplit(LeafSystem):
    """h = A(beta) F_O for fixed shares beta.

    - ``object_wrench`` (6): F_O = (f; t) at O, in O, N and N·m.
    - ``wrench_limits`` (6N): the scenario's limits, (f; t) per arm in O.
    - ``grasp_wrenches`` (6N): (f_i; t_i) each arm applies at G_i, in O.
    - ``limit_ratio`` (1): max_k |h_k| / hbar_k, how close the split comes
      to the limits (> 1: beyond them).
    """

    def __init__(self, p_OGs_O, shares):
        super().__init__()
        count = len(p_OGs_O)
        self._A = allocation_matrix(p_OGs_O, shares)  # depends on parameters only
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        self._limits = self.DeclareVectorInputPort("wrench_limits", 6 * count)
        self.DeclareVectorOutputPort("grasp_wrenches", 6 * count, self._calc_split)
        self.DeclareVectorOutputPort("limit_ratio", 1, self._calc_ratio)

    def _split(self, context) -> np.ndarray:
        return self._A @ self._object_wrench.Eval(context)

    def _calc_split(self, context, output: BasicVector) -> None:
        output.set_value(self._split(context))

    def _calc_ratio(self, context, output: BasicVector) -> None:
        limits = np.maximum(self._limits.Eval(context), 1e-12)
        output.set_value([np.max(np.abs(self._split(context)) / limits)])


def proportional_split(p_OGs_O, shares) -> ProportionalSplit:
    """The factory: ``shares``, one per arm in arm order, each in (0, 1),
    summing to 1.

    Raises:
        ValueError: when there is not one share per arm.
    """
    if len(shares) != len(p_OGs_O):
        raise ValueError(f"needs one share per arm ({len(p_OGs_O)}), got {len(shares)}")
    return ProportionalSplit(p_OGs_O, shares)
