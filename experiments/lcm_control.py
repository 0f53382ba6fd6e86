"""``coopdrake control``: the control diagram behind Drake's driver messages.

The control side is built from the arms' and the object's own models
(``ControlStack``): no simulation plant, no inverse kinematics. Each cycle
starts when every arm has sent a new status: the statuses (q, v) and the
newest wrist F/T readings go into the control diagram
(``diagrams/control_diagram.py``; the first cycle's q are the postures the
controllers hold), the diagram is advanced to the arms' time in steps of at
most one control period, and each arm is sent its torque command
(``DriverTorqueCommand``: clipped to the effort limits, plus the believed
gravity torque for drivers that compensate gravity themselves). The control
clock is the drivers': t = the newest status ``utime`` less the first one
seen, each arm's steps checked (``lcm_safety.StatusClock``), so the
trajectory starts with the first cycle.

Safety (``lcm_safety``): nothing is sent until every arm has reported a
status and an F/T reading, and for the start guard after that, while no
other controller commands the arms' channels; commanding stops (exit 1, the
log written, the drivers hold) on a stale status, a status clock fault, a
command that this process did not send, a pose off its command, an arm
clipped too long, a status or command that is not finite, or the bus lost.
``dry_run`` computes every command and sends none; Ctrl-C or SIGTERM ends
the loop after its last command (exit 130/143).

The cycle time (status received -> command sent, s) of every cycle is kept
and summarized (``CycleTimes.stats``).
"""

import contextlib
import functools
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
    DROP,
    Inbox,
    arm_channels,
    decode_status,
    decode_wrench,
    encode_command,
)
from coopdrake.experiments.lcm_safety import (
    AnotherControllerError,
    ForeignCommandError,
    SafetyLimits,
    SentCommands,
    StaleStatusError,
    StartupTimeoutError,
    StatusClock,
    Tracking,
    UnsafeCommandError,
    quaternion_angle,
)
from coopdrake.systems.driver_torque_command import DriverTorqueCommand

#: The safety stops unless the command line says otherwise.
DEFAULT_LIMITS = SafetyLimits()
#: The drivers expect a command every millisecond; no AdvanceTo of the
#: control diagram covers more than this (s).
DRIVER_CYCLE_S = 1e-3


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
        bus: an ``lcm_bus.Bus``; its messages are handled by the caller.
        limits: the ``SafetyLimits``.
        dry_run: compute every command, publish none.
        clock: wall clock (s), ``time.perf_counter``.
    """

    def __init__(
        self, scenario, bus, *, limits=DEFAULT_LIMITS, dry_run: bool = False,
        clock=time.perf_counter,
    ):  # fmt: skip
        self.stack = build_control_stack(scenario)
        self.channels = arm_channels(scenario)
        self.bus, self.limits = bus, limits
        self._dry_run, self._clock = dry_run, clock
        arms = [c.arm for c in self.channels]
        self._status_clock = StatusClock(
            arms, [c.status_period for c in self.channels], limits.status_timeout
        )
        decoders = {c.status: functools.partial(self._decode_status, index)
                    for index, c in enumerate(self.channels)}  # fmt: skip
        decoders |= {c.wrench: decode_wrench for c in self.channels}
        self.inbox = Inbox(bus, decoders, clock)
        self.commands = SentCommands(bus, self.channels)
        self._tracking = Tracking(limits, arms)
        self._simulator = Simulator(self.stack.diagram)
        ApplySimulatorConfig(scenario.simulator_config, self._simulator)
        self._context = self._simulator.get_mutable_context()
        self._connect_inputs()
        self._used = {c.status: 0 for c in self.channels}
        self._first_utime: list | None = None
        self.cycle_times = CycleTimes()
        self.commands_sent = 0

    def _connect_inputs(self) -> None:
        """Fixes each arm's state and wrench input once (then written in
        place every cycle) and finds the command outputs."""
        diagram = self.stack.diagram
        ports = [
            diagram.GetInputPort(per_arm(c.arm, name))
            for c in self.channels
            for name in (signals.ARM_STATE_INPUT, signals.WRIST_WRENCH_INPUT)
        ]
        self._fixed = [port.FixValue(self._context, np.zeros(port.size()))
                       for port in ports]  # fmt: skip
        self._inputs = [fixed.GetMutableData().get_mutable_value()
                        for fixed in self._fixed]  # fmt: skip
        self._command_ports = [
            diagram.GetOutputPort(f"{c.arm}.torque_command") for c in self.channels
        ]

    def _decode_status(self, index: int, data: bytes):
        """Arm ``index``'s status, or DROP when its clock does not step
        forward (``StatusClock``)."""
        status = decode_status(self.channels[index].messages, data)
        return status if self._status_clock.receive(index, status[0]) else DROP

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

    def check_messages(self) -> None:
        """Raises what the messages handled so far showed: a status clock
        fault (StatusClockError), or a command this process did not send on
        one of its channels (ForeignCommandError)."""
        if self._status_clock.fault is not None:
            raise self._status_clock.fault
        if self.commands.foreign:
            channel, count = next(iter(self.commands.foreign.items()))
            raise ForeignCommandError(
                f"{count} command(s) on {channel} that this process did not send"
                " (another controller?): stopped commanding"
            )

    def rejected_messages(self) -> dict:
        """Messages that did not decode, per channel."""
        return {**self.inbox.rejected, **self.commands.rejected}

    def cycle(self) -> bool:
        """One control cycle if every arm has a new status; whether it ran."""
        statuses = self._new_statuses()
        if statuses is None:
            return False
        utimes = [status[0] for status in statuses]
        if self._first_utime is None:
            self._first_utime = utimes
        first = not self.cycle_times.seconds
        if not first:
            self._advance_to(
                max(u - u0 for u, u0 in zip(utimes, self._first_utime, strict=True))
                * 1e-6
            )
        self._write_inputs(statuses)
        if first:
            # The arms' configurations when commanding starts are the
            # postures the controllers hold in their null space.
            self.stack.control.set_postures(self._context, [q for _, q, _ in statuses])
            self._simulator.Initialize()
        self._check_tracking()
        torques = [self._checked_command(index) for index in range(len(statuses))]
        self._send(torques, utimes, statuses)
        received = max(self.inbox.arrival[c.status] for c in self.channels)
        self.cycle_times.seconds.append(self._clock() - received)
        return True

    def _new_statuses(self):
        """Every arm's newest status once each has a new one, else None."""
        inbox, channels = self.inbox, self.channels
        if any(inbox.count[c.status] == self._used[c.status] for c in channels):
            return None
        statuses = [inbox.value[c.status] for c in channels]
        for c in channels:
            self._used[c.status] = inbox.count[c.status]
        return statuses

    def _advance_to(self, t: float) -> None:
        """Advances the control diagram to ``t``, at most one control period
        per AdvanceTo (the status clock bounds how far)."""
        while self.time < t - 1e-12:
            self._simulator.AdvanceTo(min(t, self.time + DRIVER_CYCLE_S))

    def _write_inputs(self, statuses) -> None:
        for index, (_, q, v) in enumerate(statuses):
            x, wrench = self._checked_inputs(index, q, v)
            self._inputs[2 * index].SetFromVector(x)
            self._inputs[2 * index + 1].SetFromVector(wrench)
        for fixed in self._fixed:
            fixed.GetMutableData()  # tells the dependents the values changed

    def _check_tracking(self) -> None:
        """The tracking stops (``lcm_safety.Tracking``), on this cycle's
        inputs, before any command computed from them is sent."""
        context, diagram = self._context, self.stack.diagram
        for index, (c, controller) in enumerate(
            zip(self.channels, self.stack.control.controllers, strict=True)
        ):
            own = controller.GetMyContextFromRoot(context)
            position, rotation = controller.get_output_port_tool_pose_error().Eval(own)
            self._tracking.check_pose(f"{c.arm}'s tool", position, rotation)
            clipped = controller.get_output_port_torque_saturated().Eval(own).any()
            self._tracking.check_clipping(index, bool(clipped), self.time)
        state = diagram.GetOutputPort(signals.OBJECT_STATE).Eval(context)
        desired = diagram.GetOutputPort(signals.OBJECT_DESIRED_POSE).Eval(context)
        self._tracking.check_pose(
            "the estimated object",
            float(np.linalg.norm(state[4:7] - desired[4:7])),
            quaternion_angle(state[:4], desired[:4]),
        )

    def _send(self, torques, utimes, statuses) -> None:
        if self._dry_run:
            return
        for c, torque, utime, (_, q, _) in zip(
            self.channels, torques, utimes, statuses, strict=True
        ):
            data = encode_command(c.messages, utime, torque, q)
            self.commands.sent(data)
            self.bus.publish(c.command, data)
        self.commands_sent += len(self.channels)

    def _checked_inputs(self, index: int, q, v):
        """Arm ``index``'s (q; v) and F/T reading, or UnsafeCommandError when
        they are not finite or not of the arm's size."""
        c = self.channels[index]
        x = np.concatenate((q, v))
        wrench = self.inbox.value[c.wrench]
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
    loop: ControlLoop, timeout: float, guard: float = 0.0, *, stop,
    clock=time.perf_counter,
):  # fmt: skip
    """Handles messages until every arm has reported, and then until each
    has reported for ``guard`` s (kuka_driver aborts on a command within
    0.25 s of its first status), listening on the command channels.

    Raises:
        StartupTimeoutError: naming the silent arms after ``timeout`` s.
        AnotherControllerError: when a command arrives meanwhile.
        Interrupted: on a stop request (``stop.check``).
    """
    deadline = clock() + timeout
    statuses = [c.status for c in loop.channels]
    while True:
        stop.check()
        if loop.commands.foreign:
            channel = next(iter(loop.commands.foreign))
            raise AnotherControllerError(
                f"commands already arrive on {channel}: another controller is"
                " commanding these arms (nothing was sent)"
            )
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
        loop.bus.handle(10)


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


def command_until(loop: ControlLoop, duration: float, stop) -> None:
    """Cycles until the control clock reaches ``duration`` s or a stop is
    requested (``stop.requested``); raises a ``CommandingStoppedError`` (or
    ``lcm_bus.BusLostError``) when commanding must stop."""
    timeout = loop.limits.status_timeout
    while loop.time < duration and stop.requested is None:
        loop.bus.handle(1)
        loop.check_messages()
        loop.cycle()
        stale = loop.stale_arms(timeout)
        if stale:
            arm, age = stale[0]
            raise StaleStatusError(
                f"{arm}: newest status {age:.3f} s old (limit {timeout:g} s):"
                " stopped commanding"
            )
