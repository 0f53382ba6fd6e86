"""Running the ``coopdrake`` command from tests.

``coopdrake()`` calls ``main()`` in the test's process: the console script is
exactly ``main()`` (``[project.scripts]``), and a new process would spend its
first second or two importing drake, scipy and matplotlib again. Tests of
what only a process has (signals, kill -9, two processes, the installed
script) start ``COOPDRAKE``.
"""

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

#: The console script beside this interpreter (the venv under test).
COOPDRAKE = Path(sys.executable).parent / "coopdrake"


@dataclass
class Completed:
    """What ``coopdrake()`` returns: subprocess's fields; it unpacks as
    (exit code, stdout, stderr)."""

    returncode: int
    stdout: str
    stderr: str

    def __iter__(self):
        return iter((self.returncode, self.stdout, self.stderr))


def coopdrake(*arguments) -> Completed:
    """Runs ``coopdrake *arguments`` (``main()`` in this process); its exit
    code, stdout and stderr."""
    from coopdrake.experiments.cli import main

    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main([str(argument) for argument in arguments])
        except SystemExit as exit:  # argparse
            code = exit.code
    return Completed(code, stdout.getvalue(), stderr.getvalue())


def start_dask_worker(address: str, *flags) -> subprocess.Popen:
    """``dask worker ADDRESS`` with one thread and no dashboard, quiet, from
    this venv (as a user starts one for ``--scheduler``). With its nanny:
    without one, a worker on drake 1.58 / Python 3.13 outlived SIGTERM by
    30 s once."""
    return subprocess.Popen(
        [COOPDRAKE.parent / "dask", "worker", address, *flags, "--nthreads", "1",
         "--no-dashboard"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


def default_sigint() -> None:
    """For ``preexec_fn``: SIGINT at its default in the child, as in a
    terminal (a background job of a non-interactive shell starts with SIGINT
    ignored, and a child inherits that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt_after_first_case(*arguments, out: Path) -> tuple[int, str]:
    """Runs ``coopdrake *arguments``, sends Ctrl-C once a case is written
    below ``out``/cases; (exit code, stderr)."""
    process = subprocess.Popen(
        [COOPDRAKE, *map(str, arguments)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((out / "cases").glob("*.json")):
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    return process.returncode, stderr


class _CtrlCInDel:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)


def lose_a_ctrl_c() -> None:
    """Sends this process SIGINT from inside a ``__del__``, where Python
    prints the KeyboardInterrupt as "Exception ignored" and drops it (as
    when Ctrl-C arrives while a ZipFile is collected)."""
    hook, sys.unraisablehook = sys.unraisablehook, lambda unraisable: None
    try:
        _CtrlCInDel()
    finally:
        sys.unraisablehook = hook
