"""What stops the control process (``coopdrake control``) commanding arms.

Every stop is a ``CommandingStoppedError``: commanding ends, the drivers
hold, the log is written and the command exits 1. Two conditions are bad
set-up instead and exit 2 before the first command: no status from an arm
within the start-up timeout, and another controller already commanding
this process's channels.

- A status clock that jumps or goes back (``StatusClock``): each arm's
  ``utime`` against that arm's previous one; a repeat is not new.
- A command on this process's own channels that it did not send
  (``SentCommands``): a second controller, or a foreign process.
- A pose that leaves the commanded one, or an arm clipped at its effort
  limits for too long (``Tracking``, ``SafetyLimits``).
- A status older than ``status_timeout`` (wall clock), the bus lost, a
  status or command that is not finite (``lcm_control``).

Units: s, m, rad; ``utime`` in microseconds.
"""

import collections
from dataclasses import asdict, dataclass

import numpy as np

from coopdrake.experiments.lcm_messages import decode_command


class StartupTimeoutError(Exception):
    """Some arm sent nothing before the start-up timeout (bad set-up)."""


class AnotherControllerError(Exception):
    """Commands already arrive on this process's channels (bad set-up)."""


class CommandingStoppedError(Exception):
    """Commanding stopped for safety (the drivers then hold)."""


class StaleStatusError(CommandingStoppedError):
    """An arm's status stopped arriving while commanding."""


class StatusClockError(CommandingStoppedError):
    """An arm's status clock jumped ahead or went back."""


class ForeignCommandError(CommandingStoppedError):
    """A command this process did not send arrived on one of its channels."""


class TrackingError(CommandingStoppedError):
    """A pose left the commanded one, or an arm stayed clipped too long."""


class UnsafeCommandError(CommandingStoppedError):
    """A command could not be computed, or came out non-finite."""


@dataclass(frozen=True)
class SafetyLimits:
    """When commanding stops (module docstring): an arm's newest status
    older than ``status_timeout`` (s, wall clock), or its status clock
    stepping by more than its status period plus that; the estimated object
    pose or a tool pose farther than ``max_position_error_m`` or
    ``max_rotation_error_rad`` from the commanded one; an arm with a joint
    clipped at its effort limit for longer than ``max_saturation_s`` (s of
    the control clock). Recorded in the summary."""

    status_timeout: float = 0.1
    max_position_error_m: float = 0.05
    max_rotation_error_rad: float = 0.3
    max_saturation_s: float = 0.1

    def to_json(self) -> dict:
        return asdict(self)


class StatusClock:
    """Each arm's status clock (``utime``), checked on every status as it
    arrives against that arm's previous one: a step of 0 is a repeat (not a
    new status), a step back or one longer than the arm's status period
    plus the status timeout is a fault, kept in ``fault`` (a handler must
    not raise) for the loop to raise.

    Args:
        arms: the arms' names; periods: their status periods (s), in order.
        timeout: the status timeout (s).
    """

    def __init__(self, arms: list[str], periods: list[float], timeout: float):
        self._arms, self._periods, self._timeout = arms, periods, timeout
        self._previous: list[int | None] = [None] * len(arms)
        self.fault: StatusClockError | None = None

    def receive(self, index: int, utime: int) -> bool:
        """Whether arm ``index``'s status at ``utime`` is a new one to use."""
        previous = self._previous[index]
        step = 0.0 if previous is None else (utime - previous) * 1e-6
        limit = self._periods[index] + self._timeout
        if previous is not None and step == 0.0:
            return False
        if previous is not None and not 0.0 < step <= limit:
            self.fault = self.fault or StatusClockError(
                f"{self._arms[index]}: status clock stepped by {step:.6g} s"
                f" (allowed: 0 to {limit:g} s, its status period plus"
                " --status-timeout): stopped commanding"
            )
            return False
        self._previous[index] = utime
        return True


class SentCommands:
    """The commands this process sent, and what else arrives on their
    channels: each command channel is listened to, a message that does not
    decode is counted in ``rejected``, and a command that is not one of
    the last KEEP sent is counted in ``foreign``.

    Args:
        bus: an ``lcm_bus.Bus``.
        channels: each arm's ``ArmChannels``.
    """

    KEEP = 4096

    def __init__(self, bus, channels):
        self._order = collections.deque()
        self._recent = collections.Counter()
        self.foreign = collections.Counter()
        self.rejected = {c.command: 0 for c in channels}
        for c in channels:
            bus.subscribe(c.command, self._receiver(c))

    def sent(self, data: bytes) -> None:
        self._order.append(data)
        self._recent[data] += 1
        if len(self._order) > self.KEEP:
            self._forget(self._order.popleft())

    def _forget(self, data: bytes) -> None:
        self._recent[data] -= 1
        if self._recent[data] <= 0:
            del self._recent[data]

    def _receiver(self, channels):
        def receive(data: bytes) -> None:
            try:
                decode_command(channels.messages, data)
            except Exception:  # noqa: BLE001 - any bytes may arrive: counted
                self.rejected[channels.command] += 1
                return
            if self._recent[data] > 0:
                self._forget(data)  # this process's own, heard back
            else:
                self.foreign[channels.command] += 1

        return receive


def quaternion_angle(q_a, q_b) -> float:
    """The angle (rad) between two unit quaternions (w, x, y, z)."""
    cosine = abs(float(np.dot(q_a, q_b))) / (np.linalg.norm(q_a) * np.linalg.norm(q_b))
    return 2.0 * float(np.arccos(min(1.0, cosine)))


class Tracking:
    """The tracking stops of ``SafetyLimits``: each pose's distance from
    its command, and how long each arm has been clipped."""

    def __init__(self, limits: SafetyLimits, arms: list[str]):
        self._limits, self._arms = limits, arms
        self._clipped_since: list[float | None] = [None] * len(arms)

    def check_pose(self, what: str, position_m: float, rotation_rad: float) -> None:
        """TrackingError when ``what`` is too far from its commanded pose."""
        limits = self._limits
        if not (
            position_m <= limits.max_position_error_m
            and rotation_rad <= limits.max_rotation_error_rad
        ):
            raise TrackingError(
                f"{what} is {position_m:.3g} m and {rotation_rad:.3g} rad from its"
                f" commanded pose (--max-pose-error {limits.max_position_error_m:g}"
                f" {limits.max_rotation_error_rad:g}): stopped commanding"
            )

    def check_clipping(self, index: int, clipped: bool, time: float) -> None:
        """TrackingError when arm ``index`` has been clipped at its effort
        limits for longer than the limit (``time``: the control clock, s)."""
        if not clipped:
            self._clipped_since[index] = None
            return
        since = self._clipped_since[index]
        if since is None:
            self._clipped_since[index] = time
        elif time - since > self._limits.max_saturation_s:
            raise TrackingError(
                f"{self._arms[index]}: clipped at its effort limits for"
                f" {time - since:.3g} s (--max-saturation"
                f" {self._limits.max_saturation_s:g}): stopped commanding"
            )
