"""Smoke tests of the examples, each run as a user would run it."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run_example(name: str, *arguments: str, check: bool = True):
    """Runs examples/<name> with this interpreter; returns the process."""
    return subprocess.run(
        [sys.executable, str(EXAMPLES / name), *arguments],
        check=check,
        capture_output=True,
        text=True,
    )
