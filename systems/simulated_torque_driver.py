"""SimulatedTorqueDriver: a torque-mode arm driver, as the simulated robots
process runs it.

While commands arrive (``command_active`` = 1) the driver applies

    tau = clip(tau_cmd - tau_g(q))          (eq. of driver_torque_command)

adding its own gravity compensation (-tau_g) to the command when it
compensates gravity, as the iiwa's and the Panda's torque modes do. Before
the first command, and whenever commands stop, it holds the arm as a driver
does: a joint hold about the configuration where commands stopped,

    tau = clip(tau_hold + kp (q_hold - q) - kd v),

with tau_hold the last torque applied (at start: the ``initial_torque``
given, e.g. the C++ baseline's feedforward at q0). (q_hold, tau_hold) is
the discrete state, updated every ``period`` while commands arrive.

Units: rad, rad/s, N·m, N·m/rad, N·m·s/rad, s.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from coopdrake.systems.controller_plant import (
    check_controller_plant,
    declare_plant_context_cache,
)


def driver_torque(
    tau_cmd, tau_g, effort_limits, compensates_gravity: bool
) -> np.ndarray:
    """tau (n,), N·m: what the driver applies for the command tau_cmd."""
    tau = np.asarray(tau_cmd, dtype=float)
    if compensates_gravity:
        tau = tau - tau_g
    return np.clip(tau, -effort_limits, effort_limits)


def hold_torque(tau_hold, q_hold, q, v, kp: float, kd: float, effort_limits):
    """tau (n,), N·m, of the joint hold about q_hold (module docstring)."""
    tau = tau_hold + kp * (q_hold - q) - kd * v
    return np.clip(tau, -effort_limits, effort_limits)


class SimulatedTorqueDriver(LeafSystem):
    """One arm's torque-mode driver.

    .. pydrake_system::

        name: SimulatedTorqueDriver
        input_ports:
        - arm_state
        - torque_command
        - command_active
        output_ports:
        - actuation

    - ``arm_state`` (2n): (q; v) of the simulated arm, rad and rad/s.
    - ``torque_command`` (n): the last command received, N·m.
    - ``command_active`` (1): 1 while commands arrive, 0 to hold.
    - ``actuation`` (n): the joint torque applied, N·m.

    Args:
        controller_plant: the arm alone (the true model), finalized.
        q0 (n,): the configuration held until the first command, rad.
        initial_torque (n,): the torque held with it, N·m.
        period: the driver's cycle (the plant's step), s.
        kp, kd: the hold's joint gains.
        compensates_gravity: as ``DriverTorqueCommand``.
    """

    def __init__(
        self,
        controller_plant,
        q0,
        initial_torque,
        period: float,
        *,
        kp: float,
        kd: float,
        compensates_gravity: bool = True,
    ):
        super().__init__()
        self._plant = controller_plant
        self._effort_limits = check_controller_plant(controller_plant)
        self._compensates_gravity = compensates_gravity
        self._kp, self._kd = float(kp), float(kd)
        n = controller_plant.num_positions()
        self._n = n
        state = self.DeclareVectorInputPort("arm_state", 2 * n)
        self.DeclareVectorInputPort("torque_command", n)
        self.DeclareVectorInputPort("command_active", 1)
        self._plant_context = declare_plant_context_cache(self, controller_plant, state)
        self._hold = self.DeclareDiscreteState(
            np.concatenate((np.asarray(q0, dtype=float), initial_torque))
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_hold)
        self.DeclareVectorOutputPort("actuation", BasicVector(n), self._calc_actuation)

    def get_input_port_arm_state(self):
        return self.get_input_port(0)

    def get_input_port_torque_command(self):
        return self.get_input_port(1)

    def get_input_port_command_active(self):
        return self.get_input_port(2)

    def get_output_port_actuation(self):
        return self.get_output_port(0)

    def _torque(self, context) -> np.ndarray:
        n = self._n
        x = self.get_input_port_arm_state().Eval(context)
        if self.get_input_port_command_active().Eval(context)[0] > 0.5:
            tau_g = 0.0
            if self._compensates_gravity:
                tau_g = self._plant.CalcGravityGeneralizedForces(
                    self._plant_context.Eval(context)
                )
            tau_cmd = self.get_input_port_torque_command().Eval(context)
            return driver_torque(
                tau_cmd, tau_g, self._effort_limits, self._compensates_gravity
            )
        hold = context.get_discrete_state(self._hold).value()
        return hold_torque(
            hold[n:], hold[:n], x[:n], x[n:], self._kp, self._kd, self._effort_limits
        )

    def _update_hold(self, context, discrete_state):
        if self.get_input_port_command_active().Eval(context)[0] > 0.5:
            # The torque the plant's step applies (a cache hit).
            tau = self.get_output_port_actuation().Eval(context)
            q = self.get_input_port_arm_state().Eval(context)[: self._n]
            discrete_state.set_value(self._hold, np.concatenate((q, tau)))

    def _calc_actuation(self, context, output: BasicVector):
        output.set_value(self._torque(context))
