"""GraspWrenchSensor: a wrist F/T sensor read from a weld joint's reaction force.

Notation:
    W    world frame.
    C    the sensor's child body: everything below the measuring plane (the
         sensor's tool side and the gripper), welded to the flange by the
         sensor joint; Jc is that joint's frame on C.
    T    tool frame on C, at the grasp point; coincides with G_i on the object.
    O    object frame (center of mass).
    Wrenches are (force; torque) in N and N·m.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.grasp import skew
from coopdrake.systems.wrench_convention import wrench_from_spatial_force


class GraspWrenchSensor(LeafSystem):
    """The wrench an arm applies to the object, from its wrist sensor joint.

    .. pydrake_system::

        name: GraspWrenchSensor
        input_ports:
        - reaction_forces
        - body_poses
        output_ports:
        - measured_wrench

    - ``reaction_forces``: the plant's ``reaction_forces`` output (one
      SpatialForce per joint: on the child body at Jc, expressed in Jc).
    - ``body_poses``: the plant's ``body_poses`` output.
    - ``measured_wrench`` (6): h_i = (f; t), the wrench the end effector
      applies to the object at T (= G_i), expressed in O: the same point,
      frame and order as the allocated wrench of ``allocate_wrench``.

    C's weight is compensated statically: C is in equilibrium under the
    flange's force on it (the reaction), its weight and the object's force,
    so h_i = reaction + m_C g, both shifted to T. C's inertial force under
    acceleration is not compensated (0.3 kg in our models: at 1 m/s^2 it is
    0.3 N); the measurement is exact at rest. A discrete plant reports zero
    reaction forces before its first step, so at t = 0 the output is only
    -m_C g.

    Args:
        plant: the finalized simulation MultibodyPlant.
        sensor_joint: the weld joint between flange and C.
        tool_frame: the frame T, attached to C.
        object_body: the object's body (its frame is O).
    """

    def __init__(self, plant, sensor_joint, tool_frame, object_body):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("plant must be finalized")
        child = sensor_joint.child_body()
        if tool_frame.body().index() != child.index():
            raise ValueError(
                f"tool_frame {tool_frame.name()} must be attached to the sensor's"
                f" child body {child.name()}"
            )
        self._joint_index = int(sensor_joint.index())
        self._child_index = int(child.index())
        self._object_index = int(object_body.index())
        X_CJc = sensor_joint.frame_on_child().GetFixedPoseInBodyFrame()
        self._R_CJc = X_CJc.rotation().matrix()
        self._p_CJc = X_CJc.translation()
        self._p_CT = tool_frame.GetFixedPoseInBodyFrame().translation()
        inertia = child.default_spatial_inertia()
        self._p_CCcm = inertia.get_com()
        self._weight_W = inertia.get_mass() * plant.gravity_field().gravity_vector()

        self._reaction_forces = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self._measured_wrench = self.DeclareVectorOutputPort(
            "measured_wrench",
            6,
            self._calc_measured_wrench,
            prerequisites_of_calc={
                self._reaction_forces.ticket(),
                self._body_poses.ticket(),
            },
        )

    def get_input_port_reaction_forces(self):
        return self._reaction_forces

    def get_input_port_body_poses(self):
        return self._body_poses

    def get_output_port_measured_wrench(self):
        return self._measured_wrench

    def _calc_measured_wrench(self, context, output: BasicVector):
        reaction_Jc = wrench_from_spatial_force(
            self._reaction_forces.Eval(context)[self._joint_index]
        )
        poses = self._body_poses.Eval(context)
        X_WC = poses[self._child_index]
        R_WC = X_WC.rotation().matrix()
        R_WJc = R_WC @ self._R_CJc
        f_W = R_WJc @ reaction_Jc[:3] + self._weight_W
        # Moments about T of the reaction (acting at Jc) and the weight.
        p_TJc_W = R_WC @ (self._p_CJc - self._p_CT)
        p_TCcm_W = R_WC @ (self._p_CCcm - self._p_CT)
        t_W = (
            R_WJc @ reaction_Jc[3:]
            + skew(p_TJc_W) @ (R_WJc @ reaction_Jc[:3])
            + skew(p_TCcm_W) @ self._weight_W
        )
        R_OW = poses[self._object_index].rotation().matrix().T
        output.set_value(np.concatenate((R_OW @ f_W, R_OW @ t_W)))
