"""MinimumEffortAllocator: the wrenches that cost the arms the least torque.

Of all h with G h = h_o (eq. 1), the one minimizing the effort
    E(h) = sum_i |(J_i^T F_i - tau_g,i(q_i)) / tau_max,i|^2,
where F_i is h_i expressed in W at the tool (Drake's (t; f) order), J_i the
arm's spatial-velocity Jacobian of its tool frame T, tau_g,i its gravity
generalized forces and tau_max,i its effort limits: the numerator is the
torque arm i applies at rest, its own weight included.

With tau_i = B_i h_i - tau_g,i (B_i = J_i^T P_i, P_i the rotation of h_i from
O into W in Drake's order), E is quadratic: E = |D (B h - tau_g)|^2 with D =
diag(1 / tau_max). Its minimizer on G h = h_o solves the KKT system
    [Q  G^T] [h]   [B^T D^2 tau_g]
    [G   0 ] [nu] = [h_o          ],   Q = B^T D^2 B,
in closed form. At a singular J_i, Q is singular: a wrench along a direction
the arm's joints cannot feel costs nothing, the minimizer is no longer
unique, and the least-norm solution of the (then singular) KKT system is
taken (least squares), which still satisfies G h = h_o.

Notation: W world, O object frame, T_i tool frames; wrenches (f; t) in N and
N·m in O; torques N·m.
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.controller_plant import (
    check_controller_plant,
    declare_plant_context_cache,
)
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.wrench_convention import rotated_to_drake_order


def drake_order_rotation(R_WO) -> np.ndarray:
    """P (6, 6) with P h_O = rotated_to_drake_order(R_WO, h_O)."""
    return np.column_stack([rotated_to_drake_order(R_WO, unit) for unit in np.eye(6)])


def minimum_effort_wrenches(G, B_blocks, tau_g, tau_max, h_o) -> np.ndarray:
    """argmin over G h = h_o of sum_i |(B_i h_i - tau_g,i) / tau_max,i|^2.

    Args:
        G: grasp matrix (6, 6N).
        B_blocks: per arm B_i = J_i^T P_i, (n_i, 6).
        tau_g: per arm gravity generalized forces (n_i,), N·m.
        tau_max: per arm effort limits (n_i,), N·m, > 0.
        h_o: object wrench (6,).
    """
    count = len(B_blocks)
    Q = np.zeros((6 * count, 6 * count))
    c = np.zeros(6 * count)
    for i, (B, g, limit) in enumerate(zip(B_blocks, tau_g, tau_max, strict=True)):
        weighted = B / np.asarray(limit)[:, None]
        Q[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = weighted.T @ weighted
        c[6 * i : 6 * i + 6] = weighted.T @ (np.asarray(g) / np.asarray(limit))
    kkt = np.block([[Q, G.T], [G, np.zeros((6, 6))]])
    rhs = np.r_[c, h_o]
    try:
        solution = np.linalg.solve(kkt, rhs)
    except np.linalg.LinAlgError:
        solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    return solution[: 6 * count]


def effort(B_blocks, tau_g, tau_max, h) -> float:
    """E(h) = sum_i |(B_i h_i - tau_g,i) / tau_max,i|^2 (dimensionless)."""
    h = np.asarray(h).reshape(-1, 6)
    return float(
        sum(
            np.sum(((B @ h_i - g) / limit) ** 2)
            for B, g, limit, h_i in zip(B_blocks, tau_g, tau_max, h, strict=True)
        )
    )


class MinimumEffortAllocator(LeafSystem):
    """The least-effort wrenches (module docstring) at the arms' state.

    .. pydrake_system::

        name: MinimumEffortAllocator
        input_ports:
        - object_wrench
        - arm_states
        output_ports:
        - grasp_wrenches

    - ``object_wrench`` (6): h_o at O, in O.
    - ``arm_states`` (sum of 2 n_i): each arm's (q_i, v_i), stacked.
    - ``grasp_wrenches`` (6N): (f_i; t_i) at G_i, in O.

    Args:
        p_OGs_O: grasp points (N, 3), m, in O.
        controllers: each arm's (controller plant, tool frame T).
        R_OTs: each tool's orientation in O while grasped (3x3).
    """

    def __init__(self, p_OGs_O, controllers, R_OTs):
        super().__init__()
        self._G = grasp_matrix(p_OGs_O)
        self._R_TOs = [np.asarray(R_OT).T for R_OT in R_OTs]
        sizes = [2 * plant.num_positions() for plant, _ in controllers]
        ends = np.cumsum(sizes)
        self._object_wrench = self.DeclareVectorInputPort("object_wrench", 6)
        self._arm_states = self.DeclareVectorInputPort("arm_states", int(ends[-1]))
        self._arms = []
        for index, ((plant, tool), end, size) in enumerate(
            zip(controllers, ends, sizes, strict=True)
        ):
            cache = declare_plant_context_cache(
                self, plant, self._arm_states, slice(end - size, end), f"arm{index}"
            )
            self._arms.append((plant, tool, cache, check_controller_plant(plant)))
        self._grasp_wrenches = self.DeclareVectorOutputPort(
            "grasp_wrenches",
            6 * len(self._arms),
            self._calc_grasp_wrenches,
            prerequisites_of_calc={self._object_wrench.ticket()}
            | {cache.ticket() for _, _, cache, _ in self._arms},
        )

    def get_input_port_object_wrench(self):
        return self._object_wrench

    def get_input_port_arm_states(self):
        return self._arm_states

    def get_output_port_grasp_wrenches(self):
        return self._grasp_wrenches

    def arm_terms(self, context):
        """(B_i, tau_g,i, tau_max,i) of every arm in ``context``."""
        terms = []
        for (plant, tool, cache, limits), R_TO in zip(
            self._arms, self._R_TOs, strict=True
        ):
            plant_context = cache.Eval(context)
            world = plant.world_frame()
            J = plant.CalcJacobianSpatialVelocity(
                plant_context, JacobianWrtVariable.kV, tool, np.zeros(3), world, world
            )
            R_WO = tool.CalcPoseInWorld(plant_context).rotation().matrix() @ R_TO
            B = J.T @ drake_order_rotation(R_WO)
            gravity = plant.CalcGravityGeneralizedForces(plant_context)
            terms.append((B, gravity, limits))
        return terms

    def _calc_grasp_wrenches(self, context, output: BasicVector):
        B, tau_g, tau_max = zip(*self.arm_terms(context), strict=True)
        h_o = self._object_wrench.Eval(context)
        output.set_value(minimum_effort_wrenches(self._G, B, tau_g, tau_max, h_o))
