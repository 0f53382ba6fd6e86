"""ObjectInverseDynamics: the object wrench that realises a desired motion.

Notation:
    W    world frame; O object frame at the center of mass.
    m    object mass, kg; I_OO_O its rotational inertia about O in O, kg m^2.
    g_W  gravity, m/s^2 (default (0, 0, -9.81), the paper's g).
    X_WO, V_WO_W = (w; v), A_WO_W = (w_dot; a): pose, spatial velocity and
         acceleration (Drake's order, rotational first).
    F_O  = (f; t): the wrench the arms must apply at O, expressed in O, N and
         N·m -- the input of the static allocation (eq. 1).
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.argument_checks import (
    as_float_array,
    as_square_matrix,
    as_vector,
)
from coopdrake.systems.grasp import cross
from coopdrake.systems.wrench_convention import in_wrench_order

#: The paper's gravity (m/s^2), along -z of W.
STANDARD_GRAVITY_W = np.array([0.0, 0.0, -9.81])


def object_wrench(mass, I_OO_O, R_WO, w_WO_W, w_dot_WO_W, a_WO_W, g_W) -> np.ndarray:
    """F_O = (m R_OW (a - g); I w_dot + w x I w), Newton-Euler at O, in O."""
    R_OW = np.asarray(R_WO).T
    w_O = R_OW @ w_WO_W
    force = mass * (R_OW @ (a_WO_W - g_W))
    torque = I_OO_O @ (R_OW @ w_dot_WO_W) + cross(w_O, I_OO_O @ w_O)
    return np.concatenate((force, torque))


#: Within this angle of pi (rad) the log map reads the axis from R's
#: symmetric part (accurate to about delta^2 / 4 at pi - delta) rather than
#: from vee(R - R^T) (to about eps / delta): the two meet near 1e-5 rad,
#: both to ~3e-11.
NEAR_HALF_TURN = 1e-5


def rotation_vector(R) -> np.ndarray:
    """theta * axis of the rotation matrix R (3x3), rad; theta in [0, pi].

    By the log map: vee(R - R^T) theta / (2 sin theta), with the series
    1/2 + theta^2 / 12 near 0 and the symmetric part near pi.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R).tolist()
    vee = np.array((r21 - r12, r02 - r20, r10 - r01))
    cosine = 0.5 * (r00 + r11 + r22 - 1.0)
    # atan2 of sin theta = |vee| / 2 and cos theta: acos(cosine) loses
    # digits toward pi (4e-8 rad at pi - 1e-4 rad, measured).
    sine = 0.5 * math.sqrt(float(vee @ vee))
    theta = math.atan2(sine, cosine)
    if theta < 1e-4:
        return (0.5 + theta * theta / 12.0) * vee
    if theta < math.pi - NEAR_HALF_TURN:
        return (theta / (2.0 * sine)) * vee
    # Near pi vee vanishes: the axis comes from the symmetric part (to about
    # (1 + cos theta) / 2), its sign from vee.
    R = np.asarray(R)
    B = (R + R.T) / 4.0 + np.eye(3) / 2.0  # (1 + cos) I / 2 + (1 - cos) a a^T / 2
    axis = B[np.argmax(np.diag(B))]
    axis = axis / np.linalg.norm(axis)
    if axis @ vee < 0.0:
        axis = -axis
    return theta * axis


def pose_error(X_WA_desired: RigidTransform, X_WA: RigidTransform) -> np.ndarray:
    """(p_desired - p; theta * axis of R_desired R^T), in W: m and rad."""
    R = X_WA.rotation().matrix()
    return np.concatenate(
        (
            X_WA_desired.translation() - X_WA.translation(),
            rotation_vector(X_WA_desired.rotation().matrix() @ R.T),
        )
    )


class ObjectInverseDynamics(LeafSystem):
    """The desired object wrench from the desired object motion.

    .. pydrake_system::

        name: ObjectInverseDynamics
        input_ports:
        - desired_pose
        - desired_spatial_velocity
        - desired_spatial_acceleration
        - measured_pose (optional)
        - measured_spatial_velocity (optional)
        output_ports:
        - desired_object_wrench

    - ``desired_pose``: RigidTransform X_WO (abstract).
    - ``desired_spatial_velocity`` (6): V_WO_W, (w; v), rad/s and m/s.
    - ``desired_spatial_acceleration`` (6): A_WO_W, (w_dot; a).
    - ``measured_pose`` and ``measured_spatial_velocity``: the object's
      actual motion, read only when the object-level impedance gains are
      non-zero; then it adds K_o e + D_o e_dot (in W, e = (position; angle-
      axis) error, e_dot = (v; w) error) to F, and F is expressed in the
      measured O.
    - ``desired_object_wrench`` (6): F_O = (f; t) at O, expressed in O:
      f = m R_OW (a - g), t = I w_dot + w x I w (plus the impedance term).

    Args:
        mass: object mass (kg), e.g. from the plant's model.
        I_OO_O: rotational inertia about O, in O (3x3, kg m^2).
        gravity_W: gravity vector (m/s^2).
        stiffness, damping: object-level impedance (6,), (translation;
            rotation): N/m and N·m/rad, N·s/m and N·m·s/rad; None: none.
    """

    def __init__(
        self,
        mass,
        I_OO_O,
        *,
        gravity_W=STANDARD_GRAVITY_W,
        stiffness=None,
        damping=None,
    ):
        super().__init__()
        self._mass = float(as_float_array(mass, "mass"))
        if not self._mass > 0.0:
            raise ValueError(f"mass must be > 0 kg, got {self._mass}")
        self._I_OO_O = as_square_matrix(I_OO_O, 3, "I_OO_O")
        self._g_W = as_vector(gravity_W, 3, "gravity_W")
        self._K = (
            np.zeros(6) if stiffness is None else as_vector(stiffness, 6, "stiffness")
        )
        self._D = np.zeros(6) if damping is None else as_vector(damping, 6, "damping")
        if (self._K < 0).any() or (self._D < 0).any():
            raise ValueError("stiffness and damping must be >= 0")
        self._uses_measurement = bool(np.any(self._K) or np.any(self._D))

        pose_model = AbstractValue.Make(RigidTransform())
        self._desired_pose = self.DeclareAbstractInputPort("desired_pose", pose_model)
        self._desired_velocity = self.DeclareVectorInputPort(
            "desired_spatial_velocity", 6
        )
        self._desired_acceleration = self.DeclareVectorInputPort(
            "desired_spatial_acceleration", 6
        )
        self._measured_pose = self.DeclareAbstractInputPort("measured_pose", pose_model)
        self._measured_velocity = self.DeclareVectorInputPort(
            "measured_spatial_velocity", 6
        )
        reads = {
            self._desired_pose.ticket(),
            self._desired_velocity.ticket(),
            self._desired_acceleration.ticket(),
        }
        if self._uses_measurement:
            reads |= {self._measured_pose.ticket(), self._measured_velocity.ticket()}
        self._desired_object_wrench = self.DeclareVectorOutputPort(
            "desired_object_wrench",
            6,
            self._calc_desired_object_wrench,
            prerequisites_of_calc=reads,
        )

    def get_input_port_desired_pose(self):
        return self._desired_pose

    def get_input_port_desired_spatial_velocity(self):
        return self._desired_velocity

    def get_input_port_desired_spatial_acceleration(self):
        return self._desired_acceleration

    def get_input_port_measured_pose(self):
        return self._measured_pose

    def get_input_port_measured_spatial_velocity(self):
        return self._measured_velocity

    def get_output_port_desired_object_wrench(self):
        return self._desired_object_wrench

    def _calc_desired_object_wrench(self, context, output: BasicVector):
        X_WO_desired = self._desired_pose.Eval(context)
        V = self._desired_velocity.Eval(context)
        A = self._desired_acceleration.Eval(context)
        R_WO = X_WO_desired.rotation().matrix()
        F_O = object_wrench(
            self._mass, self._I_OO_O, R_WO, V[:3], A[:3], A[3:], self._g_W
        )
        if self._uses_measurement:
            X_WO = self._measured_pose.Eval(context)
            V_measured = self._measured_velocity.Eval(context)
            error = pose_error(X_WO_desired, X_WO)
            error_rate = in_wrench_order(V) - in_wrench_order(V_measured)
            F_W = self._K * error + self._D * error_rate
            R_OW = X_WO.rotation().matrix().T
            # Re-express the feedforward in the measured O too.
            R_OOd = R_OW @ R_WO
            F_O = np.concatenate(
                (R_OOd @ F_O[:3] + R_OW @ F_W[:3], R_OOd @ F_O[3:] + R_OW @ F_W[3:])
            )
        output.set_value(F_O)
