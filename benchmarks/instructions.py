"""Instructions and simulated L1 misses per 1 ms plant step, by cachegrind.

    python -m benchmarks.instructions [--steps N] [--json FILE] [CASE ...]

CASE is ``static``, ``dynamic`` (the capacity drop) or ``baseline`` (the C++
PidController hold of the same plant); all three by default. Timing single
changes drowns in the machine's drift (two builds of one stack differ by up
to ~25 µs per step); valgrind's cachegrind counts the instructions and the
misses of its simulated L1 caches instead, the same on every run of the same
code. Each case runs twice under cachegrind, 0 and N plant steps after the
same warm-up, with a fixed hash seed and one OpenBLAS thread; the difference
over N is the count per step (three runs of the static case agreed to ±11
instructions per step of ~1.9 M). A run takes a few minutes (valgrind slows
Python ~50x); it needs ``valgrind`` on the PATH (exit 2 without it).
"""

import argparse
import gc
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from benchmarks.run import ROOT, machine, pid_hold_simulator, sec_v_case
from coopdrake.diagrams.scenario import DynamicNullSpace
from coopdrake.diagrams.stack import make_simulator
from coopdrake.experiments.case_kinds import build_welded_case
from coopdrake.experiments.outputs import write_json

CASES = ("static", "dynamic", "baseline")
WARM_UP_SECONDS = 0.02
STEP_SECONDS = 1e-3
#: cachegrind's summary lines and the keys they are reported under.
COUNTERS = {
    "I   refs": "instructions",
    "I1  misses": "i1_misses",
    "D1  misses": "d1_misses",
}


def make_case_simulator(case: str):
    """An initialized Simulator of ``case`` (see the module docstring)."""
    hold = sec_v_case(duration=2.0)
    if case == "baseline":
        return pid_hold_simulator(hold)
    if case == "dynamic":
        hold = sec_v_case("capacity-drop", DynamicNullSpace, duration=2.0)
    return make_simulator(build_welded_case(hold))


def run_steps(case: str, steps: int) -> float:
    """Warms ``case`` up, then advances it ``steps`` plant steps; returns the
    simulated time reached, s."""
    simulator = make_case_simulator(case)
    simulator.AdvanceTo(WARM_UP_SECONDS)
    # A full collection of the heap (modules, diagrams) would fall into a
    # counted run or not as the code's allocations shift; the warm-up's
    # objects are frozen out of it, each step's young objects still collected.
    gc.collect()
    gc.freeze()
    try:
        simulator.AdvanceTo(WARM_UP_SECONDS + steps * STEP_SECONDS)
    finally:
        gc.unfreeze()  # a caller in the same process keeps its collector
    return simulator.get_context().get_time()


def parse_summary(text: str) -> dict:
    """The totals of a cachegrind summary (its stderr), by ``COUNTERS`` key."""
    totals = {}
    for label, key in COUNTERS.items():
        match = re.search(rf"^==\d+== {re.escape(label)}:\s+([\d,]+)", text, re.M)
        if match is None:
            raise ValueError(f"cachegrind summary has no '{label}' line")
        totals[key] = int(match.group(1).replace(",", ""))
    return totals


def cachegrind_totals(case: str, steps: int) -> dict:
    """cachegrind's totals for one child process running ``run_steps``."""
    command = [
        "valgrind",
        "--tool=cachegrind",
        "--cache-sim=yes",
        "--cachegrind-out-file=/dev/null",
        sys.executable,
        "-m",
        "benchmarks.instructions",
        "--child",
        case,
        str(steps),
    ]
    # One thread: OpenBLAS's idle workers would add their own instructions.
    environment = dict(os.environ, PYTHONHASHSEED="0", OPENBLAS_NUM_THREADS="1")
    environment["PYTHONPATH"] = os.pathsep.join(
        filter(None, (str(ROOT), environment.get("PYTHONPATH")))
    )
    finished = subprocess.run(
        command, cwd=ROOT, env=environment, capture_output=True, text=True, check=False
    )
    if finished.returncode != 0:
        raise RuntimeError(
            f"{case}, {steps} steps under cachegrind exited {finished.returncode}:"
            f" {finished.stderr.strip().splitlines()[-1:]}"
        )
    return parse_summary(finished.stderr)


def per_step(case: str, steps: int) -> dict:
    """Counts per plant step of ``case``: (N steps - 0 steps) / N."""
    start, end = cachegrind_totals(case, 0), cachegrind_totals(case, steps)
    return {key: (end[key] - start[key]) / steps for key in COUNTERS.values()}


def format_counts(results: dict) -> str:
    lines = [
        f"Machine: {results['machine']}; {results['steps']} steps per case.",
        "",
        "| case | instructions per step | I1 misses | D1 misses |",
        "|---|---|---|---|",
    ]
    for case, counts in results["cases"].items():
        lines.append(
            f"| {case} | {counts['instructions']:,.0f} | {counts['i1_misses']:,.0f}"
            f" | {counts['d1_misses']:,.0f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.instructions")
    parser.add_argument("cases", nargs="*", metavar="CASE", help=", ".join(CASES))
    parser.add_argument("--steps", type=int, default=300, help="plant steps counted")
    parser.add_argument("--json", type=Path, help="write the counts here")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    arguments = parser.parse_args(argv)
    if arguments.child:
        case, steps = arguments.child
        run_steps(case, int(steps))
        return 0
    cases = arguments.cases or list(CASES)
    unknown = sorted(set(cases) - set(CASES))
    if unknown or arguments.steps < 1:
        print(
            f"python -m benchmarks.instructions: error: cases must be among"
            f" {', '.join(CASES)} and --steps >= 1, got {unknown or arguments.steps}",
            file=sys.stderr,
        )
        return 2
    if shutil.which("valgrind") is None:
        print(
            "python -m benchmarks.instructions: error: valgrind is not on the PATH",
            file=sys.stderr,
        )
        return 2
    results = {
        "machine": machine(),
        "steps": arguments.steps,
        "cases": {case: per_step(case, arguments.steps) for case in cases},
    }
    print(format_counts(results))
    if arguments.json:
        write_json(arguments.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
