"""ObjectTrajectorySource: a desired object motion and the grasp frames on it.

Notation:
    W    world frame; O object frame (center of mass); G_i grasp frames.
    X_WO pose; V_WO_W = (w; v) spatial velocity and A_WO_W = (w_dot; a)
    spatial acceleration of O in W, expressed in W (Drake's order: rotational
    first), rad/s, m/s, rad/s^2, m/s^2.

The motion is a translation by ``displacement`` along a minimum-jerk profile
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 over [start, start + duration], with
the orientation held: zero velocity and acceleration at both ends, so the
feedforward wrench has no steps. A zero displacement holds the object at rest.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.argument_checks import as_vector


def minimum_jerk(time: float, start: float, duration: float) -> tuple:
    """(s, s_dot, s_ddot) of the minimum-jerk profile at ``time`` (s)."""
    tau = (time - start) / duration
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    s_dot = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    s_ddot = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
    return s, s_dot, s_ddot


class ObjectTrajectorySource(LeafSystem):
    """Desired object pose, velocity and acceleration, and per-grasp targets.

    .. pydrake_system::

        name: ObjectTrajectorySource
        output_ports:
        - object_pose
        - object_pose_vector
        - object_spatial_velocity
        - object_spatial_acceleration
        - grasp1_pose
        - grasp1_spatial_velocity
        - ...

    - ``object_pose``: RigidTransform X_WO (abstract).
    - ``object_pose_vector`` (7): X_WO as (quaternion w, x, y, z; p_WO m), the
      layout of a floating body's positions, for logging.
    - ``object_spatial_velocity`` (6): V_WO_W, (w; v).
    - ``object_spatial_acceleration`` (6): A_WO_W, (w_dot; a).
    - ``grasp<i>_pose``: RigidTransform X_WGi = X_WO X_OGi (abstract).
    - ``grasp<i>_spatial_velocity`` (6): V_WGi_W; with the orientation held
      it equals V_WO_W.

    Args:
        X_WO_start: object pose at t = 0.
        X_OGs: grasp frame poses in O (list of RigidTransform).
        displacement: translation (3,) in W, m; zeros: hold at rest.
        start, duration: the motion's start time and length, s.
    """

    def __init__(
        self,
        X_WO_start,
        X_OGs,
        displacement=(0.0, 0.0, 0.0),
        *,
        start: float = 0.0,
        duration: float = 1.0,
    ):
        super().__init__()
        self._X_WO_start = RigidTransform(X_WO_start)
        self._R_WO = self._X_WO_start.rotation()
        self._p_WO_start = self._X_WO_start.translation()
        self._X_OGs = [RigidTransform(X) for X in X_OGs]
        self._displacement = as_vector(displacement, 3, "displacement")
        if not (start >= 0.0 and duration > 0.0):
            raise ValueError(
                f"start must be >= 0 and duration > 0 s, got {start} and {duration}"
            )
        self._start, self._duration = float(start), float(duration)
        # A hold never changes: compute it once per context, not every step.
        moving = bool(np.any(self._displacement))
        depends = {self.time_ticket()} if moving else {self.nothing_ticket()}
        self._declare_object_ports(depends)
        self._declare_grasp_ports(depends)

    def _declare_object_ports(self, depends) -> None:
        self._object_pose = self.DeclareAbstractOutputPort(
            "object_pose",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_object_pose,
            prerequisites_of_calc=depends,
        )
        self._object_pose_vector = self.DeclareVectorOutputPort(
            "object_pose_vector",
            7,
            self._calc_object_pose_vector,
            prerequisites_of_calc=depends,
        )
        self._object_spatial_velocity = self.DeclareVectorOutputPort(
            "object_spatial_velocity",
            6,
            self._calc_object_spatial_velocity,
            prerequisites_of_calc=depends,
        )
        self._object_spatial_acceleration = self.DeclareVectorOutputPort(
            "object_spatial_acceleration",
            6,
            self._calc_object_spatial_acceleration,
            prerequisites_of_calc=depends,
        )

    def _declare_grasp_ports(self, depends) -> None:
        self._grasp_poses, self._grasp_velocities = [], []
        for index, X_OG in enumerate(self._X_OGs, start=1):
            # The orientation is held: X_WG(t) is X_WG(0) translated with O.
            X_WG_start = self._X_WO_start @ X_OG
            R_WG, p_WG_start = X_WG_start.rotation(), X_WG_start.translation()
            self._grasp_poses.append(
                self.DeclareAbstractOutputPort(
                    f"grasp{index}_pose",
                    lambda: AbstractValue.Make(RigidTransform()),
                    lambda context, value, R=R_WG, p=p_WG_start: value.set_value(
                        self._translated(R, p, context.get_time())
                    ),
                    prerequisites_of_calc=depends,
                )
            )
            # The orientation is held (w = 0): every grasp moves with O.
            self._grasp_velocities.append(
                self.DeclareVectorOutputPort(
                    f"grasp{index}_spatial_velocity",
                    6,
                    self._calc_object_spatial_velocity,
                    prerequisites_of_calc=depends,
                )
            )

    def get_output_port_object_pose(self):
        return self._object_pose

    def get_output_port_object_pose_vector(self):
        return self._object_pose_vector

    def get_output_port_object_spatial_velocity(self):
        return self._object_spatial_velocity

    def get_output_port_object_spatial_acceleration(self):
        return self._object_spatial_acceleration

    def get_output_port_grasp_pose(self, grasp: int):
        """Grasp ``grasp`` (0-based) pose output."""
        return self._grasp_poses[grasp]

    def get_output_port_grasp_spatial_velocity(self, grasp: int):
        return self._grasp_velocities[grasp]

    def _translated(self, R_WA, p_WA_start, time: float) -> RigidTransform:
        """X_WA at ``time`` of a frame A fixed on O, from its rotation R_WA
        (held) and its position p_WA_start (m) at t = 0."""
        s, _, _ = minimum_jerk(time, self._start, self._duration)
        return RigidTransform(R_WA, p_WA_start + s * self._displacement)

    def _X_WO(self, time: float) -> RigidTransform:
        return self._translated(self._R_WO, self._p_WO_start, time)

    def _translating(self, rate: float) -> np.ndarray:
        """(0; rate * displacement): a spatial velocity or acceleration."""
        motion = np.zeros(6)
        np.multiply(rate, self._displacement, out=motion[3:])
        return motion

    def _V_WO_W(self, time: float) -> np.ndarray:
        _, s_dot, _ = minimum_jerk(time, self._start, self._duration)
        return self._translating(s_dot)

    def _calc_object_pose(self, context, value):
        value.set_value(self._X_WO(context.get_time()))

    def _calc_object_pose_vector(self, context, output: BasicVector):
        X_WO = self._X_WO(context.get_time())
        output.set_value(
            np.concatenate((X_WO.rotation().ToQuaternion().wxyz(), X_WO.translation()))
        )

    def _calc_object_spatial_velocity(self, context, output: BasicVector):
        output.set_value(self._V_WO_W(context.get_time()))

    def _calc_object_spatial_acceleration(self, context, output: BasicVector):
        _, _, s_ddot = minimum_jerk(context.get_time(), self._start, self._duration)
        output.set_value(self._translating(s_ddot))
