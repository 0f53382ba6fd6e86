"""``coopdrake robots`` and ``coopdrake control`` as two processes on
LCM's TCP hub (Debian's liblcm-java; .ci/run installs it), on 127.0.0.1."""

import contextlib
import json
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from coopdrake.experiments.lcm_bus import Bus
from coopdrake.experiments.lcm_messages import (
    decode_status,
    encode_command,
    encode_status,
)
from tests.commands import COOPDRAKE, default_sigint

HUB_JAR = Path("/usr/share/java/lcm.jar")


def loopback_quickack() -> bool:
    """Whether 127.0.0.1's route acknowledges at once (.ci/run sets it):
    without it, Nagle and delayed ACKs stall hub messages by up to 40 ms."""
    try:
        routes = subprocess.run(
            ["ip", "route", "show", "table", "local"], capture_output=True, text=True
        ).stdout
    except OSError:
        return False
    return any(
        line.startswith("local 127.0.0.1 ") and "quickack 1" in line
        for line in routes.splitlines()
    )


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start_hub():
    """(process, URL) of a new TCP hub on a free local port."""
    java = shutil.which("java")
    if java is None or not HUB_JAR.exists():
        pytest.skip(
            "LCM's TCP hub needs java and /usr/share/java/lcm.jar (Debian's"
            " liblcm-java, which .ci/run installs): not on this machine"
        )
    port = free_port()
    process = subprocess.Popen(
        [java, "-cp", HUB_JAR, "lcm.lcm.TCPService", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 30
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert time.monotonic() < deadline, "the TCP hub did not start"
            time.sleep(0.1)
    return process, f"tcpq://127.0.0.1:{port}"


@pytest.fixture(scope="module")
def hub():
    """The URL of a running TCP hub on a free local port."""
    process, url = start_hub()
    yield url
    process.kill()
    process.wait()


def start(command, *arguments):
    """``coopdrake command ...`` in the background, Ctrl-C as in a terminal."""
    return subprocess.Popen(
        [COOPDRAKE, command, *map(str, arguments)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )


def wait_for_line(process, text: str, timeout: float = 60.0) -> None:
    """Reads the process's stdout until a line contains ``text``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if text in line:
            return
        assert line or process.poll() is None, process.stderr.read()
    raise AssertionError(f"no {text!r} within {timeout} s")


@contextlib.contextmanager
def robots_and_control(hub, out: Path, robots_duration: float, *control_arguments):
    """``coopdrake robots --realtime`` and ``coopdrake control``, started
    together (control waits up to its 10 s start-up timeout for the robots'
    first status), writing below ``out``; (robots, control), both killed
    after."""
    robots = start(
        "robots", "--lcm-url", hub, "--realtime", "--duration", robots_duration,
        "--no-html", "--out", out / "robots",
    )  # fmt: skip
    control = None
    try:
        control = start(
            "control", "--lcm-url", hub, "--out", out / "control",
            *control_arguments,
        )  # fmt: skip
        yield robots, control
    finally:
        for process in (robots, control):
            if process is not None:
                if process.poll() is None:
                    process.kill()
                process.communicate()


#: Bytes that are no LCM message of any type.
GARBAGE = b"\x00garbage\xff" * 3
#: The channels garbage is sent on: a command, a status and an F/T channel.
GARBAGE_CHANNELS = ("IIWA_COMMAND_arm1", "IIWA_STATUS_arm2", "FT_arm1")


def test_two_processes_hold_the_beam_for_3_s(hub, tmp_path):
    # The robots outlast control's start-up, start guard and 3 s of commands.
    # Meanwhile garbage arrives on three channels, and a second controller
    # starts (its start guard longer than the first's).
    bus = Bus(hub)
    with robots_and_control(hub, tmp_path, 6, "--duration", 3) as (robots, control):
        second = start(
            "control", "--lcm-url", hub, "--start-guard", 2, "--out",
            tmp_path / "second",
        )  # fmt: skip
        wait_for_line(control, "commanding 2 arms")
        for _ in range(5):
            for channel in GARBAGE_CHANNELS:
                bus.publish(channel, GARBAGE)
            time.sleep(0.05)
        _, second_err = second.communicate(timeout=60)
        out, err = control.communicate(timeout=120)
        assert control.returncode == 0, err
        _, robots_err = robots.communicate(timeout=60)
        assert robots.returncode == 0, robots_err
    assert second.returncode == 2, second_err
    assert "commands already arrive on IIWA_COMMAND_arm" in second_err
    assert not (tmp_path / "second" / "summary.json").exists()
    summary = json.loads((tmp_path / "control/summary.json").read_text())
    (case,) = summary["cases"]
    assert case["passed"] and case["object_position_error_m"] < 5e-3
    assert all(case["rejected_messages"][channel] == 5 for channel in GARBAGE_CHANNELS)
    assert case["safety_limits"]["max_position_error_m"] == 0.05
    cycle = case["cycle"]
    # 3 s of the robots' 1 ms steps: with prompt ACKs 2450 of 3000 got a
    # cycle here (a loaded machine fewer); with delayed ACKs about 90.
    assert cycle["cycles"] > (600 if loopback_quickack() else 50), cycle
    print(f"control cycle over the hub: {cycle}")
    assert set(cycle) == {"cycles", "mean_ms", "p99_ms", "max_ms", "late_fraction"}
    assert f"{cycle['cycles']} cycles: mean" in out
    robots_case = json.loads((tmp_path / "robots/summary.json").read_text())["cases"][0]
    assert robots_case["commanded_fraction"]["arm1"] > 0.05
    assert robots_case["rejected_messages"]["IIWA_COMMAND_arm1"] == 5
    for folder, log in (("control", "control.npz"), ("robots", "robots.npz")):
        assert (tmp_path / folder / log).stat().st_size > 1000


def test_a_killed_hub_ends_both_processes_with_exit_1_and_their_logs(tmp_path):
    process, url = start_hub()
    try:
        with robots_and_control(url, tmp_path, 60, "--duration", 60) as (
            robots,
            control,
        ):
            wait_for_line(control, "commanding 2 arms")
            time.sleep(0.5)
            process.kill()
            killed = time.monotonic()
            _, err = control.communicate(timeout=60)
            _, robots_err = robots.communicate(timeout=60)
    finally:
        process.kill()
        process.wait()
    assert control.returncode == 1, err  # not -6 (SIGABRT in LCM's FD_SET)
    assert robots.returncode == 1, robots_err
    assert f"the LCM bus {url} is lost" in err
    assert f"the LCM bus {url} is lost" in robots_err
    assert "the arms held from then" in robots_err
    assert time.monotonic() - killed < 20.0
    control_case = json.loads((tmp_path / "control/summary.json").read_text())
    assert "is lost" in control_case["cases"][0]["stopped"]
    robots_case = json.loads((tmp_path / "robots/summary.json").read_text())["cases"][0]
    assert robots_case["bus_lost"]["why"].startswith(f"the LCM bus {url} is lost")
    for folder, log in (("control", "control.npz"), ("robots", "robots.npz")):
        assert (tmp_path / folder / log).stat().st_size > 1000


class Listener:
    """The newest status of arm1, heard by this test process."""

    def __init__(self, bus: Bus):
        self.newest = None
        bus.subscribe("IIWA_STATUS_arm1", self._receive)

    def _receive(self, data: bytes) -> None:
        self.newest = decode_status("iiwa", data)


class Relay:
    """Forwards every status of one channel to another, its joint
    positions shifted by ``offset`` (rad): a man in the middle."""

    def __init__(self, bus: Bus, source: str, target: str):
        self._bus, self._target = bus, target
        self._pending = []
        self.offset = np.zeros(7)
        self.spoofed = 0
        self._lines = []
        bus.subscribe(source, self._pending.append)

    def forward(self) -> None:
        self._bus.handle(1)
        for data in self._pending:
            utime, q, v = decode_status("iiwa", data)
            shifted = np.asarray(q) + self.offset
            self._bus.publish(
                self._target, encode_status("iiwa", utime, shifted, v, np.zeros(7))
            )
            self.spoofed += bool(self.offset.any())
        self._pending.clear()

    def commanding(self, control) -> bool:
        """Whether ``control`` has printed that it commands (read without
        blocking the relay)."""
        ready, _, _ = select.select([control.stdout], [], [], 0)
        if ready:
            line = control.stdout.readline()
            assert line or control.poll() is None, control.stderr.read()
            return "commanding 2 arms" in line
        return False


def handle_until(bus: Bus, done, timeout: float = 30.0) -> None:
    """Handles ``bus``'s messages until ``done()`` or ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        bus.handle(10)


def run_control(hub, out: Path, *arguments):
    return start("control", "--lcm-url", hub, "--no-plots", "--duration", 60,
                 "--out", out, *arguments)  # fmt: skip


def test_one_robots_process_stops_a_clock_fault_a_foreign_command_and_a_spoof(
    hub, tmp_path
):
    bus = Bus(hub)
    arm1 = Listener(bus)
    commands = []  # when each command to arm1 arrived here
    bus.subscribe("IIWA_COMMAND_arm1", lambda _: commands.append(time.monotonic()))
    robots = start("robots", "--lcm-url", hub, "--realtime", "--duration", 120,
                   "--no-html", "--out", tmp_path / "robots")  # fmt: skip
    try:
        # A status from 10^4 s in the future: no AdvanceTo over it.
        control = run_control(hub, tmp_path / "future")
        wait_for_line(control, "commanding 2 arms")
        handle_until(bus, lambda: commands)  # control's commands, heard here
        assert commands, "no command of control's was heard here"
        bus.handle(20)
        utime, q, v = arm1.newest
        bus.publish("IIWA_STATUS_arm1", encode_status("iiwa", utime + 10**10, q, v, q))
        sent = time.monotonic()
        handle_until(bus, lambda: control.poll() is not None)  # exit: not timed
        _, err = control.communicate(timeout=30)
        assert control.returncode == 1, err
        assert commands[-1] - sent < 1.0  # it stopped commanding within 1 s
        commands.clear()
        # 10^4 s less the age of the status the listener last saw.
        step = re.search(r"arm1: status clock stepped by ([\d.]+) s", err)
        assert step and 10**4 - 1 < float(step[1]) <= 10**4, err
        assert (tmp_path / "future/control.npz").exists()
        # 10^4 N·m from this third process: robots refuse it; control stops.
        control = run_control(hub, tmp_path / "foreign")
        wait_for_line(control, "commanding 2 arms")
        for step in range(50):  # over 0.1 s: control's may outrun a few
            bus.publish("IIWA_COMMAND_arm1", encode_command("iiwa", step, [1e4] * 7, q))
            time.sleep(0.002)
        _, err = control.communicate(timeout=30)
        assert control.returncode == 1, err
        assert "on IIWA_COMMAND_arm1 that this process did not send" in err
        # arm1's statuses relayed by this process (its scenario names the
        # relay's channel), then spoofed: +0.3 rad on the second joint.
        relayed = tmp_path / "relayed.yaml"
        relayed.write_text("drivers: {arm1: {status_channel: RELAYED_STATUS_arm1}}\n")
        relay = Relay(bus, "IIWA_STATUS_arm1", "RELAYED_STATUS_arm1")
        control = run_control(hub, tmp_path / "spoofed", "--scenario", relayed)
        while not relay.commanding(control):
            relay.forward()
        relay.offset = np.r_[0.0, 0.3, np.zeros(5)]
        deadline = time.monotonic() + 10.0
        while control.poll() is None and time.monotonic() < deadline:
            relay.forward()
        _, err = control.communicate(timeout=30)
        assert control.returncode == 1, err
        assert "from its commanded pose (--max-pose-error 0.05 0.3)" in err
        assert relay.spoofed > 0
    finally:
        os.kill(robots.pid, signal.SIGINT)
        robots.communicate(timeout=60)
    case = json.loads((tmp_path / "robots/summary.json").read_text())["cases"][0]
    assert case["rejected_commands"]["arm1"] >= 1  # beyond the effort limits
    assert case["object_displacement_m"] < 0.01  # 0.71 m when they were applied


def test_killing_the_robots_makes_control_exit_1_within_its_status_timeout(
    hub, tmp_path
):
    with robots_and_control(
        hub, tmp_path, 60, "--duration", 60, "--status-timeout", 0.3
    ) as (robots, control):
        wait_for_line(control, "commanding 2 arms")
        time.sleep(1.0)
        robots.kill()
        _, err = control.communicate(timeout=60)
    assert control.returncode == 1, err
    (line,) = [line for line in err.splitlines() if "stopped commanding" in line]
    age = float(line.split("newest status ")[1].split(" s old")[0])
    assert 0.3 <= age < 0.5  # checked every loop iteration (printed to 1 ms)
    summary = json.loads((tmp_path / "control/summary.json").read_text())
    assert (
        not summary["passed"] and "stopped commanding" in summary["cases"][0]["stopped"]
    )


def test_control_without_robots_exits_2_after_the_startup_timeout(hub, tmp_path):
    started = time.monotonic()
    control = start(
        "control", "--lcm-url", hub, "--startup-timeout", 1, "--out", tmp_path,
    )  # fmt: skip
    out, err = control.communicate(timeout=60)
    assert control.returncode == 2 and "commanding" not in out
    assert time.monotonic() - started > 1.0
    assert "no status within 1 s from arm1" in err


def test_ctrl_c_stops_control_after_its_last_command_and_keeps_the_log(hub, tmp_path):
    arguments = ["--duration", 60, "--no-plots"]
    with robots_and_control(hub, tmp_path, 60, *arguments) as (
        robots,
        control,
    ):
        wait_for_line(control, "commanding 2 arms")
        time.sleep(1.0)
        os.kill(control.pid, signal.SIGINT)
        _, err = control.communicate(timeout=60)
        os.kill(robots.pid, signal.SIGINT)
        robots.communicate(timeout=60)
    assert control.returncode == 130, err
    assert robots.returncode == 130
    summary = json.loads((tmp_path / "control/summary.json").read_text())
    assert summary["interrupted"] and summary["signal"] == "SIGINT"
    assert summary["cases"][0]["commands_sent"] > 0
    assert (tmp_path / "control/control.npz").exists()
    assert not [name for name in summary["files"] if name.endswith(".png")]
    assert not list((tmp_path / "control").glob("*.png"))
    assert json.loads((tmp_path / "robots/summary.json").read_text())["interrupted"]


def test_sigterm_while_control_waits_for_the_arms_exits_143_at_once(hub, tmp_path):
    control = start(
        "control", "--lcm-url", hub, "--startup-timeout", 60, "--out", tmp_path,
    )  # fmt: skip
    wait_for_line(control, "waiting for 2 arms")
    sent = time.monotonic()
    control.send_signal(signal.SIGTERM)
    out, err = control.communicate(timeout=60)
    assert control.returncode == 143, err
    assert time.monotonic() - sent < 2.0  # not the 60 s start-up timeout
    assert "commanding" not in out and "interrupted (SIGTERM)" in err
