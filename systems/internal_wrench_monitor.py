"""InternalWrenchMonitor: the part of the arms' wrenches the object does not need.

Notation:
    O      object frame at its center of mass.
    G_i    grasp frame i at p_OGi_O (rows of p_OGs_O, m).
    h      stacked wrenches (f_1, t_1, ..., f_N, t_N) the arms apply to the
           object at their grasps, expressed in O, N and N·m; G its grasp
           matrix, G h the resultant at O (eq. 1 of Zambelli Bais et al.).

Three measures, because the literature has no single one:

- Grasp-line tensions (virtual linkage): for each pair i < j with unit
  vector e_ij from G_i to G_j, (f_j - f_i) . e_ij / 2, in N; > 0 when the
  arms pull the object apart, < 0 when they squeeze it. Only forces along
  the lines between grasps enter, so it depends on no choice of inverse of
  G, but it misses internal torques (twisting) and forces across the lines.
- The internal wrench of Erhart & Hirche (IEEE T-RO 2015, ref. [8] of the
  IROS'15 paper): h_int = h - A* G h, with A* the allocation of eq. (12) for
  the zero-offset load shares of Proposition 1 (Delta = 0, lambda = beta).
  A* G h is the distribution that produces the same resultant and squeezes
  the object nowhere; for two grasps A* is unique, for four or more the
  zero-offset family is not, and ``zero_offset_weights`` picks its analytic
  center. It catches twisting too.
- The Moore-Penrose projection h - G^+ G h, the usual one of other tools. It
  weighs N against N·m (it changes with the unit of length and with the
  choice of O), which is why it is only reported beside the other two.

Where they disagree: a distribution whose virtual center of mass is off the
real one (beta = (0.7, 0.3) on the Sec. V beam) needs compensation torques
t_i that cancel only together. The grasp-line tension is then 0 (no force
along the beam), while h_int is not: those torques twist the beam, and
h_int reports them.
"""

import itertools

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.argument_checks import as_points, as_vector
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.static_allocation import allocation_matrix, zero_offset_weights


def grasp_pairs(count: int) -> list[tuple[int, int]]:
    """(i, j) with i < j, 0-based, in the order (1,2), (1,3), ..., (2,3), ..."""
    return list(itertools.combinations(range(count), 2))


def grasp_line_directions(p_OGs_O) -> np.ndarray:
    """Unit vectors e_ij from G_i to G_j, shape (pairs, 3), in O."""
    p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
    lines = np.array(
        [p_OGs_O[j] - p_OGs_O[i] for i, j in grasp_pairs(p_OGs_O.shape[0])]
    )
    lengths = np.linalg.norm(lines, axis=1)
    if lengths.min() <= 0.0:
        raise ValueError("p_OGs_O: two grasp points coincide; no grasp line")
    return lines / lengths[:, None]


def tension_matrix(p_OGs_O) -> np.ndarray:
    """T, shape (pairs, 6N): grasp-line tensions = T h (see the module)."""
    p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
    count = p_OGs_O.shape[0]
    directions = grasp_line_directions(p_OGs_O)
    T = np.zeros((len(directions), 6 * count))
    for row, ((i, j), e_ij) in enumerate(
        zip(grasp_pairs(count), directions, strict=True)
    ):
        T[row, 6 * j : 6 * j + 3] = 0.5 * e_ij
        T[row, 6 * i : 6 * i + 3] = -0.5 * e_ij
    return T


def internal_projector(p_OGs_O, A=None) -> np.ndarray:
    """P = I - A G, shape (6N, 6N): h_int = P h.

    Args:
        A: a right inverse of G (6N, 6); None: the zero-offset allocation A*
            (Erhart & Hirche); ``np.linalg.pinv(G)`` gives the Moore-Penrose
            projection.

    Raises:
        ValueError: with A None, when the grasps admit no zero-offset shares
            (O outside the convex hull of the grasp points).
    """
    p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
    G = grasp_matrix(p_OGs_O)
    if A is None:
        A = allocation_matrix(p_OGs_O, zero_offset_weights(p_OGs_O))
    return np.eye(G.shape[1]) - A @ G


def internal_wrench(h, p_OGs_O, A=None) -> np.ndarray:
    """h_int = (I - A G) h (6N); see ``internal_projector``."""
    projector = internal_projector(p_OGs_O, A)
    return projector @ as_vector(h, projector.shape[0], "h")


def force_torque_norms(h_int) -> tuple[float, float]:
    """(|forces| N, |torques| N·m) of a stacked wrench: the 2-norms of all
    its force components and of all its torque components."""
    blocks = np.asarray(h_int, dtype=float).reshape(-1, 2, 3)
    return float(np.linalg.norm(blocks[:, 0])), float(np.linalg.norm(blocks[:, 1]))


class InternalWrenchMonitor(LeafSystem):
    """Internal wrench measures of the arms' wrenches on the object.

    .. pydrake_system::

        name: InternalWrenchMonitor
        input_ports:
        - arm_wrenches
        output_ports:
        - grasp_line_tensions
        - internal_wrench
        - internal_wrench_pinv
        - internal_wrench_norms

    - ``arm_wrenches`` (6N): h, (f; t) per arm at its grasp, in O, N and N·m
      (measured or allocated).
    - ``grasp_line_tensions`` (N(N-1)/2): (f_j - f_i) . e_ij / 2, N, pairs
      in the order of ``grasp_pairs``; > 0 pulling apart.
    - ``internal_wrench`` (6N): h - A* G h (zero-offset reference), N, N·m.
    - ``internal_wrench_pinv`` (6N): h - G^+ G h (Moore-Penrose).
    - ``internal_wrench_norms`` (2): |forces| (N) and |torques| (N·m) of
      ``internal_wrench``.

    All four are constant matrices (built once here) times h.

    Args:
        p_OGs_O: grasp points from O, expressed in O, shape (N, 3), m.

    Raises:
        ValueError: when the grasps admit no zero-offset shares.
    """

    def __init__(self, p_OGs_O):
        super().__init__()
        p_OGs_O = as_points(p_OGs_O, "p_OGs_O")
        size = 6 * p_OGs_O.shape[0]
        self._tensions = tension_matrix(p_OGs_O)
        self._projector = internal_projector(p_OGs_O)
        self._projector_pinv = internal_projector(
            p_OGs_O, np.linalg.pinv(grasp_matrix(p_OGs_O))
        )
        self._arm_wrenches = self.DeclareVectorInputPort("arm_wrenches", size)
        self._grasp_line_tensions = self._declare_linear_output(
            "grasp_line_tensions", self._tensions
        )
        self._internal_wrench = self._declare_linear_output(
            "internal_wrench", self._projector
        )
        self._internal_wrench_pinv = self._declare_linear_output(
            "internal_wrench_pinv", self._projector_pinv
        )
        self._internal_wrench_norms = self.DeclareVectorOutputPort(
            "internal_wrench_norms",
            2,
            self._calc_norms,
            prerequisites_of_calc={self._internal_wrench.cache_entry().ticket()},
        )

    def _declare_linear_output(self, name: str, matrix: np.ndarray):
        """An output port ``matrix @ arm_wrenches``."""
        return self.DeclareVectorOutputPort(
            name,
            matrix.shape[0],
            lambda context, output: output.set_value(
                matrix @ self._arm_wrenches.Eval(context)
            ),
            prerequisites_of_calc={self._arm_wrenches.ticket()},
        )

    def get_input_port_arm_wrenches(self):
        return self._arm_wrenches

    def get_output_port_grasp_line_tensions(self):
        return self._grasp_line_tensions

    def get_output_port_internal_wrench(self):
        return self._internal_wrench

    def get_output_port_internal_wrench_pinv(self):
        return self._internal_wrench_pinv

    def get_output_port_internal_wrench_norms(self):
        return self._internal_wrench_norms

    def _calc_norms(self, context, output: BasicVector):
        output.set_value(force_torque_norms(self._internal_wrench.Eval(context)))
