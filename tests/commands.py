"""Running the installed ``coopdrake`` command from tests."""

import subprocess
import sys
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
