"""``coopdrake control``: the control diagram behind Drake's driver messages.

The control side is built from the arms' and the object's own models
(``ControlStack``): no simulation plant, no inverse kinematics. Each cycle
starts when every arm has sent a new status: the statuses (q, v) and the
newest wrist F/T readings go into the control diagram
(``diagrams/control_diagram.py``; the first cycle's q are the postures the
controllers hold), the diagram is advanced to the arms' time, and each arm
is sent its torque command (``DriverTorqueCommand``:
clipped to the effort limits, plus the believed gravity torque for drivers
that compensate gravity themselves). The control clock is the drivers': t
= the newest status ``utime`` less the first one seen, so the trajectory
starts with the first cycle.

Safety: nothing is sent until every arm has reported a status and an F/T
reading (``StartupTimeoutError`` after ``startup_timeout`` s: exit 2, naming the
silent arms); when an arm's newest status is older than
``status_timeout`` s (wall clock), or a command cannot be computed or is
not finite (a status with NaN, say), commanding stops and the command
exits 1 (the drivers then hold); ``dry_run`` computes every command and
sends none; Ctrl-C or SIGTERM ends the loop after its last command (exit
130/143).

The cycle time (status received -> command sent, s) of every cycle is kept
and summarized (``CycleTimes.stats``).
"""

import contextlib
import gc
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams import signals
from coopdrake.diagrams.control_diagram import ControlDiagram, build_control_side
from coopdrake.diagrams.cooperative_plant import (
    make_controller_arms,
    parse_object_model,
)
from coopdrake.diagrams.cooperative_stack import ControlSideViews
from coopdrake.diagrams.signals import per_arm
from coopdrake.diagrams.stack import finish_stack, logged_signals
from coopdrake.experiments.lcm_messages import (
    Inbox,
    arm_channels,
    decode_status,
    decode_wrench,
    encode_command,
    handle_messages,
)
from coopdrake.systems.driver_torque_command import DriverTorqueCommand

#: The drivers expect a command every millisecond.
DRIVER_CYCLE_S = 1e-3


class StartupTimeoutError(Exception):
    """Some arm sent nothing before the start-up timeout (bad set-up)."""


class CommandingStoppedError(Exception):
    """Commanding stopped for safety (the drivers then hold)."""


class StaleStatusError(CommandingStoppedError):
    """An arm's status stopped arriving while commanding."""


class UnsafeCommandError(CommandingStoppedError):
    """A command could not be computed, or came out non-finite."""


@dataclass
class CycleTimes:
    """Seconds from the last status of a cycle received to its commands sent."""

    seconds: list = field(default_factory=list)

    def stats(self) -> dict:
        """mean, P99 and max (ms) and the fraction over the 1 ms cycle."""
        times = np.asarray(self.seconds) * 1e3
        if times.size == 0:
            return {"cycles": 0}
        return {
            "cycles": int(times.size),
            "mean_ms": float(times.mean()),
            "p99_ms": float(np.percentile(times, 99)),
            "max_ms": float(times.max()),
            "late_fraction": float(np.mean(times > DRIVER_CYCLE_S * 1e3)),
        }


@dataclass
class ControlStack(ControlSideViews):
    """The control side alone, as the LCM control process runs it: the
    control diagram (``ControlDiagram``) with a ``<arm>.torque_command``
    output per arm (``DriverTorqueCommand``) and its loggers. There is no
    plant (``cooperative`` None): ``object.state`` is logged from the first
    arm's kinematics."""

    diagram: object
    control: ControlDiagram
    scenario: object
    logs: dict
    visualizer: object | None = None
    cooperative: object | None = None

    def create_context(self):
        return self.diagram.CreateDefaultContext()


def build_control_stack(scenario) -> ControlStack:
    """The ``ControlStack`` of a resolved scenario, from the arms' and the
    object's own models: no simulation plant, no IK. The nominal postures
    are placeholders until the first statuses give them
    (``ControlDiagram.set_postures``)."""
    true_arms = make_controller_arms(scenario)
    control = build_control_side(
        scenario,
        true_arms,
        parse_object_model(scenario),
        [np.zeros(arm.plant.num_positions()) for arm in true_arms],
    )
    builder = DiagramBuilder()
    builder.AddSystem(control.diagram)
    for index, (arm, channels) in enumerate(
        zip(control.arms, arm_channels(scenario), strict=True)
    ):
        command = builder.AddNamedSystem(
            f"{arm.name}.driver_command",
            DriverTorqueCommand(arm.controller.plant, channels.compensates_gravity),
        )
        state_name = per_arm(arm.name, signals.ARM_STATE_INPUT)
        builder.ExportInput(control.get_input_port_arm_state(index), state_name)
        builder.ConnectInput(state_name, command.get_input_port_arm_state())
        builder.ExportInput(
            control.get_input_port_wrist_wrench(index),
            per_arm(arm.name, signals.WRIST_WRENCH_INPUT),
        )
        builder.Connect(
            control.get_output_port_joint_torques(index),
            command.get_input_port_joint_torques(),
        )
        builder.ExportOutput(
            command.get_output_port_torque_command(), f"{arm.name}.torque_command"
        )
    ports = {name: control.diagram.GetOutputPort(name) for name in control.signals}
    ports[signals.OBJECT_STATE] = control.diagram.GetOutputPort(
        signals.OBJECT_ESTIMATED_STATE
    )
    diagram, logs, _ = finish_stack(
        builder, ports, scenario, None, None, "control_process"
    )
    return ControlStack(diagram, control, scenario, logs)


class ControlLoop:
    """The control stack on an LCM bus (module docstring).

    Args:
        scenario: the resolved scenario.
        lcm: a ``DrakeLcm``; its subscriptions are handled by the caller.
        dry_run: compute every command, publish none.
        clock: wall clock (s), ``time.perf_counter``.
    """

    def __init__(
        self, scenario, lcm, *, dry_run: bool = False, clock=time.perf_counter
    ):
        self.stack = build_control_stack(scenario)
        self.channels = arm_channels(scenario)
        self._lcm, self._dry_run, self._clock = lcm, dry_run, clock
        self.inbox = Inbox(
            lcm,
            [c.status for c in self.channels] + [c.wrench for c in self.channels],
            clock,
        )
        self._simulator = Simulator(self.stack.diagram)
        ApplySimulatorConfig(scenario.simulator_config, self._simulator)
        self._context = self._simulator.get_mutable_context()
        diagram = self.stack.diagram
        self._state_ports = [
            diagram.GetInputPort(per_arm(c.arm, signals.ARM_STATE_INPUT))
            for c in self.channels
        ]
        self._wrench_ports = [
            diagram.GetInputPort(per_arm(c.arm, signals.WRIST_WRENCH_INPUT))
            for c in self.channels
        ]
        # Each input is fixed once and then written in place every cycle.
        self._fixed = [
            port.FixValue(self._context, np.zeros(port.size()))
            for pair in zip(self._state_ports, self._wrench_ports, strict=True)
            for port in pair
        ]
        self._inputs = [
            fixed.GetMutableData().get_mutable_value() for fixed in self._fixed
        ]
        self._command_ports = [
            diagram.GetOutputPort(f"{c.arm}.torque_command") for c in self.channels
        ]
        self._used = {c.status: 0 for c in self.channels}
        self._first_utime: list | None = None
        self.cycle_times = CycleTimes()
        self.commands_sent = 0

    @property
    def time(self) -> float:
        """The control clock, s (module docstring)."""
        return self._context.get_time()

    def silent_arms(self) -> list[str]:
        """Arms without both a status and an F/T reading yet."""
        count = self.inbox.count
        return [
            c.arm for c in self.channels if not (count[c.status] and count[c.wrench])
        ]

    def stale_arms(self, timeout: float) -> list[tuple[str, float]]:
        """(arm, age in s) of each arm whose newest status is older than
        ``timeout`` s of wall clock."""
        now = self._clock()
        ages = [(c.arm, now - self.inbox.arrival[c.status]) for c in self.channels]
        return [(arm, age) for arm, age in ages if age > timeout]

    def cycle(self) -> bool:
        """One control cycle if every arm has a new status; whether it ran."""
        inbox = self.inbox
        if any(inbox.count[c.status] == self._used[c.status] for c in self.channels):
            return False
        statuses = [
            decode_status(c.messages, inbox.data[c.status]) for c in self.channels
        ]
        utimes = [status[0] for status in statuses]
        if self._first_utime is None:
            self._first_utime = utimes
        t = max(u - u0 for u, u0 in zip(utimes, self._first_utime, strict=True)) * 1e-6
        if self.cycle_times.seconds and t > self.time:
            self._simulator.AdvanceTo(t)
        for index, (c, (_, q, v)) in enumerate(
            zip(self.channels, statuses, strict=True)
        ):
            x, wrench = self._checked_inputs(index, q, v)
            self._inputs[2 * index].SetFromVector(x)
            self._inputs[2 * index + 1].SetFromVector(wrench)
            self._used[c.status] = inbox.count[c.status]
        for fixed in self._fixed:
            fixed.GetMutableData()  # tells the dependents the values changed
        if not self.cycle_times.seconds:
            # The arms' configurations when commanding starts are the
            # postures the controllers hold in their null space.
            self.stack.control.set_postures(self._context, [q for _, q, _ in statuses])
            self._simulator.Initialize()
        torques = [self._checked_command(index) for index in range(len(statuses))]
        for c, torque, utime, (_, q, _) in zip(
            self.channels, torques, utimes, statuses, strict=True
        ):
            if not self._dry_run:
                self._lcm.Publish(
                    c.command, encode_command(c.messages, utime, torque, q)
                )
        self.commands_sent += 0 if self._dry_run else len(self.channels)
        received = max(inbox.arrival[c.status] for c in self.channels)
        self.cycle_times.seconds.append(self._clock() - received)
        return True

    def _checked_inputs(self, index: int, q, v):
        """Arm ``index``'s (q; v) and F/T reading, or UnsafeCommandError when
        they are not finite or not of the arm's size."""
        c = self.channels[index]
        x = np.concatenate((q, v))
        wrench = decode_wrench(self.inbox.data[c.wrench])
        if x.size != self._inputs[2 * index].size() or not (
            np.isfinite(x).all() and np.isfinite(wrench).all()
        ):
            raise UnsafeCommandError(
                f"{c.arm}: status or F/T reading not finite or of the wrong size"
                f" ({x.size} state values): stopped commanding"
            )
        return x, wrench

    def _checked_command(self, index: int):
        """Arm ``index``'s command, or UnsafeCommandError (nothing of this
        cycle is then sent)."""
        arm = self.channels[index].arm
        try:
            torque = self._command_ports[index].Eval(self._context)
        except (ValueError, RuntimeError) as error:
            raise UnsafeCommandError(f"{arm}: {error}: stopped commanding") from error
        if not np.isfinite(torque).all():
            raise UnsafeCommandError(
                f"{arm}: command not finite ({torque}): stopped commanding"
            )
        return torque

    def log(self) -> dict:
        """The logged signals (name -> (T, n) samples; ``time`` (T,), s)."""
        return logged_signals(self.stack.logs, self._context)


def wait_for_arms(
    loop: ControlLoop, lcm, timeout: float, guard: float = 0.0, clock=time.perf_counter
):
    """Handles messages until every arm has reported, and then until each
    has reported for ``guard`` s (kuka_driver aborts on a command within
    0.25 s of its first status); StartupTimeoutError naming the silent arms
    after ``timeout`` s."""
    deadline = clock() + timeout
    statuses = [c.status for c in loop.channels]
    while True:
        silent = loop.silent_arms()
        if not silent:
            heard_since = max(loop.inbox.first[status] for status in statuses)
            if clock() >= heard_since + guard:
                return
        elif clock() > deadline:
            names = ", ".join(
                f"{c.arm} (on {c.status} and {c.wrench})"
                for c in loop.channels
                if c.arm in silent
            )
            raise StartupTimeoutError(f"no status within {timeout:g} s from {names}")
        handle_messages(lcm, 10)


@contextlib.contextmanager
def gc_paused():
    """Collects once, then keeps Python's garbage collector off (its pauses
    would make cycles late) until the block ends. Enter it before the first
    command, so that the one collection delays none."""
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()


def command_until(loop: ControlLoop, lcm, duration: float, status_timeout: float, stop):
    """Cycles until the control clock reaches ``duration`` s or ``stop()``;
    StaleStatusError when an arm's status is older than ``status_timeout``
    s."""
    while loop.time < duration and not stop():
        handle_messages(lcm, 1)
        loop.cycle()
        stale = loop.stale_arms(status_timeout)
        if stale:
            arm, age = stale[0]
            raise StaleStatusError(
                f"{arm}: newest status {age:.3f} s old (limit"
                f" {status_timeout:g} s): stopped commanding"
            )
