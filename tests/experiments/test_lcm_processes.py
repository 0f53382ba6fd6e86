"""``coopdrake robots`` and ``coopdrake control`` as two processes on
LCM's TCP hub (Debian's liblcm-java; .ci/run installs it), on 127.0.0.1."""

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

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


@pytest.fixture(scope="module")
def hub():
    """The URL of a running TCP hub on a free local port."""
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
    yield f"tcpq://127.0.0.1:{port}"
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


def test_two_processes_hold_the_beam_for_3_s(hub, tmp_path):
    # The robots outlast control's start-up, start guard and 3 s of commands.
    with robots_and_control(hub, tmp_path, 6, "--duration", 3) as (robots, control):
        out, err = control.communicate(timeout=120)
        assert control.returncode == 0, err
        assert "commanding 2 arms" in out
        _, robots_err = robots.communicate(timeout=60)
        assert robots.returncode == 0, robots_err
    summary = json.loads((tmp_path / "control/summary.json").read_text())
    (case,) = summary["cases"]
    assert case["passed"] and case["object_position_error_m"] < 5e-3
    cycle = case["cycle"]
    # 3 s of the robots' 1 ms steps: with prompt ACKs 2450 of 3000 got a
    # cycle here (a loaded machine fewer); with delayed ACKs about 90.
    assert cycle["cycles"] > (600 if loopback_quickack() else 50), cycle
    print(f"control cycle over the hub: {cycle}")
    assert set(cycle) == {"cycles", "mean_ms", "p99_ms", "max_ms", "late_fraction"}
    assert f"{cycle['cycles']} cycles: mean" in out
    robots_case = json.loads((tmp_path / "robots/summary.json").read_text())["cases"][0]
    assert robots_case["commanded_fraction"]["arm1"] > 0.05
    for folder, log in (("control", "control.npz"), ("robots", "robots.npz")):
        assert (tmp_path / folder / log).stat().st_size > 1000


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
