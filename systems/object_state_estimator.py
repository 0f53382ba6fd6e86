"""ObjectStateEstimator: the object's state as one arm's kinematics see it.

A control process on real arms has no object pose from the plant. With a
rigid grasp the object moves with the tool: X_WO = X_WT X_TO, and its
spatial velocity is the tool's shifted from T to O.

Notation: W world, T the arm's tool frame (= its grasp frame G), O the
object frame at its center of mass. X_TO is believed (the grasp as the
controllers know it); X_WT comes from the arm's controller plant at the
measured joint state.
"""

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.controller_plant import declare_plant_context_cache


def object_state_from_tool(X_WT: RigidTransform, V_WT_W, X_TO: RigidTransform):
    """The 13-vector object state (q_WO (w, x, y, z); p_WO (m, in W); w_WO
    (rad/s, in W); v_WO (m/s, in W)) of an object welded to a tool at pose
    X_WT moving with spatial velocity V_WT_W = (w; v) of T's origin, in W."""
    X_WO = X_WT @ X_TO
    w_W, v_WTo_W = np.asarray(V_WT_W[:3]), np.asarray(V_WT_W[3:])
    p_TO_W = X_WT.rotation().multiply(X_TO.translation())
    v_WO_W = v_WTo_W + np.cross(w_W, p_TO_W)
    return np.concatenate(
        (X_WO.rotation().ToQuaternion().wxyz(), X_WO.translation(), w_W, v_WO_W)
    )


class ObjectStateEstimator(LeafSystem):
    """The object's state from one arm's measured joint state.

    .. pydrake_system::

        name: ObjectStateEstimator
        input_ports:
        - arm_state
        output_ports:
        - object_state

    - ``arm_state`` (2n): (q; v) of the arm, rad and rad/s.
    - ``object_state`` (13): as ``object_state_from_tool``; the layout of
      the plant's free-body state, so the same checks read either.

    Args:
        controller_plant: the arm alone, welded at its (believed) base.
        tool_frame: T in ``controller_plant``.
        X_TO: the object's pose in T (believed), m.
    """

    def __init__(self, controller_plant, tool_frame, X_TO: RigidTransform):
        super().__init__()
        self._plant = controller_plant
        self._tool_frame = tool_frame
        self._X_TO = X_TO
        n = controller_plant.num_positions()
        state = self.DeclareVectorInputPort("arm_state", 2 * n)
        self._plant_context = declare_plant_context_cache(self, controller_plant, state)
        self.DeclareVectorOutputPort(
            "object_state",
            BasicVector(13),
            self._calc_object_state,
            {self._plant_context.ticket()},
        )

    def get_input_port_arm_state(self):
        return self.get_input_port(0)

    def get_output_port_object_state(self):
        return self.get_output_port(0)

    def _calc_object_state(self, context, output: BasicVector):
        plant, T = self._plant, self._tool_frame
        plant_context = self._plant_context.Eval(context)
        world = plant.world_frame()
        X_WT = plant.CalcRelativeTransform(plant_context, world, T)
        J_WT_W = plant.CalcJacobianSpatialVelocity(
            plant_context,
            JacobianWrtVariable.kV,
            T,
            np.zeros(3),
            world,
            world,
        )
        V_WT_W = J_WT_W @ plant.GetVelocities(plant_context)
        output.set_value(object_state_from_tool(X_WT, V_WT_W, self._X_TO))
