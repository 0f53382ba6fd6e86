"""DriverTorqueCommand: the torque a torque-mode arm driver is sent.

The iiwa's torque mode (FRI, as drake-iiwa-driver runs it) and the Panda's
(libfranka, drake-franka-driver ``--control_mode=torque``) add the robot's
own gravity compensation to the torque they are sent. The control stack
computes the whole joint torque tau, its own gravity compensation included
(``impedance_controller``: tau = ... - tau_g(q)). So the driver is sent

    tau_cmd = tau + tau_g(q)                       (compensating driver)
    tau_cmd = tau                                  (a driver that does not)

with tau_g(q) the gravity generalized forces of the believed arm model:
the robot then applies tau_cmd - tau_g,robot(q) = tau when both models
agree. tau is clipped to the effort limits first, so the robot's total
torque never exceeds them. Units: N·m, rad.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.controller_plant import (
    check_controller_plant,
    declare_plant_context_cache,
)


def driver_command(tau, tau_g, effort_limits, compensates_gravity: bool):
    """tau_cmd (n,), N·m: tau clipped to +-effort_limits, plus tau_g when
    the driver compensates gravity itself (module docstring)."""
    clipped = np.clip(np.asarray(tau, dtype=float), -effort_limits, effort_limits)
    return clipped + tau_g if compensates_gravity else clipped


class DriverTorqueCommand(LeafSystem):
    """The command a torque-mode driver is sent for joint torques tau.

    .. pydrake_system::

        name: DriverTorqueCommand
        input_ports:
        - arm_state
        - joint_torques
        output_ports:
        - torque_command

    - ``arm_state`` (2n): (q; v), rad and rad/s.
    - ``joint_torques`` (n): tau, the whole joint torque, N·m.
    - ``torque_command`` (n): ``driver_command``, N·m.

    Args:
        controller_plant: the arm alone (the believed model), finalized.
        compensates_gravity: whether the driver adds its own gravity
            compensation (the iiwa's and the Panda's torque modes do).
    """

    def __init__(self, controller_plant, compensates_gravity: bool = True):
        super().__init__()
        self._plant = controller_plant
        self._effort_limits = check_controller_plant(controller_plant)
        self._compensates_gravity = compensates_gravity
        n = controller_plant.num_positions()
        state = self.DeclareVectorInputPort("arm_state", 2 * n)
        self.DeclareVectorInputPort("joint_torques", n)
        self._plant_context = declare_plant_context_cache(self, controller_plant, state)
        self.DeclareVectorOutputPort(
            "torque_command", BasicVector(n), self._calc_command
        )

    def get_input_port_arm_state(self):
        return self.get_input_port(0)

    def get_input_port_joint_torques(self):
        return self.get_input_port(1)

    def get_output_port_torque_command(self):
        return self.get_output_port(0)

    def _calc_command(self, context, output: BasicVector):
        tau_g = None  # read only by a driver that compensates gravity
        if self._compensates_gravity:
            tau_g = self._plant.CalcGravityGeneralizedForces(
                self._plant_context.Eval(context)
            )
        tau = self.get_input_port_joint_torques().Eval(context)
        output.set_value(
            driver_command(tau, tau_g, self._effort_limits, self._compensates_gravity)
        )
