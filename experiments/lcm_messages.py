"""Drake's arm-driver messages, per arm: channels, encoding and decoding.

Each arm's ``drivers`` entry (``settings.DriverConfig``; default: iiwa
messages) names its message types and channels: status (the driver's joint
state), command (joint torques, torque mode) and the wrist F/T reading
(``lcmt_force_torque``, (f; t) the tool applies to the object, in the tool
frame T, N and N·m). Messages are encoded with the ``drake`` Python LCM
types, byte for byte what the C++ drivers and Drake's Iiwa/Panda
senders and receivers exchange.

Units: rad, rad/s, N·m; ``utime`` in microseconds.
"""

import re
from dataclasses import dataclass

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_panda_command,
    lcmt_panda_status,
)

from coopdrake.experiments.settings import CaseScenario, driver_of

#: lcmt_panda_command's control_mode_expected for torque control.
PANDA_TORQUE_MODE = lcmt_panda_status.CONTROL_MODE_TORQUE
#: LCM URLs: memq:// (one process), tcpq://HOST:PORT (LCM's TCP hub),
#: udpm://GROUP:PORT (multicast, a lab network's default; never in tests).
LCM_URL = re.compile(
    r"^(memq://$|tcpq://[^:/\s]+:\d{1,5}$|udpm://[^:/\s]+:\d{1,5}\S*$)"
)


@dataclass(frozen=True)
class ArmChannels:
    """One arm's LCM names: its message types and channels."""

    arm: str
    messages: str
    status: str
    command: str
    wrench: str
    status_period: float
    compensates_gravity: bool


def arm_channels(scenario: CaseScenario) -> list[ArmChannels]:
    """Each arm's channels (defaults filled in); ValueError, one line, when
    two arms share a channel."""
    channels, owners = [], {}
    for arm in scenario.arms:
        driver = driver_of(scenario, arm.name)
        prefix = driver.messages.upper()
        entry = ArmChannels(
            arm.name,
            driver.messages,
            driver.status_channel or f"{prefix}_STATUS_{arm.name}",
            driver.command_channel or f"{prefix}_COMMAND_{arm.name}",
            driver.wrench_channel or f"FT_{arm.name}",
            driver.status_period,
            driver.compensates_gravity,
        )
        for channel in (entry.status, entry.command, entry.wrench):
            if channel in owners:
                raise ValueError(
                    f"arms: channel {channel!r} is used by {owners[channel]} and"
                    f" {arm.name}: each arm needs its own channels"
                )
            owners[channel] = arm.name
        channels.append(entry)
    return channels


def check_lcm_url(url: str) -> str:
    """``url`` if it is an LCM URL this command can use; else ValueError."""
    if not LCM_URL.match(url or ""):
        raise ValueError(
            f"--lcm-url {url!r}: expected memq://, tcpq://HOST:PORT or"
            " udpm://GROUP:PORT"
        )
    port = re.search(r":(\d+)", url[7:])
    if port and not 0 < int(port.group(1)) < 65536:
        raise ValueError(f"--lcm-url {url!r}: the port must be 1 to 65535")
    return url


def decode_status(messages: str, data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    """(utime, q, v) of a driver status message."""
    if messages == "iiwa":
        status = lcmt_iiwa_status.decode(data)
        return (
            status.utime,
            np.array(status.joint_position_measured),
            np.array(status.joint_velocity_estimated),
        )
    status = lcmt_panda_status.decode(data)
    return (
        status.utime,
        np.array(status.joint_position),
        np.array(status.joint_velocity),
    )


def encode_status(messages: str, utime: int, q, v, tau) -> bytes:
    """A driver status message of joint state (q, v) and applied torque."""
    n = len(q)
    if messages == "iiwa":
        status = lcmt_iiwa_status()
        status.utime, status.num_joints = utime, n
        status.joint_position_measured = list(q)
        status.joint_velocity_estimated = list(v)
        status.joint_position_commanded = list(q)
        status.joint_position_ipo = list(q)
        status.joint_torque_measured = list(tau)
        status.joint_torque_commanded = list(tau)
        status.joint_torque_external = [0.0] * n
        return status.encode()
    status = lcmt_panda_status()
    status.utime, status.num_joints = utime, n
    status.joint_position = status.joint_position_desired = list(q)
    status.joint_velocity = status.joint_velocity_desired = list(v)
    status.joint_acceleration_desired = [0.0] * n
    status.joint_torque = status.joint_torque_desired = list(tau)
    status.joint_torque_external = [0.0] * n
    status.control_command_success_rate = 1.0
    status.robot_utime = utime
    status.control_mode = PANDA_TORQUE_MODE
    return status.encode()


def encode_command(messages: str, utime: int, torque, q) -> bytes:
    """A torque-mode command of joint torques at measured positions q.

    iiwa: torques with q as the joint positions (kuka_driver reads both in
    FRI's torque mode; with the torque-only application's zero joint
    impedance the positions add nothing). Panda: torques only, with
    control_mode_expected torque.
    """
    torque = [float(value) for value in torque]
    if messages == "iiwa":
        command = lcmt_iiwa_command()
        command.utime, command.num_joints = utime, len(q)
        command.joint_position = [float(value) for value in q]
        command.num_torques, command.joint_torque = len(torque), torque
        return command.encode()
    command = lcmt_panda_command()
    command.utime = utime
    command.num_joint_position = command.num_joint_velocity = 0
    command.joint_position, command.joint_velocity = [], []
    command.num_joint_torque, command.joint_torque = len(torque), torque
    command.control_mode_expected = PANDA_TORQUE_MODE
    return command.encode()


def decode_command(messages: str, data: bytes) -> tuple[int, np.ndarray]:
    """(utime, joint torques) of a torque-mode command."""
    if messages == "iiwa":
        command = lcmt_iiwa_command.decode(data)
        return command.utime, np.array(command.joint_torque)
    command = lcmt_panda_command.decode(data)
    if command.control_mode_expected != PANDA_TORQUE_MODE:
        raise ValueError(
            f"lcmt_panda_command control_mode_expected"
            f" {command.control_mode_expected}: only torque mode is simulated"
        )
    return command.utime, np.array(command.joint_torque)


def encode_wrench(utime: int, wrench_T) -> bytes:
    """An lcmt_force_torque of the (f; t) reading in T."""
    message = lcmt_force_torque()
    message.timestamp = utime
    (message.fx, message.fy, message.fz, message.tx, message.ty, message.tz) = (
        float(value) for value in wrench_T
    )
    return message.encode()


def decode_wrench(data: bytes) -> np.ndarray:
    """The (f; t) reading in T of an lcmt_force_torque, N and N·m."""
    m = lcmt_force_torque.decode(data)
    return np.array([m.fx, m.fy, m.fz, m.tx, m.ty, m.tz])


#: What a decoder of an ``Inbox`` returns for a message it leaves out.
DROP = object()


class Inbox:
    """The newest decoded message on each of some channels, with its
    arrival time (``clock()``, s), the first one's and a count; a message
    that does not decode is counted in ``rejected`` and dropped (a handler
    that raised would end the process's loop).

    Args:
        bus: an ``lcm_bus.Bus``.
        decoders: channel -> a function of the message bytes (ValueError,
            or any error of the decoder, for bytes that are not a message;
            ``DROP`` for a message to leave out).
    """

    def __init__(self, bus, decoders: dict, clock):
        self.value, self.arrival, self.first = {}, {}, {}
        self.count = dict.fromkeys(decoders, 0)
        self.rejected = dict.fromkeys(decoders, 0)
        for channel, decode in decoders.items():
            bus.subscribe(channel, self._receiver(channel, decode, clock))

    def _receiver(self, channel, decode, clock):
        def receive(data: bytes) -> None:
            try:
                value = decode(data)
            except Exception:  # noqa: BLE001 - any bytes may arrive: counted
                self.rejected[channel] += 1
                return
            if value is DROP:
                return
            self.value[channel] = value
            self.arrival[channel] = clock()
            self.first.setdefault(channel, self.arrival[channel])
            self.count[channel] += 1

        return receive
