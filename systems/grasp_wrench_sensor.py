"""GraspWrenchSensor: a wrist F/T sensor read from a weld joint's reaction force.

Notation:
    W    world frame.
    C    the sensor's child body: everything below the measuring plane (the
         sensor's tool side and the gripper), welded to the flange by the
         sensor joint; Jc is that joint's frame on C. Bodies welded below C
         (a hand's fingers, a massless tool-point link) move with it: C is
         then their rigid assembly, in C's body frame.
    T    tool frame on that assembly, at the grasp point; coincides with G_i
         on the object.
    O    object frame (center of mass).
    Wrenches are (force; torque) in N and N·m.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.grasp import skew
from coopdrake.systems.wrench_convention import acting_on_drake_order


def rigid_assembly(plant, body) -> list:
    """``body`` and every body welded below it (through weld joints only)."""
    assembly, indices = [body], {body.index()}
    welds = [
        plant.get_joint(index)
        for index in plant.GetJointIndices()
        if plant.get_joint(index).type_name() == "weld"
    ]
    grown = True
    while grown:
        grown = False
        for joint in welds:
            child = joint.child_body()
            if joint.parent_body().index() in indices and child.index() not in indices:
                assembly.append(child)
                indices.add(child.index())
                grown = True
    return assembly


def _tool_and_inertia_in_C(plant, child, tool_frame, assembly):
    """p_CT (m) and the assembly's spatial inertia about C's origin, in C.

    One body (T on C): read off the model; an assembly of welded bodies:
    from the plant's default context (welds do not move)."""
    if len(assembly) == 1:
        p_CT = tool_frame.GetFixedPoseInBodyFrame().translation()
        return p_CT, child.default_spatial_inertia()
    context = plant.CreateDefaultContext()
    C = child.body_frame()
    p_CT = plant.CalcRelativeTransform(context, C, tool_frame).translation()
    inertia = plant.CalcSpatialInertia(context, C, [body.index() for body in assembly])
    return p_CT, inertia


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
        assembly = rigid_assembly(plant, child)
        if tool_frame.body().index() not in {body.index() for body in assembly}:
            raise ValueError(
                f"tool_frame {tool_frame.name()} must be attached to the sensor's"
                f" child body {child.name()} or a body welded below it"
            )
        # The reaction_forces port lists the joints by ordinal (indices of
        # removed joints leave gaps).
        self._joint_index = list(plant.GetJointIndices()).index(sensor_joint.index())
        self._child_index = int(child.index())
        self._object_index = int(object_body.index())
        X_CJc = sensor_joint.frame_on_child().GetFixedPoseInBodyFrame()
        R_CJc = X_CJc.rotation().matrix()
        p_CT, inertia = _tool_and_inertia_in_C(plant, child, tool_frame, assembly)
        p_TJc_C = X_CJc.translation() - p_CT
        # The reaction (f; t) at Jc in Jc as a wrench at T in C:
        # f_C = R_CJc f, t_C = R_CJc t + p_TJc_C x f_C.
        shift_to_T = np.zeros((6, 6))
        shift_to_T[:3, :3] = R_CJc
        shift_to_T[3:, :3] = skew(p_TJc_C) @ R_CJc
        shift_to_T[3:, 3:] = R_CJc
        self._reaction_to_T = acting_on_drake_order(shift_to_T)
        self._p_TCcm_C = inertia.get_com() - p_CT
        self._weight_W = inertia.get_mass() * plant.gravity_field().gravity_vector()
        # p x weight = -weight x p.
        self._weight_moment_W = -skew(self._weight_W)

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
        F_Jc = self._reaction_forces.Eval(context)[self._joint_index].get_coeffs()
        poses = self._body_poses.Eval(context)
        R_WC = poses[self._child_index].rotation().matrix()
        R_OW = poses[self._object_index].rotation().matrix().T
        # Rows f and t of the reaction at T, then rotated from C into O.
        h_O = (self._reaction_to_T @ F_Jc).reshape(2, 3) @ (R_OW @ R_WC).T
        # C's weight, acting at its center of mass, moved to T.
        h_O[0] += R_OW @ self._weight_W
        h_O[1] += R_OW @ (self._weight_moment_W @ (R_WC @ self._p_TCcm_C))
        output.set_value(h_O.ravel())
