"""CartesianImpedanceController: joint torques that realise an allocated wrench.

Notation:
    W    world frame; T the arm's tool frame; O the object frame (R_OT the
         tool's fixed orientation in O while grasped).
    q, v joint positions (rad) and velocities (rad/s), n of each.
    J    J_V_WT_W, the 6xn spatial-velocity Jacobian of T in W (Drake rows:
         angular; translational).
    Wrenches are (force; torque), N and N·m; converted to Drake's order only
    through ``systems.wrench_convention``.

Control law (per arm):
    tau = -tau_g(q) + D_j v + J^T (F_W + K e + D e_dot)
          + N^T (K_n (q_n - q) - D_n v),
with F_W the desired wrench rotated from O into W, e = (p_d - p; angle-axis
of R_d R^T) and e_dot = V_d - J v in W, N^T = I - J^T (J J^T)^-1 J the
null-space projector of the task, q_n the nominal posture, and D_j the
joints' viscous damping that the model believes the arm has (compensated,
as gravity is; none by default); the result is clipped to the model's
effort limits. With exactly 6 joints N^T is zero: no posture term.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import (
    BasicVector,
    LeafSystem,
    NumericParameterIndex,
    ValueProducer,
)
from scipy.linalg.lapack import dposv

from coopdrake.systems.argument_checks import as_float_array, as_vector, require_finite
from coopdrake.systems.controller_plant import (
    check_controller_plant,
    declare_plant_context_cache,
)
from coopdrake.systems.object_inverse_dynamics import rotation_vector
from coopdrake.systems.wrench_convention import (
    gain_in_drake_order,
    rotated_to_drake_order,
)


def _gain_matrix(gain, name: str) -> np.ndarray:
    gain = as_float_array(gain, name)
    if gain.shape == (6,):
        gain = np.diag(gain)
    if gain.shape != (6, 6):
        raise ValueError(f"{name} must have shape (6,) or (6, 6), got {gain.shape}")
    require_finite(gain, name)
    # Round-off may leave a zero eigenvalue (a direction without a spring)
    # slightly negative.
    scale = max(1.0, float(np.abs(gain).max()))
    if not np.allclose(gain, gain.T) or np.linalg.eigvalsh(gain).min() < -1e-12 * scale:
        raise ValueError(f"{name} must be symmetric positive semidefinite")
    return gain


def _solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for symmetric positive definite A by LAPACK's dposv (no checks:
    several times cheaper than np.linalg.solve at 6x6); least squares when A
    is singular (the arm at a singularity)."""
    _, x, info = dposv(A, b)
    return x if info == 0 else np.linalg.lstsq(A, b, rcond=None)[0]


def _apply_gain(gain: np.ndarray, vector: np.ndarray) -> np.ndarray:
    return gain * vector if gain.ndim == 1 else gain @ vector


def _diagonal_if_diagonal(gain: np.ndarray):
    """A 6x6 gain as its diagonal when it is diagonal (an elementwise
    product is cheaper), else itself."""
    return gain if np.any(gain - np.diag(np.diag(gain))) else np.diag(gain).copy()


@dataclass
class CartesianGains:
    """What a user sets: ``stiffness`` K and ``damping`` D, (6,) diagonals
    or (6, 6), (translation; rotation) in W (N/m, N·m/rad; N·s/m,
    N·m·s/rad), and the null-space posture gains ``nullspace_stiffness``
    (N·m/rad) and ``nullspace_damping`` (N·m·s/rad)."""

    stiffness: object
    damping: object
    nullspace_stiffness: float = 0.0
    nullspace_damping: float = 0.0


@dataclass(slots=True)
class ImpedanceGains:
    """The law's gains, in Drake's order (rotation first): ``K`` and ``D``
    (6,) diagonals or (6, 6) (N·m/rad, N/m; N·m·s/rad, N·s/m), and the
    null-space posture gains ``K_null`` (N·m/rad) and ``D_null``
    (N·m·s/rad)."""

    K: np.ndarray
    D: np.ndarray
    K_null: float
    D_null: float


@dataclass(slots=True)
class ImpedanceTask:
    """The Cartesian task at one instant, in W and Drake's order: ``J``
    (6, n) is J_V_WT_W; ``tau_g`` (n,) the gravity generalized forces (N·m);
    ``error`` = (angle-axis of R_d R^T; p_d - p) (rad, m) and
    ``error_rate`` = (w_d - w; v_d - v) (rad/s, m/s); ``tau_damping`` (n,)
    the joint damping torques D_j v to compensate (N·m), or None."""

    J: np.ndarray
    tau_g: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    tau_damping: np.ndarray | None = None


@dataclass(slots=True)
class Posture:
    """Joint positions ``q`` (rad), velocities ``v`` (rad/s) and the
    nominal posture ``q_nominal`` (rad), each (n,)."""

    q: np.ndarray
    v: np.ndarray
    q_nominal: np.ndarray


def impedance_torques(
    task: ImpedanceTask, F_W, posture: Posture, gains: ImpedanceGains
) -> np.ndarray:
    """The unsaturated control law of this module (see its docstring).

    F_W = (t; f) is the desired wrench at T in W, Drake's order (zeros: the
    torque at zero grasp wrench). The null-space term uses J^T (task -
    (J J^T)^-1 J posture) + posture = J^T task + N^T posture, one linear
    solve.
    """
    J = task.J
    wrench = F_W + _apply_gain(gains.K, task.error)
    wrench += _apply_gain(gains.D, task.error_rate)
    torque = gains.K_null * (posture.q_nominal - posture.q) - gains.D_null * posture.v
    wrench -= _solve_spd(J @ J.T, J @ torque)
    tau = J.T @ wrench + torque - task.tau_g
    if task.tau_damping is not None:
        tau += task.tau_damping
    return tau


@dataclass
class _LawInputs:
    """What the law needs at one context besides the desired wrench,
    computed once per change of the arm state, targets or posture."""

    task: ImpedanceTask
    posture: Posture
    R_WO: np.ndarray


class CartesianImpedanceController(LeafSystem):
    """Per-arm Cartesian impedance about the grasp with wrench feedforward.

    .. pydrake_system::

        name: CartesianImpedanceController
        input_ports:
        - arm_state
        - desired_tool_pose
        - desired_tool_spatial_velocity
        - desired_wrench
        output_ports:
        - joint_torques
        - torque_saturated
        - feedforward_torques
        - tool_pose_error

    - ``arm_state`` (2n): (q; v) in the controller plant's order.
    - ``desired_tool_pose``: RigidTransform X_WT_desired (abstract).
    - ``desired_tool_spatial_velocity`` (6): V_WT_W desired, (w; v).
    - ``desired_wrench`` (6): (f; t) the arm should apply to the object at T,
      expressed in O (the allocator's output for this arm).
    - ``joint_torques`` (n): tau, clipped to +-effort limits, N·m.
    - ``torque_saturated`` (n): 1.0 where a joint was clipped, else 0.0.
    - ``feedforward_torques`` (n): the law at zero desired wrench, before
      clipping, N·m: tau = feedforward + J^T F_W. It does not depend on
      ``desired_wrench``, so an allocation strategy may read it.
    - ``tool_pose_error`` (2): the tool's distance from its commanded pose:
      |p_WT_desired - p_WT| (m) and the angle of R_WT_desired R_WT^T (rad),
      what a safety stop watches.

    The nominal posture q_n is a numeric parameter (``set_posture``): a
    process that learns the arm's configuration only from its driver's
    status sets it there.

    Args:
        controller_plant: finalized plant of this arm alone (world frame = the
            simulation's); never the simulation plant.
        tool_frame: the tool frame T of that plant.
        gains: ``CartesianGains`` (or any object with its four fields, as
            the scenario's ``ImpedanceConfig``).
        q_nominal: posture q_n (n,), rad (the parameter's default).
        R_OT: tool orientation in O while grasped (None: identity).
        joint_damping: D_j (n,), N·m·s/rad, the viscous joint damping the
            law compensates (``controller_plant.joint_damping`` of the
            believed model); None or zeros: none.
    """

    def __init__(
        self,
        controller_plant,
        tool_frame,
        gains,
        *,
        q_nominal,
        R_OT=None,
        joint_damping=None,
    ):
        super().__init__()
        self._effort_limit = check_controller_plant(controller_plant)
        self._lower_effort_limit = -self._effort_limit
        self._plant = controller_plant
        self._tool_frame = tool_frame
        self._joints = controller_plant.num_velocities()
        self._gains = _checked_gains(gains)
        # None when T is aligned with O (skips a product per step).
        R_TO = (R_OT or RotationMatrix()).inverse().matrix()
        self._R_TO = None if np.array_equal(R_TO, np.eye(3)) else R_TO
        self._world = controller_plant.world_frame()
        self._zeros = np.zeros(3)
        self._no_wrench = np.zeros(6)
        self._joint_damping = None
        if joint_damping is not None:
            damping = as_vector(joint_damping, self._joints, "joint_damping")
            if not (damping >= 0.0).all():
                raise ValueError(f"joint_damping must be >= 0 N·m·s/rad, got {damping}")
            self._joint_damping = damping if damping.any() else None
        self._posture = self.DeclareNumericParameter(
            BasicVector(as_vector(q_nominal, self._joints, "q_nominal"))
        )
        self._declare_ports()

    def _declare_ports(self) -> None:
        joints = self._joints
        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * joints)
        self._desired_pose = self.DeclareAbstractInputPort(
            "desired_tool_pose", AbstractValue.Make(RigidTransform())
        )
        self._desired_velocity = self.DeclareVectorInputPort(
            "desired_tool_spatial_velocity", 6
        )
        self._desired_wrench = self.DeclareVectorInputPort("desired_wrench", 6)
        self._plant_context = declare_plant_context_cache(
            self, self._plant, self._arm_state
        )
        task = {
            self._plant_context.ticket(),
            self._desired_pose.ticket(),
            self._desired_velocity.ticket(),
            self.numeric_parameter_ticket(NumericParameterIndex(self._posture)),
        }
        self._law_inputs = self.DeclareCacheEntry(
            "law_inputs",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(_LawInputs(None, None, None)),
                calc=self._calc_law_inputs,
            ),
            task,
        )
        task = {self._law_inputs.ticket()}
        self._joint_torques = self.DeclareVectorOutputPort(
            "joint_torques",
            joints,
            self.calc_joint_torques,
            prerequisites_of_calc=task | {self._desired_wrench.ticket()},
        )
        self._torque_saturated = self.DeclareVectorOutputPort(
            "torque_saturated",
            joints,
            self._calc_torque_saturated,
            prerequisites_of_calc={self._joint_torques.cache_entry().ticket()},
        )
        self._feedforward_torques = self.DeclareVectorOutputPort(
            "feedforward_torques",
            joints,
            lambda context, output: output.set_value(
                self._torques(context, self._no_wrench)
            ),
            prerequisites_of_calc=task,
        )
        self._tool_pose_error = self.DeclareVectorOutputPort(
            "tool_pose_error",
            2,
            self._calc_tool_pose_error,
            prerequisites_of_calc=task,
        )

    def get_input_port_arm_state(self):
        return self._arm_state

    def get_input_port_desired_tool_pose(self):
        return self._desired_pose

    def get_input_port_desired_tool_spatial_velocity(self):
        return self._desired_velocity

    def get_input_port_desired_wrench(self):
        return self._desired_wrench

    def get_output_port_joint_torques(self):
        return self._joint_torques

    def get_output_port_torque_saturated(self):
        return self._torque_saturated

    def get_output_port_feedforward_torques(self):
        return self._feedforward_torques

    def get_output_port_tool_pose_error(self):
        return self._tool_pose_error

    def set_posture(self, context, q_nominal) -> None:
        """Sets the nominal posture q_n (n,), rad, in this system's
        ``context``."""
        context.get_mutable_numeric_parameter(self._posture).SetFromVector(
            as_vector(q_nominal, self._joints, "q_nominal")
        )

    def _calc_law_inputs(self, context, value) -> None:
        plant = self._plant
        plant_context = self._plant_context.Eval(context)
        x = self._arm_state.Eval(context)
        q, v = x[: self._joints], x[self._joints :]
        J = plant.CalcJacobianSpatialVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            self._tool_frame,
            self._zeros,
            self._world,
            self._world,
        )
        X_WT = self._tool_frame.CalcPoseInWorld(plant_context).GetAsMatrix4()
        X_WT_desired = self._desired_pose.Eval(context).GetAsMatrix4()
        R_WT = X_WT[:3, :3]
        # The task in Drake's order: (rotation; translation) and (torque; force).
        error = np.empty(6)
        error[:3] = rotation_vector(X_WT_desired[:3, :3] @ R_WT.T)
        error[3:] = X_WT_desired[:3, 3] - X_WT[:3, 3]
        error_rate = self._desired_velocity.Eval(context) - J @ v
        posture = context.get_numeric_parameter(self._posture).value()
        damping = self._joint_damping
        value.set_value(
            _LawInputs(
                ImpedanceTask(
                    J, plant.CalcGravityGeneralizedForces(plant_context), error,
                    error_rate, None if damping is None else damping * v,
                ),
                Posture(q, v, posture),
                # O's orientation in W: the desired wrench's frame.
                R_WT if self._R_TO is None else R_WT @ self._R_TO,
            )
        )  # fmt: skip

    def _torques(self, context, desired_wrench_O) -> np.ndarray:
        """The unclipped law for ``desired_wrench_O`` ((f; t) at T, in O)."""
        inputs = self._law_inputs.Eval(context)
        # The desired wrench from O into W, in Drake's (t; f) order.
        F_W = rotated_to_drake_order(inputs.R_WO, desired_wrench_O)
        return impedance_torques(inputs.task, F_W, inputs.posture, self._gains)

    def calc_joint_torques(self, context, output: BasicVector):
        tau = self._torques(context, self._desired_wrench.Eval(context))
        np.maximum(tau, self._lower_effort_limit, out=tau)
        output.set_value(np.minimum(tau, self._effort_limit, out=tau))

    def _calc_tool_pose_error(self, context, output: BasicVector):
        error = self._law_inputs.Eval(context).task.error  # (rotation; translation)
        output.set_value([np.linalg.norm(error[3:]), np.linalg.norm(error[:3])])

    def _calc_torque_saturated(self, context, output: BasicVector):
        # A clipped torque sits exactly at its limit.
        torques = self._joint_torques.Eval(context)
        output.set_value((np.abs(torques) >= self._effort_limit) * 1.0)


def _checked_gains(gains) -> ImpedanceGains:
    """The law's ImpedanceGains (Drake's order) of ``gains`` (stiffness,
    damping, nullspace_stiffness, nullspace_damping; module docstring).

    Raises:
        ValueError: naming the gain that is not symmetric positive
            semidefinite, of the wrong shape, or negative.
    """
    K = _gain_matrix(gains.stiffness, "stiffness")
    D = _gain_matrix(gains.damping, "damping")
    K_null, D_null = float(gains.nullspace_stiffness), float(gains.nullspace_damping)
    if not (K_null >= 0.0 and D_null >= 0.0):
        raise ValueError("nullspace_stiffness and nullspace_damping must be >= 0")
    return ImpedanceGains(
        _diagonal_if_diagonal(gain_in_drake_order(K)),
        _diagonal_if_diagonal(gain_in_drake_order(D)),
        K_null,
        D_null,
    )
