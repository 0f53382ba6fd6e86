import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_allocator_stability_example_reports_both_cases_stable():
    output = subprocess.run(
        [sys.executable, str(EXAMPLES / "allocator_stability.py")],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert output.count("stable: True") == 2
    assert "26.007" in output and "7.396" in output
