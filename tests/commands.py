"""Running the installed ``coopdrake`` command from tests."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: The console script beside this interpreter (the venv under test).
COOPDRAKE = Path(sys.executable).parent / "coopdrake"


def coopdrake(*arguments, cwd=None) -> subprocess.CompletedProcess:
    """Runs ``coopdrake *arguments``; its exit code, stdout and stderr."""
    return subprocess.run(
        [COOPDRAKE, *map(str, arguments)], capture_output=True, text=True, cwd=cwd
    )


def run_main(capsys, *arguments) -> tuple[int, str, str]:
    """main() in this process (no start-up cost); (exit code, stdout, stderr)."""
    from coopdrake.experiments.cli import main

    try:
        code = main([str(argument) for argument in arguments])
    except SystemExit as exit:  # argparse
        code = exit.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def interrupt_after_first_case(*arguments, out: Path) -> tuple[int, str]:
    """Runs ``coopdrake *arguments``, sends Ctrl-C once a case is written
    below ``out``/cases; (exit code, stderr)."""
    process = subprocess.Popen(
        [COOPDRAKE, *map(str, arguments)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((out / "cases").glob("*.json")):
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    return process.returncode, stderr
