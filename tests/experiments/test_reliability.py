"""Nothing lost, nothing mixed: full disks, two runs into one folder,
SIGTERM, a kill -9 mid-write, huge and hostile sweep files, log periods,
negative numbers, a worker that dies, and what Dask listens on."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from coopdrake.experiments.outputs import LOCK_NAME
from tests.commands import COOPDRAKE, coopdrake, default_sigint, start_dask_worker

BIN = Path(sys.executable).parent


def start(*arguments) -> subprocess.Popen:
    """``coopdrake *arguments`` in the background, with SIGINT and SIGTERM
    at their defaults (a child of a non-interactive shell ignores SIGINT)."""
    return subprocess.Popen(
        [COOPDRAKE, *map(str, arguments)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )


def wait_for(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def one_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if "error" in line]
    assert len(lines) == 1, stderr
    return lines[0]


@pytest.fixture
def small_disk(tmp_path):
    """A 200 KB tmpfs (root only; the test says why where it cannot mount)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
    )
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {result.stderr.strip()}")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def no_partial_files(folder: Path) -> bool:
    return not [path for path in folder.rglob("*") if path.name.endswith(".partial")]


def test_a_full_disk_names_the_file_and_leaves_no_partial_file(small_disk):
    result = coopdrake("hold-beam", "--duration", "0.3", "--out", small_disk)
    assert result.returncode == 2, result.stderr
    line = one_line(result.stderr)
    assert f"cannot write {small_disk}/" in line and "no space left on device" in line
    assert no_partial_files(small_disk)
    summary = json.loads((small_disk / "summary.json").read_text())  # whole
    for name in summary["files"]:  # every file listed is whole or absent
        path = small_disk / name
        assert not path.exists() or path.stat().st_size > 0


def test_a_full_disk_in_a_sweep_exits_2_without_partial_files(small_disk, tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("command: hold\noverrides: {duration: 0.3}\n")
    (small_disk / "filler").write_bytes(b"x" * 170_000)  # ~30 KB left
    result = coopdrake(
        "sweep", sweep, "--workers", 1, "--save-logs", "--out", small_disk
    )
    assert result.returncode == 2, result.stderr
    assert "no space left on device" in one_line(result.stderr)
    assert no_partial_files(small_disk)


#: Two strategies, two trials each: four cases for two workers.
STUDY_ON_A_FULL_DISK = """strategies:
  zero_offset: !WeightedInverse {}
  moore_penrose: !MoorePenrose {}
scenarios: {hold: {command: hold, overrides: {duration: 0.3}}}
trials: 1
"""
SWEEP_ON_A_FULL_DISK = """command: hold
overrides: {duration: 0.3}
grid: {impedance.nullspace_stiffness: [5.0, 10.0, 15.0, 20.0]}
"""


@pytest.mark.parametrize(
    "command, text, flags",
    [
        ("sweep", SWEEP_ON_A_FULL_DISK, ["--save-logs"]),
        ("compare", STUDY_ON_A_FULL_DISK, []),
    ],
)
def test_a_full_disk_under_two_workers_exits_2_at_once_keeping_what_finished(
    small_disk, tmp_path, command, text, flags
):
    path = tmp_path / f"{command}.yaml"
    path.write_text(text)
    (small_disk / "filler").write_bytes(b"x" * 150_000)  # ~50 KB left
    begin = time.monotonic()
    result = subprocess.run(
        [COOPDRAKE, command, path, "--workers", "2", *flags, "--out", small_disk],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert "no space left on device" in one_line(result.stderr)
    assert time.monotonic() - begin < 30.0  # it hung for 10 minutes before
    assert no_partial_files(small_disk)
    for record in (small_disk / "cases").glob("*.json"):
        assert json.loads(record.read_text())["case_id"]  # whole, kept
    assert not (small_disk / LOCK_NAME).exists()


def test_a_second_run_into_a_busy_folder_exits_2_naming_the_first(tmp_path):
    first = start("hold-beam", "--duration", "0.3", "--no-html", "--out", tmp_path)
    try:
        wait_for(lambda: (tmp_path / LOCK_NAME).exists())
        second = coopdrake("hold", "--duration", "0.3", "--out", tmp_path)
        assert second.returncode == 2
        line = one_line(second.stderr)
        assert f"in use by pid {first.pid} (coopdrake hold-beam, started" in line
        assert first.wait(timeout=180) == 0
    finally:
        first.kill()
    assert not (tmp_path / LOCK_NAME).exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["command"] == "hold-beam" and len(summary["cases"]) == 3


def test_the_lock_of_a_run_that_died_is_taken_over_with_a_note(tmp_path):
    gone = subprocess.Popen(["true"])
    gone.wait()  # its pid now names no process
    (tmp_path / LOCK_NAME).write_text(
        json.dumps({"pid": gone.pid, "command": "sweep", "started": "earlier"})
    )
    result = coopdrake("hold", "--duration", "0.3", "--no-html", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert f"took over the lock of a run that is gone (pid {gone.pid})" in result.stderr


def test_sigterm_keeps_the_finished_cases_and_exits_143(tmp_path):
    process = start("hold-beam", "--duration", "0.5", "--no-html", "--out", tmp_path)
    summary_path = tmp_path / "summary.json"

    def one_case_written():
        try:
            return len(json.loads(summary_path.read_text())["cases"]) >= 1
        except (OSError, ValueError):
            return False

    wait_for(one_case_written)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert "interrupted (SIGTERM)" in stderr
    summary = json.loads(summary_path.read_text())
    assert summary["interrupted"] and summary["signal"] == "SIGTERM"
    assert not summary["complete"] and 1 <= len(summary["cases"]) < 3
    for name in summary["files"]:
        assert (tmp_path / name).exists(), name


KILLED_WHILE_PLOTTING = """
import os, signal, sys
from coopdrake.experiments import plots
plots.plot_case = lambda *args: os.kill(os.getpid(), signal.SIGKILL)
from coopdrake.experiments.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_rerun_removes_what_a_killed_run_was_writing(tmp_path):
    killed = subprocess.run(
        [
            sys.executable,
            "-c",
            KILLED_WHILE_PLOTTING,
            "hold-beam",
            "--duration",
            "0.3",
            "--no-html",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert killed.returncode == -signal.SIGKILL
    leftovers = sorted(path.name for path in tmp_path.glob("beta_*"))
    assert leftovers == ["beta_0.5-0.5_lam_0.5-0.5.npz"]  # written, then killed
    rerun = coopdrake("hold", "--duration", "0.3", "--no-html", "--out", tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    assert not list(tmp_path.glob("beta_*")) and no_partial_files(tmp_path)
    assert (tmp_path / "hold.npz").exists()


def grid_file(tmp_path, side: int) -> Path:
    values = ", ".join(str(1.0 + k) for k in range(side))
    path = tmp_path / "grid.yaml"
    path.write_text(
        "command: hold\ngrid:\n"
        f"  impedance.nullspace_stiffness: [{values}]\n"
        f"  impedance.nullspace_damping: [{values}]\n"
    )
    return path


def test_a_huge_grid_is_refused_at_once_naming_its_size(tmp_path):
    start_time = time.monotonic()
    result = coopdrake("sweep", grid_file(tmp_path, 200), "--out", tmp_path / "out")
    assert time.monotonic() - start_time < 5.0
    assert result.returncode == 2
    assert "the sweep has 40,000 cases, more than --max-cases 10,000" in one_line(
        result.stderr
    )
    assert not (tmp_path / "out").exists()


def test_planning_prints_the_case_count_first_and_is_linear(tmp_path):
    from coopdrake.experiments.sweep import load_sweep

    counted = []
    timings = []
    for side in (4, 12):
        begin = time.perf_counter()
        sweep = load_sweep(grid_file(tmp_path, side), progress=counted.append)
        timings.append((time.perf_counter() - begin) / len(sweep.cases))
    assert counted == [16, 144]
    # Per case, the large grid costs no more than the small one (not O(n^2)).
    assert timings[1] < 2.0 * timings[0] + 0.005


ALIAS_BOMB = """command: hold
grid:
  beta: &a [[0.5, 0.5], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]]
  x1: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]
  x2: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]
  x3: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]
  x4: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]
  x5: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]
  x6: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f, *f]
  x7: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g, *g]
  x8: [*h, *h, *h, *h, *h, *h, *h, *h, *h, *h]
"""


def test_a_yaml_alias_bomb_is_refused_in_a_second(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(ALIAS_BOMB)
    assert len(ALIAS_BOMB.encode()) < 640
    begin = time.monotonic()
    result = coopdrake("sweep", path, "--out", tmp_path / "out")
    assert time.monotonic() - begin < 5.0
    assert result.returncode == 2
    line = one_line(result.stderr)
    assert "expands into more than 200000 values" in line and len(line) < 300


@pytest.mark.parametrize(
    "period, duration, message",
    [
        ("100", "2", "leaves 1 samples in the averaging window"),
        ("1.5", "2", "leaves 1 samples in the averaging window"),
        ("0.0001", "2", "must be at least the time_step (0.001 s)"),
    ],
)
def test_a_log_period_that_cannot_serve_the_checks_exits_2(
    tmp_path, period, duration, message
):
    begin = time.monotonic()
    result = coopdrake(
        "hold-beam", "--log-period", period, "--duration", duration, "--out", tmp_path
    )
    assert result.returncode == 2 and message in one_line(result.stderr)
    assert time.monotonic() - begin < 15.0  # before anything is simulated
    assert not (tmp_path / "summary.json").exists()


def test_negative_numbers_are_values(tmp_path):
    result = coopdrake("hold", "--beta", "inf", "-inf", "--out", tmp_path)
    assert result.returncode == 2
    assert "--beta must be finite, got [inf, -inf]" in one_line(result.stderr)


def worker_processes(sweep: psutil.Process) -> list[psutil.Process]:
    """The Dask worker processes of a local sweep: the children of its fork
    server (its nannies run in the sweep's own process)."""
    workers = []
    for child in sweep.children():
        try:
            if "forkserver" in " ".join(child.cmdline()):
                workers += child.children()
        except psutil.NoSuchProcess:
            pass
    return workers


def busiest(workers: list[psutil.Process], interval: float = 0.2) -> psutil.Process:
    """The worker that used the most CPU time over the next ``interval`` s."""
    before = [worker.cpu_times().user for worker in workers]
    time.sleep(interval)
    used = [w.cpu_times().user - b for w, b in zip(workers, before, strict=True)]
    return workers[used.index(max(used))]


def test_a_case_whose_worker_dies_runs_again_and_says_so(tmp_path):
    path = tmp_path / "two.yaml"
    path.write_text("command: hold\ngrid: {duration: [0.3, 4.0]}\n")
    out = tmp_path / "out"
    process = start("sweep", path, "--workers", 2, "--out", out)
    sweep = psutil.Process(process.pid)
    # When the short case is written, the long one is a good 2 s from its
    # end on the other worker: kill that worker, the one still computing.
    wait_for(lambda: list((out / "cases").glob("*.json")), timeout=180)
    busiest(worker_processes(sweep)).kill()
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    records = [json.loads(p.read_text()) for p in (out / "cases").glob("*.json")]
    attempts = {record["values"]["duration"]: record["attempts"] for record in records}
    assert attempts == {0.3: 1, 4.0: 2}
    assert json.loads((out / "sweep.json").read_text())["retried"] == 1
    assert "1 cases ran again after their worker died" in stderr


def listening(port: int) -> bool:
    with socket.socket() as probe:
        return probe.connect_ex(("127.0.0.1", port)) == 0


def test_a_local_sweep_opens_nothing_on_the_dashboard_port(tmp_path):
    assert not listening(8787), "something else holds 8787 on this machine"
    path = tmp_path / "one.yaml"
    path.write_text("command: hold\noverrides: {duration: 2.0}\n")
    process = start("sweep", path, "--workers", 2, "--out", tmp_path / "out")
    sweep = psutil.Process(process.pid)
    wait_for(lambda: len(worker_processes(sweep)) == 2 or process.poll() is not None)
    seen = False
    while process.poll() is None:
        seen |= listening(8787)
        for connection in sweep.net_connections(kind="tcp"):
            if connection.status == psutil.CONN_LISTEN:
                assert connection.laddr.ip == "127.0.0.1", connection
        time.sleep(0.2)
    assert process.returncode == 0, process.stderr.read()
    assert not seen


def make_certificates(folder: Path) -> dict:
    """A throwaway certificate authority and a certificate for 127.0.0.1."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")

    def run(*arguments):
        subprocess.run(
            ["openssl", *arguments], cwd=folder, check=True, capture_output=True
        )

    run(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "2",
        "-subj",
        "/CN=coopdrake-test-ca",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
    )
    (folder / "san.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        "/CN=127.0.0.1",
        "-keyout",
        "node.key",
        "-out",
        "node.csr",
    )
    run(
        "x509",
        "-req",
        "-in",
        "node.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-days",
        "2",
        "-extfile",
        "san.cnf",
        "-out",
        "node.pem",
    )
    return {
        "--tls-ca-file": folder / "ca.pem",
        "--tls-cert": folder / "node.pem",
        "--tls-key": folder / "node.key",
    }


def test_a_tls_scheduler_runs_a_two_case_sweep(tmp_path):
    tls = make_certificates(tmp_path)
    flags = [str(part) for pair in tls.items() for part in pair]
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tls://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [
            BIN / "dask",
            "scheduler",
            "--host",
            address,
            *flags,
            "--no-dashboard",
            "--dashboard-address",
            "127.0.0.1:0",
        ],
        **quiet,
    )
    worker = start_dask_worker(address, *flags)
    path = tmp_path / "two.yaml"
    path.write_text(
        "command: hold\noverrides: {duration: 0.3}\n"
        "grid: {beta: [[0.5, 0.5], [0.6, 0.4]]}\n"
    )
    try:
        result = coopdrake(
            "sweep", path, "--scheduler", address, *flags, "--out", tmp_path / "out"
        )
        plain = coopdrake(
            "sweep",
            path,
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--out",
            tmp_path / "plain",
        )
    finally:
        for process in (worker, scheduler):
            process.terminate()
        for process in (worker, scheduler):
            process.wait(timeout=30)
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "out/sweep.json").read_text())["finished"] == 2
    assert plain.returncode != 0  # the scheduler speaks TLS only


def test_tls_files_need_a_tls_scheduler(tmp_path):
    result = coopdrake(
        "sweep",
        tmp_path / "x.yaml",
        "--tls-ca-file",
        tmp_path / "ca.pem",
        "--tls-cert",
        tmp_path / "c.pem",
        "--tls-key",
        tmp_path / "k.pem",
    )
    assert result.returncode == 2
    assert "need --scheduler tls://" in one_line(result.stderr)


def test_a_sigterm_of_a_sweep_exits_143(tmp_path):
    path = tmp_path / "four.yaml"
    path.write_text(
        textwrap.dedent(
            """\
            command: hold
            overrides: {duration: 0.5}
            grid: {beta: [[0.5, 0.5], [0.6, 0.4], [0.7, 0.3], [0.8, 0.2]]}
            """
        )
    )
    out = tmp_path / "out"
    process = start("sweep", path, "--workers", 1, "--out", out)
    wait_for(lambda: list((out / "cases").glob("*.json")))
    os.kill(process.pid, signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["interrupted"] and summary["signal"] == "SIGTERM"
    assert 1 <= summary["finished"] < 4
