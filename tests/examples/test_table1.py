import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_table1_prints_the_computed_rows():
    output = subprocess.run(
        [sys.executable, str(EXAMPLES / "table1.py")],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert "A h_1 computed            0.000    6.087" in output
    assert (
        "C h_1 computed            0.000    7.000    0.000    0.000    0.000    4.000"
        in output
    )
    assert "22.591  10.812      3.298   1.413" in output
