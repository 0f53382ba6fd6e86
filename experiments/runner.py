"""The one runner: build, simulate, check and write the cases of a command.

A case is one simulation of a stack (``case_kinds.case_kind`` picks which).
Its summary holds its named checks (``experiments/checks.py``), whether they
passed, how many samples were at rest (the last
``checks.averaging_window_s`` after the plant's first step and after the
commanded motion), the fields of its kind of stack (for welded grasps: the
mean desired and measured wrench of each arm at rest, (f; t) on the object
at its grasp, in the object frame, N and N·m), the real-time factor and the
resolved scenario as YAML text. A simulation that a system stops (a
RuntimeError, such as a solver that fails) keeps its log to that time, is
checked on it, fails, and says why in ``error``: one line, no traceback.

Files per case (prefix = case name): ``.png`` plots, ``.npz`` (every logged
signal, plus ``columns``: JSON naming each signal's columns with units and
frames), ``.html`` (Meshcat replay, unless ``html=False``). Per run: the
stack's graphs (``diagram.svg``, ``allocator.svg``, ...) and
``control_diagram.svg`` (and ``.dot``), and ``summary.json``, rewritten
atomically after every case so that an interrupted run keeps what finished.
"""

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopdrake.diagrams import signals
from coopdrake.diagrams.graphviz import export_control_graph, export_graph
from coopdrake.diagrams.ros_description import PARSER_WARNINGS
from coopdrake.diagrams.scenario import Scenario, scenario_to_yaml
from coopdrake.diagrams.stack import Stack, logged_signals, make_simulator
from coopdrake.diagrams.visualization import (
    set_three_quarter_view,
    start_meshcat,
    write_replay,
)
from coopdrake.experiments.case_kinds import CaseKind, case_kind, format_cases
from coopdrake.experiments.checks import MIN_REST_SAMPLES, case_windows
from coopdrake.experiments.interrupts import (
    INTERRUPTED_EXIT_CODES,
    NEVER,
    Interrupted,
)
from coopdrake.experiments.outputs import (
    atomic_write,
    check_writable,
    output_lock,
    remove_previous_outputs,
    report_interruption,
    save_log_npz,
    versions,
    write_json,
)
from coopdrake.experiments.pipeline import plan_command
from coopdrake.experiments.verbosity import note, quiet

#: Exit codes of every command (143 after SIGTERM: INTERRUPTED_EXIT_CODES).
EXIT_PASSED, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Every command writes below this folder unless told otherwise.
DEFAULT_OUT = Path("coopdrake-out")


@dataclass
class CaseResult:
    """One simulated case: its name, summary and logged signals (name ->
    samples (T, n); ``time`` -> (T,), s)."""

    name: str
    summary: dict
    log: dict


def build_case(scenario: Scenario, *, meshcat=None) -> Stack:
    """The stack of one resolved case. Every check that needs the built
    models runs here (model files, meshes, the grasps' inverse kinematics):
    a command builds all its cases before it removes anything."""
    return case_kind(scenario).build(scenario, meshcat=meshcat)


def simulate_stack(stack: Stack, *, name: str, progress=None, stop=NEVER) -> CaseResult:
    """Simulates one built case to its duration; its result.

    Args:
        progress: called as progress(simulated_s, duration_s) every 0.1 s of
            simulated time.
        stop: asked (``StopRequests.check``) every 0.1 s of simulated time.
    """
    scenario = stack.scenario
    simulator = make_simulator(stack)
    if stack.visualizer is not None:
        stack.visualizer.StartRecording()
    duration = scenario.duration
    start = time.perf_counter()
    error = None
    try:
        for now in np.linspace(0.0, duration, max(2, int(duration / 0.1) + 1))[1:]:
            simulator.AdvanceTo(now)
            stop.check()
            if progress is not None:
                progress(now, duration)
    except RuntimeError as failure:  # a system that cannot go on (a solver)
        error = (
            f"the simulation stopped at t = {simulator.get_context().get_time():.4g}"
            f" s: {' '.join(str(failure).split())}"
        )
    wall = time.perf_counter() - start
    log = logged_signals(stack.logs, simulator.get_context())
    summary = summarize(case_kind(scenario), stack, log, name=name, wall_seconds=wall)
    if error is not None:
        summary |= {"passed": False, "error": error}
    return CaseResult(name, summary, log)


def simulate_case(
    scenario: Scenario, *, name: str, meshcat=None, progress=None, stop=NEVER
) -> tuple[Stack, CaseResult]:
    """Builds and simulates one resolved case (``build_case``,
    ``simulate_stack``); the stack and its result."""
    stack = build_case(scenario, meshcat=meshcat)
    return stack, simulate_stack(stack, name=name, progress=progress, stop=stop)


def summarize(kind: CaseKind, stack, log: dict, *, name: str, wall_seconds: float):
    """The summary of one case (see the module docstring). A run stopped
    before MIN_REST_SAMPLES samples after the plant's first step (an LCM
    process's safety stop) has no checks and has not passed."""
    scenario = stack.scenario
    checks, fields, rest_samples = [], {}, 0
    times = log[signals.TIME]
    stepped = int(np.sum(times >= scenario.time_step * (1.0 - 1e-9)))
    if stepped >= MIN_REST_SAMPLES:
        windows = case_windows(scenario, times)
        checks, fields = kind.evaluate(stack, log, windows)
        rest_samples = int(windows.at_rest.sum())
    else:
        fields = {
            "note": f"no checks: the run ended after {stepped} log samples (they"
            f" need {MIN_REST_SAMPLES})"
        }
    return {
        "name": name,
        "stack": kind.name,
        "passed": bool(checks) and all(check.passed for check in checks),
        "checks": {check.name: check.to_json() for check in checks},
        "rest_samples": rest_samples,
        **fields,
        "real_time_factor": scenario.duration / wall_seconds,
        "wall_seconds": wall_seconds,
        "q0": initial_configurations(stack),
        "scenario": scenario_to_yaml(scenario),
    }


def initial_configurations(stack) -> dict:
    """Each arm's solved grasp configuration q0 (rad), by the model's joint
    names: {arm: {joint: q}}; {} for a stack without the plant."""
    if stack.cooperative is None:
        return {}
    return {
        arm.name: dict(zip(arm.joint_names, map(float, arm.q0), strict=True))
        for arm in stack.cooperative.arms
    }


def case_plots(stack, result: CaseResult, *, plots: bool) -> dict:
    """{file name: write(path)} of the case's plots (none without ``plots``)."""
    if not plots:
        return {}
    kind = case_kind(stack.scenario)
    return {
        f"{result.name}{suffix}.png": plot
        for suffix, plot in kind.plots(stack, result).items()
    }


def write_case_files(stack, result: CaseResult, out_dir: Path, *, plots=True):
    """``<name>.npz`` and (with ``plots``) the case's plots ``<name>*.png``;
    their names."""
    save_log_npz(out_dir / f"{result.name}.npz", result.log, stack.signal_columns())
    files = [f"{result.name}.npz"]
    for name, plot in case_plots(stack, result, plots=plots).items():
        atomic_write(out_dir / name, plot)
        files.append(name)
    return files


def export_diagrams(stack: Stack, out_dir: Path) -> tuple[list, list]:
    """The stack's graphs (``Stack.graphs``) and ``control_diagram``.

    Returns:
        (file names written, notes on rendering where Graphviz is missing).
    """
    files, notes = [], []
    exports = [
        export_graph(system, out_dir / name, max_depth=depth)
        for name, (system, depth) in stack.graphs().items()
    ]
    diagram, boundary_outputs = stack.control_graph()
    exports.append(
        export_control_graph(diagram, out_dir / "control_diagram", boundary_outputs)
    )
    for written in exports:
        files += [path.name for path in (written["dot"], written["svg"]) if path]
        if written["note"]:
            notes.append(written["note"])
    return files, notes


def scene_points(stack: Stack) -> np.ndarray:
    """The arm bases and the object's start, (N + 1, 3), m, in W."""
    scenario = stack.scenario
    bases = [arm.X_WA.GetDeterministicValue().translation() for arm in scenario.arms]
    return np.array([*bases, stack.cooperative.X_WO.translation()])


def planned_files(stack, result: CaseResult, *, replay, graphs, plots) -> list:
    """The names of the files ``_write_case`` may write for ``result``,
    listed in the summary before any is written."""
    names = [f"{result.name}.npz", *case_plots(stack, result, plots=plots)]
    if replay:
        names.append(f"{result.name}.html")
    if graphs:
        for stem in [*stack.graphs(), "control_diagram"]:
            names += [f"{stem}.dot", f"{stem}.svg"]
    return names


def _write_case(stack, result, out_dir: Path, meshcat, *, first: bool, plots: bool):
    """A finished case's files (and, for the first, the graphs); (file
    names, notes)."""
    files = write_case_files(stack, result, out_dir, plots=plots)
    if meshcat is not None:
        set_three_quarter_view(meshcat, scene_points(stack))
        write_replay(stack.visualizer, meshcat, out_dir / f"{result.name}.html")
        files.append(f"{result.name}.html")
    notes = []
    if first:
        graph_files, notes = export_diagrams(stack, out_dir)
        files += graph_files
    return files, notes


def _save_summary(summary: dict, out_dir: Path, **changes) -> None:
    """Updates the run summary, recomputes ``passed`` and writes it."""
    summary.update(changes)
    # Every model file this process parsed, and Drake's warnings on it.
    summary["parser_warnings"] = dict(PARSER_WARNINGS)
    summary["passed"] = summary["complete"] and all(
        case["passed"] for case in summary["cases"]
    )
    write_json(out_dir / "summary.json", summary)


def _record_case(summary, stack, result, out_dir: Path, meshcat, *, first, plots):
    """Writes a finished case (its files listed before they are written, so
    that a rerun removes them even after a kill -9) and adds it to the
    summary."""
    written = summary["files"]
    planned = planned_files(
        stack, result, replay=meshcat is not None, graphs=first, plots=plots
    )
    _save_summary(summary, out_dir, files=written + planned)
    files, notes = _write_case(
        stack, result, out_dir, meshcat, first=first, plots=plots
    )
    summary["notes"] += notes
    summary["cases"].append(result.summary)
    _save_summary(summary, out_dir, files=written + files)


def new_summary(command: str) -> dict:
    """A run summary before its first case (``run_cases``)."""
    return {
        "command": command,
        "versions": versions(),
        "passed": False,
        "complete": False,
        "interrupted": False,
        "cases": [],
        "files": [],
        "notes": [],
    }


def run_cases(
    command: str, cases, out_dir: Path, *, html=True, plots=True, progress=None,
    stop=NEVER,
):  # fmt: skip
    """Runs (name, scenario) cases into out_dir; returns the run summary.

    The run summary has ``command``, ``versions``, ``cases`` (their
    summaries), ``files``, ``passed`` (every case passed), ``complete`` and
    ``interrupted``. A stop request (Ctrl-C or SIGTERM, ``stop``) ends the
    run at the next 0.1 s of simulated time or finished case, keeping what
    finished (``interrupted: true``, ``signal``).

    Args:
        html: write each case's Meshcat replay (.html).
        plots: write each case's plots (.png).
        progress: a factory progress(label) -> callable(simulated, duration).
    """
    meshcat = start_meshcat() if html else None
    stacks = [build_case(scenario, meshcat=meshcat) for _, scenario in cases]
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_previous_outputs(out_dir)  # only once every case has been built
    summary = new_summary(command)
    try:
        for index, ((name, _), stack) in enumerate(zip(cases, stacks, strict=True), 1):
            if meshcat is not None:
                meshcat.Delete()
            label = f"{command} case {index}/{len(cases)} {name}"
            result = simulate_stack(
                stack,
                name=name,
                progress=progress(label) if progress else None,
                stop=stop,
            )
            _record_case(
                summary, stack, result, out_dir, meshcat,
                first=index == 1, plots=plots,
            )  # fmt: skip
            stop.check()
    except Interrupted as interruption:
        _save_summary(summary, out_dir, interrupted=True, signal=interruption.signal)
        return summary
    _save_summary(summary, out_dir, complete=True)
    return summary


def record_run(
    command: str, stack, result: CaseResult, out_dir: Path, *, interrupted=None,
    plots=True,
):  # fmt: skip
    """Writes the run of one case that did not come from ``run_cases`` (an
    LCM process): its files (plots with ``plots``), graphs and summary.json;
    returns the summary. ``interrupted``: the signal's name when it was
    stopped early."""
    summary = new_summary(command)
    summary["interrupted"] = interrupted is not None
    if interrupted:
        summary["signal"] = interrupted
    _record_case(summary, stack, result, out_dir, None, first=True, plots=plots)
    _save_summary(summary, out_dir, complete=interrupted is None)
    return summary


def failed_checks(summary: dict) -> list[str]:
    """One line per failed check: case, check, value, limit; first, a
    case's simulation error, if it stopped early."""

    def number(value) -> str:
        return f"{value:.4g}" if isinstance(value, float | int) else str(value)

    errors = [
        f"check failed: case {case['name']}: {case['error']}"
        for case in summary["cases"]
        if "error" in case
    ]
    return errors + [
        f"check failed: case {case['name']}: {name} = {number(check['value'])}"
        f" (limit {number(check['limit'])})"
        for case in summary["cases"]
        for name, check in case["checks"].items()
        if not check["passed"]
    ]


def exit_code(summary: dict) -> int:
    """0 passed, 1 a check failed, 130 interrupted (143 by SIGTERM)."""
    if summary["interrupted"]:
        return INTERRUPTED_EXIT_CODES[summary.get("signal", "SIGINT")]
    return EXIT_PASSED if summary["passed"] else EXIT_FAILED


class Progress:
    """One status line on stderr, rewritten in place on a terminal."""

    def __init__(self, label: str):
        self._label = label
        self._tty = sys.stderr.isatty()
        self._next = 0.0

    def __call__(self, simulated: float, duration: float) -> None:
        done = simulated >= duration - 1e-9
        if self._tty:
            end = "\n" if done else ""
            print(
                f"\r{self._label}: {simulated:5.1f} / {duration:g} s",
                end=end,
                file=sys.stderr,
                flush=True,
            )
        elif simulated >= self._next or done:
            print(f"{self._label}: {simulated:.1f} / {duration:g} s", file=sys.stderr)
            self._next = simulated + max(1.0, duration / 4)


def run_experiment(arguments, stop=NEVER) -> int:
    """A simulating command from its parsed arguments: plan (exit 2 on bad
    input before anything is simulated), run, print; the exit code."""
    cases = plan_command(arguments)
    check_writable(arguments.out)
    with output_lock(arguments.out, arguments.command):
        summary = run_cases(
            arguments.command,
            cases,
            arguments.out,
            html=not arguments.no_html,
            plots=not arguments.no_plots,
            progress=None if quiet() else Progress,
            stop=stop,
        )
    if summary["cases"]:
        print(format_cases(summary["cases"]))
    for text in summary["notes"]:
        note(text)
    note(f"wrote {arguments.out}/summary.json")
    for line in failed_checks(summary):
        print(f"coopdrake: {line}", file=sys.stderr)
    report_interruption(summary)
    return exit_code(summary)
