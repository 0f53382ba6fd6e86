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
    tau = -tau_g(q) + J^T (F_W + K e + D e_dot) + N^T (K_n (q_n - q) - D_n v),
with F_W the desired wrench rotated from O into W, e = (p_d - p; angle-axis
of R_d R^T) and e_dot = V_d - J v in W, N^T = I - J^T (J J^T)^-1 J the
null-space projector of the task, q_n the nominal posture; the result is
clipped to the model's effort limits.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem
from scipy.linalg.lapack import dposv

from coopdrake.systems.controller_plant import (
    check_controller_plant,
    declare_plant_context_cache,
)
from coopdrake.systems.object_inverse_dynamics import rotation_vector
from coopdrake.systems.validation import as_float_array, as_vector, require_finite
from coopdrake.systems.wrench_convention import rotated_to_drake_order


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


def _in_drake_order(gain: np.ndarray):
    """A (translation; rotation) gain in Drake's (rotation; translation) order,
    as a vector when diagonal (an elementwise product is cheaper)."""
    permuted = np.roll(np.roll(gain, 3, axis=0), 3, axis=1)
    return (
        np.diag(permuted).copy()
        if not np.any(permuted - np.diag(np.diag(permuted)))
        else permuted
    )


def _solve_spd(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for symmetric positive definite A by LAPACK's dposv (no checks:
    several times cheaper than np.linalg.solve at 6x6); least squares when A
    is singular (the arm at a singularity)."""
    _, x, info = dposv(A, b)
    return x if info == 0 else np.linalg.lstsq(A, b, rcond=None)[0]


def _apply_gain(gain: np.ndarray, vector: np.ndarray) -> np.ndarray:
    return gain * vector if gain.ndim == 1 else gain @ vector


def impedance_torques(
    J, tau_g, F_W, error, error_rate, *, q, v, q_nominal, K, D, K_null, D_null
) -> np.ndarray:
    """The unsaturated control law of this module (see its docstring).

    The task (J, tau_g, F_W, error, error_rate) comes first; the posture
    (q, v, q_nominal) and the gains (K, D, K_null, D_null) are named.
    Everything 6-D is in Drake's order, rotational first: J (6, n) is
    J_V_WT_W; F_W = (t; f), error = (angle-axis; position) and error_rate =
    (w; v) errors, all in W; K and D are (6,) diagonals or (6, 6) in that
    order. tau_g (n,) are the gravity generalized forces; q, v, q_nominal
    (n,). The null-space term uses J^T (task - (J J^T)^-1 J posture) +
    posture = J^T task + N^T posture, one linear solve.
    """
    task = F_W + _apply_gain(K, error) + _apply_gain(D, error_rate)
    posture = K_null * (q_nominal - q) - D_null * v
    task -= _solve_spd(J @ J.T, J @ posture)
    return J.T @ task + posture - tau_g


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

    - ``arm_state`` (2n): (q; v) in the controller plant's order.
    - ``desired_tool_pose``: RigidTransform X_WT_desired (abstract).
    - ``desired_tool_spatial_velocity`` (6): V_WT_W desired, (w; v).
    - ``desired_wrench`` (6): (f; t) the arm should apply to the object at T,
      expressed in O (the allocator's output for this arm).
    - ``joint_torques`` (n): tau, clipped to +-effort limits, N·m.
    - ``torque_saturated`` (n): 1.0 where a joint was clipped, else 0.0.

    Args:
        controller_plant: finalized plant of this arm alone (world frame = the
            simulation's); never the simulation plant.
        tool_frame: the tool frame T of that plant.
        stiffness, damping: K and D, (6,) diagonals or (6, 6), (translation;
            rotation) in W: N/m, N·m/rad; N·s/m, N·m·s/rad.
        nullspace_stiffness, nullspace_damping: K_n (N·m/rad), D_n (N·m·s/rad).
        q_nominal: posture q_n (n,), rad.
        R_OT: tool orientation in O while grasped (None: identity).
    """

    def __init__(
        self,
        controller_plant,
        tool_frame,
        *,
        stiffness,
        damping,
        nullspace_stiffness: float,
        nullspace_damping: float,
        q_nominal,
        R_OT: RotationMatrix | None = None,
    ):
        super().__init__()
        effort_limits = check_controller_plant(controller_plant)
        self._plant = controller_plant
        self._tool_frame = tool_frame
        joints = controller_plant.num_velocities()
        self._K = _gain_matrix(stiffness, "stiffness")
        self._D = _gain_matrix(damping, "damping")
        self._K_null = float(nullspace_stiffness)
        self._D_null = float(nullspace_damping)
        if not (self._K_null >= 0.0 and self._D_null >= 0.0):
            raise ValueError("nullspace_stiffness and nullspace_damping must be >= 0")
        self._q_nominal = as_vector(q_nominal, joints, "q_nominal")
        # None when T is aligned with O (skips a product per step).
        R_TO = (R_OT or RotationMatrix()).inverse().matrix()
        self._R_TO = None if np.array_equal(R_TO, np.eye(3)) else R_TO
        self._effort_limit = effort_limits
        self._lower_effort_limit = -effort_limits
        self._K_drake = _in_drake_order(self._K)
        self._D_drake = _in_drake_order(self._D)
        self._joints = joints
        self._world = controller_plant.world_frame()
        self._zeros = np.zeros(3)

        self._arm_state = self.DeclareVectorInputPort("arm_state", 2 * joints)
        self._desired_pose = self.DeclareAbstractInputPort(
            "desired_tool_pose", AbstractValue.Make(RigidTransform())
        )
        self._desired_velocity = self.DeclareVectorInputPort(
            "desired_tool_spatial_velocity", 6
        )
        self._desired_wrench = self.DeclareVectorInputPort("desired_wrench", 6)
        self._plant_context = declare_plant_context_cache(
            self, controller_plant, self._arm_state
        )
        reads = {
            self._plant_context.ticket(),
            self._desired_pose.ticket(),
            self._desired_velocity.ticket(),
            self._desired_wrench.ticket(),
        }
        self._joint_torques = self.DeclareVectorOutputPort(
            "joint_torques",
            joints,
            self._calc_joint_torques,
            prerequisites_of_calc=reads,
        )
        self._torque_saturated = self.DeclareVectorOutputPort(
            "torque_saturated",
            joints,
            self._calc_torque_saturated,
            prerequisites_of_calc={self._joint_torques.cache_entry().ticket()},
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

    def _calc_joint_torques(self, context, output: BasicVector):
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
        # The desired wrench from O into W, in Drake's (t; f) order.
        R_WO = R_WT if self._R_TO is None else R_WT @ self._R_TO
        F_W = rotated_to_drake_order(R_WO, self._desired_wrench.Eval(context))
        tau = impedance_torques(
            J,
            plant.CalcGravityGeneralizedForces(plant_context),
            F_W,
            error,
            error_rate,
            q=q,
            v=v,
            q_nominal=self._q_nominal,
            K=self._K_drake,
            D=self._D_drake,
            K_null=self._K_null,
            D_null=self._D_null,
        )
        np.maximum(tau, self._lower_effort_limit, out=tau)
        output.set_value(np.minimum(tau, self._effort_limit, out=tau))

    def _calc_torque_saturated(self, context, output: BasicVector):
        # A clipped torque sits exactly at its limit.
        torques = self._joint_torques.Eval(context)
        output.set_value((np.abs(torques) >= self._effort_limit) * 1.0)
