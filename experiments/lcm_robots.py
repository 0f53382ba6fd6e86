"""``coopdrake robots``: the simulated plant behind Drake's driver messages.

Every plant step (``time_step``) it applies each arm's newest torque command
through a ``SimulatedTorqueDriver`` (the driver's own gravity compensation
added), and every ``status_period`` it publishes each arm's status (q, v,
applied torque; ``utime`` = simulated time in microseconds) and its wrist
F/T reading (``lcmt_force_torque``, in the tool frame T, after the
scenario's sensor model). A command older than ``command_timeout`` s of
simulated time, none yet, or a refused one (torques not finite, or not one
per joint), and the driver holds the arm (a joint hold
about where commands stopped; before the first command, about q0 with the
C++ baseline's feedforward, so the object does not fall). Paced at the wall
clock with ``realtime``; else as fast as it runs.

A command is refused (counted; the driver holds) when its torques are not
finite, not one per joint, or, with the driver's own gravity compensation,
beyond the model's effort limits: real drivers fault on those. A message
that does not decode is counted per channel and dropped. When the bus is
lost (``lcm_bus.BusLostError``) the arms hold and the run ends one command
timeout later: the command then exits 1, its log written.
"""

import functools
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams import signals
from coopdrake.diagrams.cooperative_plant import build_cooperative_plant
from coopdrake.diagrams.cooperative_stack import add_wrist_wrench_reading
from coopdrake.diagrams.joint_hold import HOLD_KD, HOLD_KP, holding_feedforward
from coopdrake.diagrams.signals import per_arm
from coopdrake.diagrams.stack import (
    arm_columns,
    create_stack_context,
    finish_stack,
    logged_signals,
    object_columns,
    wrench_columns,
)
from coopdrake.experiments.lcm_bus import BusLostError
from coopdrake.experiments.lcm_messages import (
    Inbox,
    arm_channels,
    decode_command,
    encode_status,
    encode_wrench,
)
from coopdrake.systems.controller_plant import check_controller_plant
from coopdrake.systems.simulated_torque_driver import SimulatedTorqueDriver

#: A command older than this (s of simulated time) and the driver holds.
COMMAND_TIMEOUT_S = 0.01
#: A command whose torque exceeds an effort limit by more than this
#: fraction of it is refused (round-off of the controller's own clip passes).
EFFORT_TOLERANCE = 1e-6


class RobotsStack:
    """The plant with one ``SimulatedTorqueDriver`` per arm.

    Inputs per arm: ``<arm>.torque_command`` (n, N·m), ``<arm>.command_active``
    (1). Outputs and logs: ``object.state``, ``<arm>.state``,
    ``<arm>.wrist_wrench`` ((f; t) at T, in T) and ``<arm>.joint_torques``
    (applied, N·m).
    """

    def __init__(self, scenario, *, meshcat=None):
        builder = DiagramBuilder()
        cooperative = build_cooperative_plant(builder, scenario)
        feedforward = holding_feedforward(cooperative, scenario)
        outputs = {
            signals.OBJECT_STATE: cooperative.plant.get_state_output_port(
                cooperative.object_body.model_instance()
            )
        }
        for index, (arm, channels) in enumerate(
            zip(cooperative.arms, arm_channels(scenario), strict=True)
        ):
            driver = builder.AddNamedSystem(
                f"{arm.name}.driver",
                SimulatedTorqueDriver(
                    arm.controller_plant,
                    arm.q0,
                    feedforward[index],
                    scenario.time_step,
                    kp=HOLD_KP,
                    kd=HOLD_KD,
                    compensates_gravity=channels.compensates_gravity,
                ),
            )
            state = cooperative.get_output_port_arm_state(index)
            builder.Connect(state, driver.get_input_port_arm_state())
            builder.Connect(
                driver.get_output_port_actuation(),
                cooperative.get_input_port_arm_actuation(index),
            )
            for port in ("torque_command", "command_active"):
                builder.ExportInput(driver.GetInputPort(port), f"{arm.name}.{port}")
            reading = add_wrist_wrench_reading(builder, scenario, cooperative, index)
            outputs[per_arm(arm.name, signals.ARM_STATE)] = state
            outputs[per_arm(arm.name, signals.WRIST_WRENCH)] = reading.in_T
            outputs[per_arm(arm.name, signals.JOINT_TORQUES)] = (
                driver.get_output_port_actuation()
            )
        self.diagram, self.logs, self.visualizer = finish_stack(
            builder, outputs, scenario, cooperative, meshcat, "robots"
        )
        self.cooperative = cooperative
        self.scenario = scenario

    def signal_columns(self) -> dict:
        columns = {
            key: object_columns()[key] for key in (signals.TIME, signals.OBJECT_STATE)
        }
        for name, value in arm_columns(self.cooperative.arms, "").items():
            if name.endswith((f".{signals.ARM_STATE}", f".{signals.JOINT_TORQUES}")):
                columns[name] = value
        for arm in self.cooperative.arms:
            columns[per_arm(arm.name, signals.WRIST_WRENCH)] = wrench_columns(
                "", "at T, in T"
            )
        return columns


class RobotsLoop:
    """The simulated arms on an LCM bus (module docstring).

    Args:
        bus: an ``lcm_bus.Bus``.
    """

    def __init__(
        self, scenario, bus, *, command_timeout=COMMAND_TIMEOUT_S, meshcat=None
    ):
        self.stack = RobotsStack(scenario, meshcat=meshcat)
        self.channels = arm_channels(scenario)
        self._bus, self._timeout = bus, command_timeout
        self.inbox = Inbox(
            bus,
            {c.command: functools.partial(decode_command, c.messages)
             for c in self.channels},
            time.perf_counter,
        )  # fmt: skip
        diagram = self.stack.diagram
        context = create_stack_context(diagram, scenario, self.stack.cooperative)
        self._simulator = Simulator(diagram, context)
        ApplySimulatorConfig(scenario.simulator_config, self._simulator)
        self._context = self._simulator.get_mutable_context()
        self._time_step = scenario.time_step
        self._used = {c.command: 0 for c in self.channels}
        self._commanded_at = {c.command: -np.inf for c in self.channels}
        self.active_steps = np.zeros(len(self.channels), dtype=int)
        self.rejected = np.zeros(len(self.channels), dtype=int)
        self._drivers = [
            (arm.controller_plant, arm.controller_plant.CreateDefaultContext(),
             check_controller_plant(arm.controller_plant))
            for arm in self.stack.cooperative.arms
        ]  # fmt: skip
        self.steps = 0
        self.bus_lost: tuple[float, str] | None = None
        self._next_status = [0.0] * len(self.channels)
        for c in self.channels:
            n = diagram.GetInputPort(f"{c.arm}.torque_command").size()
            diagram.GetInputPort(f"{c.arm}.torque_command").FixValue(
                self._context, np.zeros(n)
            )
            diagram.GetInputPort(f"{c.arm}.command_active").FixValue(
                self._context, [0.0]
            )
        if self.stack.visualizer is not None:
            self.stack.visualizer.StartRecording()
        self._simulator.Initialize()

    @property
    def time(self) -> float:
        return self._context.get_time()

    def publish_status(self) -> None:
        """Each arm's status and F/T reading, where its status period is due
        (nothing once the bus is lost)."""
        t = self.time
        for index, c in enumerate(self.channels):
            if t < self._next_status[index] - 1e-9:
                continue
            self._next_status[index] += c.status_period
            self._on_bus(functools.partial(self._publish_arm, c, int(round(t * 1e6))))

    def _publish_arm(self, c, utime: int) -> None:
        diagram, context = self.stack.diagram, self._context
        x = diagram.GetOutputPort(per_arm(c.arm, signals.ARM_STATE)).Eval(context)
        n = len(x) // 2
        tau = diagram.GetOutputPort(per_arm(c.arm, signals.JOINT_TORQUES)).Eval(context)
        wrench = diagram.GetOutputPort(per_arm(c.arm, signals.WRIST_WRENCH)).Eval(
            context
        )
        self._bus.publish(c.status, encode_status(c.messages, utime, x[:n], x[n:], tau))
        self._bus.publish(c.wrench, encode_wrench(utime, wrench))

    def _on_bus(self, action) -> None:
        """Runs ``action`` unless the bus is lost; records its loss."""
        if self.bus_lost is not None:
            return
        try:
            action()
        except BusLostError as error:
            self.bus_lost = (self.time, str(error))

    def step(self) -> None:
        """Applies the newest commands, advances one plant step and
        publishes what is due."""
        self._on_bus(self._bus.handle)
        diagram, context, t = self.stack.diagram, self._context, self.time
        for index, c in enumerate(self.channels):
            if self.inbox.count[c.command] != self._used[c.command]:
                self._used[c.command] = self.inbox.count[c.command]
                _, torque = self.inbox.value[c.command]
                if self._refused(index, torque):
                    self.rejected[index] += 1  # a driver faults: it holds instead
                else:
                    diagram.GetInputPort(f"{c.arm}.torque_command").FixValue(
                        context, torque
                    )
                    self._commanded_at[c.command] = t
            active = t - self._commanded_at[c.command] <= self._timeout + 1e-9
            diagram.GetInputPort(f"{c.arm}.command_active").FixValue(
                context, [1.0 if active else 0.0]
            )
            self.active_steps[index] += active
        self.steps += 1
        self._simulator.AdvanceTo(t + self._time_step)
        self.publish_status()

    def _refused(self, index: int, torque) -> bool:
        """Whether arm ``index``'s driver refuses ``torque`` (module
        docstring)."""
        plant, plant_context, effort = self._drivers[index]
        if len(torque) != len(effort) or not np.isfinite(torque).all():
            return True
        applied = np.asarray(torque, dtype=float)
        if self.channels[index].compensates_gravity:
            q = self.stack.diagram.GetOutputPort(
                per_arm(self.channels[index].arm, signals.ARM_STATE)
            ).Eval(self._context)[: len(effort)]
            plant.SetPositions(plant_context, q)
            applied = applied - plant.CalcGravityGeneralizedForces(plant_context)
        return bool(np.any(np.abs(applied) > effort * (1.0 + EFFORT_TOLERANCE)))

    def held_since_lost(self) -> bool:
        """Whether the bus is lost and every arm has held for a command
        timeout since."""
        return (
            self.bus_lost is not None
            and self.time >= self.bus_lost[0] + self._timeout + self._time_step
        )

    def log(self) -> dict:
        return logged_signals(self.stack.logs, self._context)

    def summary_fields(self) -> dict:
        """Per arm, the fraction of steps driven by a command (else held),
        the commands refused (non-finite, of the wrong size, beyond the
        effort limits); per channel the messages that did not decode; the
        bus's loss (time, s, and why), if it was lost."""
        steps = max(self.steps, 1)
        arms = [c.arm for c in self.channels]
        lost = self.bus_lost
        return {
            "commanded_fraction": {
                arm: float(active / steps)
                for arm, active in zip(arms, self.active_steps, strict=True)
            },
            "rejected_commands": dict(zip(arms, map(int, self.rejected), strict=True)),
            "rejected_messages": dict(self.inbox.rejected),
            "bus_lost": None
            if lost is None
            else {"simulated_time_s": lost[0], "why": lost[1]},
        }


def run_robots(loop: RobotsLoop, duration: float, *, realtime: bool, stop) -> float:
    """Steps ``loop`` to ``duration`` s (paced at the wall clock when
    ``realtime``), until a stop is requested (``stop.requested``), or until
    the arms have held for a command timeout after the bus was lost;
    returns the wall seconds taken."""
    start = time.perf_counter()
    loop.publish_status()
    while (
        loop.time < duration - 1e-9
        and stop.requested is None
        and not loop.held_since_lost()
    ):
        loop.step()
        if realtime:
            ahead = start + loop.time - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
    return time.perf_counter() - start
