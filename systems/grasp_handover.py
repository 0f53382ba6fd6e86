"""GraspHandover: the fingertips take the object over from a support.

Notation: O object frame (center of mass), W world; forces in N, (f; t)
wrenches in N and N·m.

A point-contact grasp starts with the object resting on a support and the
fingertips just touching it. Over ``duration`` seconds a minimum-jerk ramp
r(t) goes from 0 to 1; the fingertips apply r(t) times their allocated
forces (moving and hold parts alike, so every contact's friction usage stays
what it will be), and the support carries the rest of the weight,
(1 - r(t)) m g, upward at the center of mass. At r = 1 the support is gone.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.grasp import cross
from coopdrake.systems.object_trajectory_source import minimum_jerk


def handover_ramp(time: float, duration: float) -> float:
    """r(t) in [0, 1]: the share of the load the fingertips carry."""
    return minimum_jerk(time, 0.0, duration)[0]


class GraspHandover(LeafSystem):
    """Ramps the contact forces in and the support force out.

    .. pydrake_system::

        name: GraspHandover
        input_ports:
        - contact_forces
        output_ports:
        - contact1_desired_wrench
        - ...
        - support_force

    - ``contact_forces`` (3N): the allocated f_i, in O, N.
    - ``contact<i>_desired_wrench`` (6): (r(t) f_i; p_TC_i x r(t) f_i) in O,
      the wrench arm i should apply at its tool frame T (the fingertip's
      center) so that the force acts at the contact point C_i with no
      moment there (a point contact carries none): without that moment the
      friction force would roll the fingertip.
    - ``support_force``: a list with one ExternallyAppliedSpatialForce on the
      object at its center of mass, (1 - r(t)) m g upward, in W.

    Args:
        count: number of contacts N.
        p_TCs_O: from each tool frame to its contact point, (N, 3), m, in O.
        object_body_index: the object's BodyIndex in the plant.
        weight: m g (N), > 0.
        duration: ramp length (s), > 0.
    """

    def __init__(
        self, count: int, p_TCs_O, object_body_index, weight: float, duration: float
    ):
        super().__init__()
        self._levers = np.asarray(p_TCs_O, dtype=float).reshape(count, 3)
        if not (weight > 0.0 and duration > 0.0):
            raise ValueError(
                f"weight and duration must be > 0, got {weight} N and {duration} s"
            )
        self._weight, self._duration = float(weight), float(duration)
        self._object_body_index = object_body_index
        self._contact_forces = self.DeclareVectorInputPort("contact_forces", 3 * count)
        reads = {self.time_ticket(), self._contact_forces.ticket()}
        self._desired_wrenches = [
            self.DeclareVectorOutputPort(
                f"contact{index + 1}_desired_wrench",
                6,
                lambda context, output, index=index: self._calc_wrench(
                    context, output, index
                ),
                prerequisites_of_calc=reads,
            )
            for index in range(count)
        ]
        self._support_force = self.DeclareAbstractOutputPort(
            "support_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_support_force,
            prerequisites_of_calc={self.time_ticket()},
        )

    def get_input_port_contact_forces(self):
        return self._contact_forces

    def get_output_port_desired_wrench(self, contact: int):
        """Contact ``contact`` (0-based)."""
        return self._desired_wrenches[contact]

    def get_output_port_support_force(self):
        return self._support_force

    def _calc_wrench(self, context, output: BasicVector, index: int):
        ramp = handover_ramp(context.get_time(), self._duration)
        force = ramp * self._contact_forces.Eval(context)[3 * index : 3 * index + 3]
        output.set_value(np.concatenate((force, cross(self._levers[index], force))))

    def _calc_support_force(self, context, value):
        ramp = handover_ramp(context.get_time(), self._duration)
        support = ExternallyAppliedSpatialForce()
        support.body_index = self._object_body_index
        support.p_BoBq_B = np.zeros(3)
        support.F_Bq_W = SpatialForce(
            np.zeros(3), np.array([0.0, 0.0, (1.0 - ramp) * self._weight])
        )
        value.set_value([support])
