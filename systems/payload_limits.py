"""PayloadLimits: per-axis wrench capacity of an arm from its joint torque limits.

Notation:
    W    world frame.
    T    tool frame of the arm (at the grasp; coincides with G_i when grasped).
    O    object frame; R_OT is the tool's fixed orientation in it while grasped.
    J    6xn Jacobian of the tool point with rows (translational; rotational)
         velocity, so that joint torques tau = J^T h for a wrench h = (f; t)
         the arm applies at T (static, gravity aside).
    tau_max  joint effort limits (n,), N·m (or N for prismatic joints).
    Capacities are (f_x, f_y, f_z, t_x, t_y, t_z) in N and N·m.

Eq. (14) of the IROS'15 paper, hbar = J^-T tau_max, assumes a 6-joint arm and
is not a per-axis capacity even then: J^-T tau_max is the one wrench that
drives every joint exactly to its limit, and its components can be near zero
on an axis the arm carries easily. This module uses the per-axis rule of
errata item 4 for every J: hbar_k = min_j tau_max_j / |(J^T)_{j,k}|, the
largest magnitude of wrench component k alone that keeps every joint within
its limit (infinite where no joint resists the axis). The effort a joint has
for the payload is what its own arm's weight leaves: tau_max_j - |tau_g_j(q)|
(errata item 4), so hbar_k = min_j (tau_max_j - |tau_g_j|) / |(J^T)_{j,k}|.
``eq14_capacity`` keeps the printed formula for comparison.
"""

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from coopdrake.systems.argument_checks import as_float_array, require_finite
from coopdrake.systems.controller_plant import (
    check_controller_plant,
    declare_plant_context_cache,
)
from coopdrake.systems.wrench_convention import rotated_in_wrench_order


def _checked(J, tau_max) -> tuple[np.ndarray, np.ndarray]:
    J = as_float_array(J, "J")
    if J.ndim != 2 or J.shape[0] != 6:
        raise ValueError(f"J must have shape (6, n), got {J.shape}")
    require_finite(J, "J")
    tau_max = as_float_array(tau_max, "tau_max")
    if tau_max.shape != (J.shape[1],):
        raise ValueError(
            f"tau_max must have shape ({J.shape[1]},), one per joint, got"
            f" {tau_max.shape}"
        )
    if not (np.isfinite(tau_max).all() and tau_max.min() > 0.0):
        raise ValueError(f"tau_max must be finite and > 0, got {tau_max.tolist()}")
    return J, tau_max


def payload_capacity(J, tau_max, tau_g=None) -> np.ndarray:
    """Per-axis wrench capacity hbar (6,): errata item 4's rule.

    hbar_k = min_j (tau_max_j - |tau_g_j|) / |J_{k,j}|, the largest |h_k| of
    a wrench along axis k alone, of either sign, with |J^T h - tau_g| <=
    tau_max; +inf where column k of J^T is zero, 0 where a joint that
    resists axis k has no effort left after gravity.

    Args:
        J: (6, n) tool Jacobian, rows (translational; rotational), m/rad and 1.
        tau_max: (n,) joint effort limits > 0, N·m.
        tau_g: (n,) the arm's gravity generalized forces at its
            configuration, N·m (None: zeros, the whole effort for the payload).
    """
    J, tau_max = _checked(J, tau_max)
    if tau_g is not None:
        tau_g = as_float_array(tau_g, "tau_g")
        if tau_g.shape != tau_max.shape:
            raise ValueError(
                f"tau_g must have shape {tau_max.shape}, one per joint, got"
                f" {tau_g.shape}"
            )
        require_finite(tau_g, "tau_g")
    return _per_axis_capacity(J, effort_left(tau_max, tau_g))


def effort_left(tau_max: np.ndarray, tau_g) -> np.ndarray:
    """tau_max - |tau_g| (n,), at least 0: each joint's effort (N·m) that
    holding the arm itself leaves (tau_max itself when tau_g is None)."""
    if tau_g is None:
        return tau_max
    return np.maximum(tau_max - np.abs(tau_g), 0.0)


def _per_axis_capacity(J: np.ndarray, effort: np.ndarray) -> np.ndarray:
    """``payload_capacity`` without its checks, for Calc methods."""
    lever = np.abs(J)
    ratios = np.full(lever.shape, np.inf)
    np.divide(effort, lever, out=ratios, where=lever > 0.0)
    return ratios.min(axis=1)


def joint_torque_box_scale(J, effort_limits, tau_g, box, margin: float) -> float:
    """s in [0, 1] such that every corner of the box s b^0 keeps every joint
    within (1 - margin) of its limit, the arm's own weight included (errata
    item 4b): s = min(1, min_j ((1 - margin) tau_max_j - |tau_g_j|) /
    sum_k |J_kj| b^0_k), floored at 0.

    Args:
        J: (6, n) tool Jacobian along the box's axes, tau = J^T h.
        effort_limits: tau_max (n,), N·m; tau_g: (n,) gravity forces, N·m.
        box: b^0 (6,), finite, >= 0, N and N·m (errata item 4's, capped).
        margin: the fraction of each limit kept in reserve, in [0, 1).
    """
    demand = np.abs(J).T @ box  # each joint's torque at the box's worst corner
    room = (1.0 - margin) * effort_limits - np.abs(tau_g)
    ratios = np.full(demand.shape, np.inf)
    np.divide(room, demand, out=ratios, where=demand > 0.0)
    return float(np.clip(ratios.min(), 0.0, 1.0))


def eq14_capacity(J, tau_max) -> np.ndarray:
    """|J^-T tau_max| (6,), eq. (14) as printed, for a square (6, 6) J only."""
    J, tau_max = _checked(J, tau_max)
    if J.shape[1] != 6:
        raise ValueError(f"eq. (14) needs a 6-joint arm, J has {J.shape[1]} columns")
    return np.abs(np.linalg.solve(J.T, tau_max))


class PayloadLimits(LeafSystem):
    """Wrench limits of one arm from its configuration (errata item 4's rule).

    .. pydrake_system::

        name: PayloadLimits
        input_ports:
        - arm_state
        output_ports:
        - wrench_limits

    - ``arm_state`` (n_q + n_v): the arm's (q; v) in the controller plant's
      order.
    - ``wrench_limits`` (6): the per-axis capacity, (f; t) in N and N·m, of
      the wrench the arm applies at the tool point, along the axes of the
      object frame O (R_OT given) -- the frame and order of the allocated
      arm wrenches. The effort counted is what the arm's own weight leaves
      at q; capped at ``max_limit`` where no joint resists an axis, and the
      force components at ``max_force``. With ``margin``, that box scaled
      down until each of its corners keeps every joint within (1 - margin)
      of its limit (``joint_torque_box_scale``).

    Args:
        controller_plant: a finalized MultibodyPlant of this arm alone.
        tool_frame: the tool frame T of that plant.
        R_OT: orientation of T in the object frame while grasped (identity
            when the tool frame is aligned with the object frame).
        max_limit: cap (N and N·m) for axes no joint resists.
        max_force: cap (N) of each force component (a vendor's rated
            payload times g); None: none.
        margin: None (the per-axis box), or the fraction in [0, 1) of each
            effort limit that every corner of the scaled box keeps free.
    """

    def __init__(
        self,
        controller_plant,
        tool_frame,
        R_OT: RotationMatrix | None = None,
        max_limit: float = 1e4,
        max_force: float | None = None,
        margin: float | None = None,
    ):
        super().__init__()
        if margin is not None and not 0.0 <= margin < 1.0:
            raise ValueError(f"margin must be in [0, 1), got {margin}")
        self._margin = margin
        effort_limits = check_controller_plant(controller_plant)
        self._plant = controller_plant
        self._tool_frame = tool_frame
        self._R_OT = (R_OT or RotationMatrix()).matrix()
        self._max_limit = float(max_limit)
        if max_force is not None and not (max_force > 0.0 and np.isfinite(max_force)):
            raise ValueError(f"max_force must be finite and > 0 N, got {max_force}")
        self._caps = np.full(6, self._max_limit)
        if max_force is not None:
            self._caps[:3] = min(float(max_force), self._max_limit)
        self._tau_max = effort_limits
        state_size = controller_plant.num_multibody_states()
        self._arm_state = self.DeclareVectorInputPort("arm_state", state_size)
        self._plant_context = declare_plant_context_cache(
            self, controller_plant, self._arm_state
        )
        self._wrench_limits = self.DeclareVectorOutputPort(
            "wrench_limits",
            6,
            self._calc_wrench_limits,
            prerequisites_of_calc={self._arm_state.ticket()},
        )

    def get_input_port_arm_state(self):
        return self._arm_state

    def get_output_port_wrench_limits(self):
        return self._wrench_limits

    def _calc_wrench_limits(self, context, output: BasicVector):
        plant_context = self._plant_context.Eval(context)
        world = self._plant.world_frame()
        J_V_WT_W = self._plant.CalcJacobianSpatialVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            self._tool_frame,
            np.zeros(3),
            world,
            world,
        )
        R_OW = (
            self._R_OT
            @ self._tool_frame.CalcRotationMatrixInWorld(plant_context).matrix().T
        )
        tau_g = self._plant.CalcGravityGeneralizedForces(plant_context)
        J_O = rotated_in_wrench_order(R_OW, J_V_WT_W)
        capacity = _per_axis_capacity(J_O, effort_left(self._tau_max, tau_g))
        np.minimum(capacity, self._caps, out=capacity)
        if self._margin is not None:
            capacity *= joint_torque_box_scale(
                J_O, self._tau_max, tau_g, capacity, self._margin
            )
        output.set_value(capacity)


def scripted_wrench_limits(initial_limits, changes=(), *, end_time: float = 1e6):
    """A TrajectorySource of ``wrench_limit_profile(...)`` (6N,) for scenarios."""
    return TrajectorySource(
        wrench_limit_profile(initial_limits, changes, end_time=end_time)
    )


def wrench_limit_profile(initial_limits, changes=(), *, end_time: float = 1e6):
    """A piecewise-linear profile of wrench limits (6N,) for scenarios.

    Args:
        initial_limits: limits at t = 0, shape (6N,), N and N·m, >= 0.
        changes: (start_s, duration_s, index, value) tuples: component
            ``index`` of the stack moves linearly to ``value`` over
            [start, start + duration]; duration 0 is a step (a 1 µs ramp, so
            the profile stays continuous for error-controlled integrators).
        end_time: the profile holds its last value until this time, s.
    """
    limits = as_float_array(initial_limits, "initial_limits")
    if limits.ndim != 1 or not (np.isfinite(limits).all() and limits.min() >= 0.0):
        raise ValueError("initial_limits must be a finite vector >= 0")
    knots = {0.0: limits.copy()}
    current = limits.copy()
    previous_end = 0.0
    for start, duration, index, value in sorted(changes):
        if not (start >= previous_end and duration >= 0.0 and value >= 0.0):
            raise ValueError(
                f"limit change {(start, duration, index, value)}: value and duration"
                " must be >= 0 and changes must not overlap in time"
            )
        if not 0 <= index < limits.size:
            raise ValueError(
                f"limit change index must be in [0, {limits.size}), got {index}"
            )
        knots[start] = current.copy()
        current[index] = value
        previous_end = start + max(duration, 1e-6)
        knots[previous_end] = current.copy()
    knots[max(end_time, previous_end + 1.0)] = current.copy()
    times = sorted(knots)
    values = np.column_stack([knots[t] for t in times])
    return PiecewisePolynomial.FirstOrderHold(times, values)
