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
