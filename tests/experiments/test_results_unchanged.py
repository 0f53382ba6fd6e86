"""Five commands give the summaries recorded before the architecture moved
(tests/data/pinned_summaries.json): every number equal to 1e-9 relative,
where the pins were recorded (drake 1.51, OpenBLAS's Haswell kernels, which
tests/conftest.py selects for xdist's workers), and to 1e-6 elsewhere.

One change is by design: the limit-ratio checks now read max |h_k| / hbar_k
against 1 + eps (they read max |h_k| / ((1 + eps) hbar_k) against 1), so
their pinned values are the recorded ones times 1 + eps = 1.05.

Values that are themselves round-off (|G h - h_o| ~ 1e-15, phi's rise) get
an absolute floor of 1e-14; wall time, real-time factor and the scenario
text are not compared.
"""

import ctypes
import json
from importlib.metadata import version
from pathlib import Path

import pytest

from tests.commands import coopdrake

ROOT = Path(__file__).resolve().parents[2]
PINNED = json.loads((ROOT / "tests/data/pinned_summaries.json").read_text())
# New fields (which stack ran, which strategy) are not in the pinned summaries.
NOT_COMPARED = {
    "scenario", "wall_seconds", "real_time_factor", "stack", "allocation", "q0"
}  # fmt: skip
RELATIVE, ABSOLUTE = 1e-9, 1e-14
#: The pins were recorded with drake 1.51.1 and OpenBLAS's Haswell kernels
#: (tests/conftest.py selects them), where they hold to 1e-9. Newer Drake's
#: contact solver and numpy move the same runs by up to 1.2e-6 N (measured
#: on drake 1.58: internal force 13.1600901 vs 13.1600912 N), other kernels
#: by up to 1e-7 relative: there the comparison is to the physics, 1e-6
#: relative and 5e-6 absolute.
PINNED_DRAKE = "1.51."
PINNED_BLAS_CORE = "Haswell"
CROSS_VERSION = (1e-6, 5e-6)

COMMANDS = {
    "hold-beam": ["hold-beam", "--duration", "1"],
    "capacity-drop": ["capacity-drop", "--duration", "2"],
    "carry-beam": ["carry-beam", "--duration", "2"],
    "squeeze-box": ["squeeze-box", "--duration", "1.5"],
    "reach-out": [
        "carry",
        "--scenario",
        ROOT / "examples/scenarios/plate_reach_out.yaml",
        "--duration",
        "2",
    ],
}


def blas_core() -> str | None:
    """The kernels numpy's OpenBLAS runs in this process ("Haswell",
    "SkylakeX", ...), or None when that cannot be read."""
    import numpy  # noqa: F401  (loads its OpenBLAS)

    try:
        with open("/proc/self/maps") as maps:
            libraries = {
                line.split()[-1] for line in maps if "scipy_openblas64_" in line
            }
    except OSError:  # not Linux
        return None
    for library in libraries:
        corename = getattr(ctypes.CDLL(library), "scipy_openblas_get_corename64_", None)
        if corename is not None:
            corename.restype = ctypes.c_char_p
            return corename().decode()
    return None


def tolerances() -> tuple[float, float]:
    """(relative, absolute): the strict pair on the pinned Drake and BLAS
    kernels."""
    if version("drake").startswith(PINNED_DRAKE) and blas_core() == PINNED_BLAS_CORE:
        return RELATIVE, ABSOLUTE
    return CROSS_VERSION


def differences(pinned, found, path="", tolerance=None) -> list[str]:
    """Where ``found`` differs from ``pinned`` (numbers beyond the
    tolerances, anything else at all)."""
    if isinstance(pinned, dict):
        keys = (set(pinned) | set(found)) - NOT_COMPARED
        return [
            line
            for key in sorted(keys)
            for line in (
                [f"{path}/{key}: missing"]
                if key not in pinned or key not in found
                else differences(pinned[key], found[key], f"{path}/{key}", tolerance)
            )
        ]
    if isinstance(pinned, list):
        if len(pinned) != len(found):
            return [f"{path}: {len(found)} entries, pinned {len(pinned)}"]
        return [
            line
            for index, (a, b) in enumerate(zip(pinned, found, strict=True))
            for line in differences(a, b, f"{path}[{index}]", tolerance)
        ]
    if isinstance(pinned, bool) or not isinstance(pinned, int | float):
        return [] if pinned == found else [f"{path}: {found!r}, pinned {pinned!r}"]
    relative, absolute = tolerance or (RELATIVE, ABSOLUTE)
    if abs(found - pinned) <= relative * max(abs(pinned), abs(found)) + absolute:
        return []
    return [f"{path}: {found}, pinned {pinned}"]


def test_the_comparison_sees_a_change_of_one_part_in_a_billion():
    case = PINNED["hold-beam"][0]
    changed = json.loads(json.dumps(case))
    changed["arms"][0]["measured"][2] *= 1 + 3e-9
    assert differences(case, case) == []
    (line,) = differences(case, changed)
    assert line.startswith("/arms[0]/measured[2]: ")


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_summaries_equal_the_pinned_ones(tmp_path, name):
    result = coopdrake(*COMMANDS[name], "--no-html", "--no-plots", "--out", tmp_path)
    assert result.returncode in (0, 1), result.stderr
    found = json.loads((tmp_path / "summary.json").read_text())["cases"]
    assert differences(PINNED[name], found, tolerance=tolerances()) == []
