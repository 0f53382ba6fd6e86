"""The one runner: build, simulate, check and write the cases of a command.

A case is one simulation of ``build_cooperative_stack``. Its summary holds,
over the samples at rest (the last ``checks.averaging_window_s`` after the
plant's first step and after the commanded motion), the mean desired (sent
to the controllers) and measured wrench of each arm ((f; t) on the object at
its grasp, in the object frame, N and N·m), the largest |G h - h_o|, the
largest object position error (m), the real-time factor, its named checks
(``diagrams/checks.py``) and the resolved scenario as YAML text.

Files per case (prefix = case name): ``.png`` (desired and measured f_z and
t_x of each arm), ``.npz`` (every logged signal, plus ``columns``: JSON
naming each signal's columns with units and frames), ``.html`` (Meshcat
replay, unless ``html=False``). Per run: ``diagram.svg``, ``allocator.svg``
and ``control_diagram.svg`` (and ``.dot``), and ``summary.json``, rewritten
atomically after every case so that an interrupted run keeps what finished.
"""

import contextlib
import json
import os
import platform
import signal
import threading
import time
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

from coopdrake.diagrams.checks import case_checks, f_z_shares, sample_windows
from coopdrake.diagrams.cooperative_stack import (
    CooperativeStack,
    build_cooperative_stack,
)
from coopdrake.diagrams.graphviz import export_control_graph, export_graph
from coopdrake.diagrams.scenario import Scenario, scenario_to_yaml
from coopdrake.diagrams.squeeze_results import (
    plot_squeeze,
    squeeze_columns,
    squeeze_summary,
)
from coopdrake.diagrams.squeeze_stack import build_squeeze_stack
from coopdrake.diagrams.visualization import (
    set_three_quarter_view,
    start_meshcat,
    write_replay,
)
from coopdrake.systems.internal_wrench_monitor import grasp_pairs
from coopdrake.systems.wrench_convention import WRENCH_AXES

#: Exit codes of every command.
EXIT_PASSED, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def versions() -> dict:
    """The versions that made an output."""
    return {
        "coopdrake": version("coopdrake"),
        "drake": version("drake"),
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


@dataclass
class CaseResult:
    name: str
    summary: dict
    log: dict


def motion_end(scenario: Scenario) -> float:
    """When the commanded motion ends (s); 0 for a hold."""
    carry = scenario.carry
    return 0.0 if carry is None else carry.start + carry.duration


def make_simulator(stack) -> Simulator:
    """An initialized Simulator of a built stack, from its own context, with
    the scenario's integrator for continuous states (fixed step for explicit
    Euler)."""
    scenario = stack.scenario
    simulator = Simulator(stack.diagram, stack.create_context())
    if simulator.get_context().num_continuous_states():
        integrator = ResetIntegratorFromFlags(
            simulator, scenario.integrator, scenario.integrator_step
        )
        integrator.set_fixed_step_mode(scenario.integrator == "explicit_euler")
    simulator.Initialize()
    return simulator


def simulate_case(
    scenario: Scenario, *, name: str, meshcat=None, progress=None
) -> tuple[CooperativeStack, CaseResult]:
    """Builds and simulates one case; returns the stack and its result.

    Args:
        progress: called as progress(simulated_s, duration_s) every 0.1 s of
            simulated time.
    """
    build = build_cooperative_stack if scenario.contact is None else build_squeeze_stack
    stack = build(scenario, meshcat=meshcat)
    scenario = stack.scenario
    simulator = make_simulator(stack)
    if stack.visualizer is not None:
        stack.visualizer.StartRecording()
    duration = scenario.duration
    start = time.perf_counter()
    for now in np.linspace(0.0, duration, max(2, int(duration / 0.1) + 1))[1:]:
        simulator.AdvanceTo(now)
        if progress is not None:
            progress(now, duration)
    wall = time.perf_counter() - start
    context = simulator.get_context()
    log = {"time": stack.logs["object.state"].FindLog(context).sample_times()}
    for key, sink in stack.logs.items():
        log[key] = sink.FindLog(context).data().T
    summary = summarize(stack, log, name=name, wall_seconds=wall)
    return stack, CaseResult(name, summary, log)


def summarize(stack, log: dict, *, name: str, wall_seconds: float) -> dict:
    """The summary of one case (see the module docstring; point-contact
    cases have their own checks and fields, ``diagrams/squeeze_results.py``)."""
    scenario, cooperative = stack.scenario, stack.cooperative
    arm_names = [arm.name for arm in cooperative.arms]
    windows = sample_windows(
        log["time"],
        time_step=scenario.time_step,
        motion_end=motion_end(scenario),
        window=scenario.checks.averaging_window_s,
    )
    common = {
        "real_time_factor": scenario.duration / wall_seconds,
        "wall_seconds": wall_seconds,
        "scenario": scenario_to_yaml(scenario),
    }
    if scenario.contact is not None:
        checks, fields = squeeze_summary(stack, log, windows)
        return {
            "name": name,
            "passed": all(check.passed for check in checks),
            "checks": {check.name: check.to_json() for check in checks},
            "rest_samples": int(windows.at_rest.sum()),
            **fields,
            "object_position_error_m": checks[2].value,
            **common,
        }
    # G h = h_o holds for the allocator's own (believed) grasp points.
    checks, arms = case_checks(
        scenario, log, arm_names, stack.believed.p_OGs_O, windows
    )
    values = {check.name: check.value for check in checks}
    return {
        "name": name,
        "passed": all(check.passed for check in checks),
        "checks": {check.name: check.to_json() for check in checks},
        "beta": list(scenario.beta),
        "lam": list(scenario.compensation_weights or scenario.beta),
        "arms": arms,
        "rest_samples": int(windows.at_rest.sum()),
        "internal_wrench": internal_wrench_summary(log, windows),
        "max_grasp_residual": values["grasp_residual"],
        "object_position_error_m": values["object_position_error_m"],
        **common,
    }


def internal_wrench_summary(log: dict, windows) -> dict:
    """Means at rest and maxima after the first step of the monitor's
    outputs (grasp-line tensions in pair order (1,2), (1,3), ..., (2,3))."""
    tensions = log["internal.grasp_line_tensions"]
    norms = log["internal.norms"]
    return {
        "grasp_line_tensions_N": tensions[windows.at_rest].mean(axis=0).tolist(),
        "force_norm_N": float(norms[windows.at_rest, 0].mean()),
        "torque_norm_Nm": float(norms[windows.at_rest, 1].mean()),
        "max_force_norm_N": float(norms[windows.stepped, 0].max()),
        "max_torque_norm_Nm": float(norms[windows.stepped, 1].max()),
    }


def signal_columns(stack: CooperativeStack) -> dict:
    """Column names, with units and frames, of each logged signal."""
    arms = stack.cooperative.arms

    def wrench(what: str, where: str = "on O at the grasp, in O") -> list[str]:
        units = ["N"] * 3 + ["N·m"] * 3
        return [
            f"{axis}{what} ({unit}, {where})"
            for axis, unit in zip(WRENCH_AXES, units, strict=True)
        ]

    def stacked(what: str, unit: str | None = None) -> list[str]:
        columns = [f"{arm.name}.{column}" for arm in arms for column in wrench(what)]
        if unit is None:
            return columns
        return [f"{column.split(' (')[0]} ({unit})" for column in columns]

    pose = [f"q_WO_{c} (quaternion)" for c in "wxyz"] + [
        f"p_WO_{c} (m, in W)" for c in "xyz"
    ]
    columns = {
        "time": ["t (s)"],
        "desired_object_wrench": wrench("", "at O, in O"),
        "arm_wrenches": stacked(""),
        "static_arm_wrenches": stacked(""),
        "object.state": pose
        + [f"w_WO_{c} (rad/s, in W)" for c in "xyz"]
        + [f"v_WO_{c} (m/s, in W)" for c in "xyz"],
        "object.desired_pose": pose,
        "internal.grasp_line_tensions": [
            f"{arms[i].name}-{arms[j].name} tension (N)"
            for i, j in grasp_pairs(len(arms))
        ],
        "internal.wrench": stacked(" internal"),
        "internal.wrench_pinv": stacked(" internal, Moore-Penrose"),
        "internal.norms": ["|f_int| (N)", "|t_int| (N·m)"],
        "wrench_limits": stacked(" limit"),
        "allocator.state": stacked(" w"),
        "allocator.lyapunov_value": ["phi (N or N·m)"],
        "allocator.saturation": stacked(" |h|/hbar", "1"),
    }
    for arm in arms:
        joints = range(1, arm.num_joints + 1)
        columns[f"{arm.name}.state"] = [f"q{j} (rad)" for j in joints] + [
            f"v{j} (rad/s)" for j in joints
        ]
        columns[f"{arm.name}.desired_wrench"] = wrench("")
        columns[f"{arm.name}.measured_wrench"] = wrench("")
        columns[f"{arm.name}.true_wrench"] = wrench(", ideal sensor")
        columns[f"{arm.name}.joint_torques"] = [f"tau{j} (N·m)" for j in joints]
        columns[f"{arm.name}.torque_saturated"] = [f"clipped{j} (0/1)" for j in joints]
    return {
        key: value
        for key, value in columns.items()
        if key in stack.logs or key == "time"
    }


def atomic_write(path: Path, write) -> None:
    """Calls write(temporary_path), then renames it to ``path``."""
    temporary = path.with_name(f".{path.name}.partial")
    write(temporary)
    os.replace(temporary, path)


def write_json(path: Path, data: dict) -> None:
    """Writes JSON atomically (a partial file never appears)."""
    atomic_write(path, lambda p: p.write_text(json.dumps(data, indent=2) + "\n"))


def write_case_files(stack, result: CaseResult, out_dir: Path) -> list[str]:
    """``<name>.npz`` and ``<name>.png``; returns the file names."""
    contact = stack.scenario.contact is not None
    columns = squeeze_columns(stack) if contact else signal_columns(stack)
    arrays = {key.replace(".", "__"): value for key, value in result.log.items()}

    def save(path):
        with open(path, "wb") as file:
            np.savez_compressed(file, columns=json.dumps(columns), **arrays)

    atomic_write(out_dir / f"{result.name}.npz", save)
    arm_names = [arm.name for arm in stack.cooperative.arms]
    if contact:
        plot = lambda path: plot_squeeze(result, path, stack)  # noqa: E731
    else:
        plot = lambda path: plot_case(  # noqa: E731
            result, path, arm_names, stack.scenario.time_step
        )
    atomic_write(out_dir / f"{result.name}.png", plot)
    files = [f"{result.name}.npz", f"{result.name}.png"]
    if "wrench_limits" in result.log and not contact:
        shares = f"{result.name}_shares.png"
        atomic_write(
            out_dir / shares,
            lambda path: plot_shares(result, path, arm_names, stack.scenario.time_step),
        )
        files.append(shares)
    return files


def plot_shares(result: CaseResult, path: Path, arm_names, time_step: float) -> None:
    """Each arm's share of the allocated f_z (its f_z over all arms') above
    its f_z limit (N): how dynamic allocation follows the limits."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    log = result.log
    stepped = log["time"] >= time_step * (1.0 - 1e-9)
    times = log["time"][stepped]
    shares = f_z_shares(log, stepped)
    limits = log["wrench_limits"][stepped][:, 2::6]
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for index, arm in enumerate(arm_names):
        (line,) = top.plot(times, shares[:, index], label=arm)
        bottom.plot(times, limits[:, index], color=line.get_color(), label=arm)
    top.set_ylabel("share of the allocated f_z (1)")
    top.legend(loc="best")
    bottom.set_ylabel("f_z limit hbar_z (N)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    figure.suptitle(f"{result.name}: load shares and their limits")
    figure.tight_layout()
    figure.savefig(path, dpi=110, format="png")
    plt.close(figure)


def plot_case(result: CaseResult, path: Path, arm_names, time_step: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    log = result.log
    stepped = log["time"] >= time_step * (1.0 - 1e-9)
    figure, axes = plt.subplots(
        3, len(arm_names), figsize=(5 * len(arm_names), 8.5), sharex=True, squeeze=False
    )
    for column, arm in enumerate(arm_names):
        for row, (axis, label) in enumerate(((2, "f_z (N)"), (3, "t_x (N·m)"))):
            ax = axes[row, column]
            ax.plot(
                log["time"][stepped],
                log[f"{arm}.measured_wrench"][stepped, axis],
                label="measured",
            )
            ax.plot(
                log["time"],
                log[f"{arm}.desired_wrench"][:, axis],
                "--",
                label="desired",
            )
            if "wrench_limits" in log and row == 0:
                ax.plot(
                    log["time"],
                    log["wrench_limits"][:, 6 * column + axis],
                    ":",
                    color="gray",
                    label="limit",
                )
            low, high = ax.get_ylim()
            if high - low < 1.0:  # keep round-off from filling the axis
                middle = 0.5 * (low + high)
                ax.set_ylim(middle - 0.5, middle + 0.5)
            ax.set_title(f"{arm}: {label.split()[0]}")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
    # Third row: the internal-wrench monitor (tensions; norms of h_int).
    times = log["time"][stepped]
    tensions = log["internal.grasp_line_tensions"][stepped]
    ax = axes[2, 0]
    for pair, (i, j) in enumerate(grasp_pairs(len(arm_names))):
        ax.plot(times, tensions[:, pair], label=f"{arm_names[i]}-{arm_names[j]}")
    ax.set_ylabel("grasp-line tension (N)")
    ax.legend(loc="best", fontsize=8)
    norms = log["internal.norms"][stepped]
    for column in range(1, len(arm_names)):
        ax = axes[2, column]
        ax.plot(times, norms[:, 0], label="|f_int| (N)")
        ax.plot(times, norms[:, 1], label="|t_int| (N·m)")
        ax.set_ylabel("internal wrench (A*)")
        ax.legend(loc="best", fontsize=8)
    for ax in axes[2]:
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="best")
    lam = ", ".join(f"{value:g}" for value in result.summary["lam"])
    beta = ", ".join(f"{value:.3g}" for value in result.summary["beta"])
    figure.suptitle(f"{result.name}: beta = ({beta}), lambda = ({lam})")
    figure.tight_layout()
    figure.savefig(path, dpi=110, format="png")
    plt.close(figure)


def export_diagrams(stack: CooperativeStack, out_dir: Path) -> tuple[list, list]:
    """``diagram`` (two levels), ``allocator`` and ``control_diagram`` graphs.

    Returns:
        (file names written, notes on rendering where Graphviz is missing).
    """
    files, notes = [], []
    exports = [
        export_graph(stack.diagram, out_dir / "diagram", max_depth=1),
        export_control_graph(stack.diagram, out_dir / "control_diagram"),
    ]
    if isinstance(stack, CooperativeStack):
        exports.append(export_graph(stack.allocator, out_dir / "allocator"))
    for written in exports:
        files += [path.name for path in (written["dot"], written["svg"]) if path]
        if written["note"]:
            notes.append(written["note"])
    return files, notes


def scene_points(stack: CooperativeStack) -> np.ndarray:
    """The arm bases and the object's start, (N + 1, 3), m, in W."""
    scenario = stack.scenario
    bases = [arm.X_WA.GetDeterministicValue().translation() for arm in scenario.arms]
    return np.array([*bases, stack.cooperative.X_WO.translation()])


def remove_previous_outputs(out_dir: Path) -> None:
    """Deletes the files an earlier run listed in ``summary.json``."""
    summary = out_dir / "summary.json"
    try:
        listed = json.loads(summary.read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return
    for name in [*listed, summary.name]:
        if Path(name).name == name:  # never a path out of the folder
            (out_dir / name).unlink(missing_ok=True)


@contextlib.contextmanager
def interrupts_deferred():
    """Holds back Ctrl-C while a case's files and summary are written, so a
    case is either written whole or not at all; re-raises it afterwards.
    (Only the main thread receives signals; elsewhere it does nothing.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda *_: received.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def run_cases(command: str, cases, out_dir: Path, *, html: bool = True, progress=None):
    """Runs (name, scenario) cases into out_dir; returns the run summary.

    The run summary has ``command``, ``versions``, ``cases`` (their
    summaries), ``files``, ``passed`` (every case passed), ``complete`` and
    ``interrupted``. Ctrl-C stops the run after writing what finished
    (``interrupted: true``).

    Args:
        progress: a factory progress(label) -> callable(simulated, duration).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_previous_outputs(out_dir)
    meshcat = start_meshcat() if html else None
    summary = {
        "command": command,
        "versions": versions(),
        "passed": False,
        "complete": False,
        "interrupted": False,
        "cases": [],
        "files": [],
        "notes": [],
    }

    def save(**changes):
        summary.update(changes)
        summary["passed"] = summary["complete"] and all(
            case["passed"] for case in summary["cases"]
        )
        write_json(out_dir / "summary.json", summary)

    try:
        for index, (name, scenario) in enumerate(cases, start=1):
            if meshcat is not None:
                meshcat.Delete()
            label = f"{command} case {index}/{len(cases)} {name}"
            stack, result = simulate_case(
                scenario,
                name=name,
                meshcat=meshcat,
                progress=progress(label) if progress else None,
            )
            with interrupts_deferred():
                files = write_case_files(stack, result, out_dir)
                if meshcat is not None:
                    set_three_quarter_view(meshcat, scene_points(stack))
                    write_replay(stack.visualizer, meshcat, out_dir / f"{name}.html")
                    files.append(f"{name}.html")
                if index == 1:
                    graph_files, summary["notes"] = export_diagrams(stack, out_dir)
                    files += graph_files
                summary["cases"].append(result.summary)
                save(files=summary["files"] + files)
    except KeyboardInterrupt:
        save(interrupted=True)
        return summary
    save(complete=True)
    return summary


def failed_checks(summary: dict) -> list[str]:
    """One line per failed check: case, check, value, limit."""

    def number(value) -> str:
        return f"{value:.4g}" if isinstance(value, float | int) else str(value)

    return [
        f"check failed: case {case['name']}: {name} = {number(check['value'])}"
        f" (limit {number(check['limit'])})"
        for case in summary["cases"]
        for name, check in case["checks"].items()
        if not check["passed"]
    ]


def exit_code(summary: dict) -> int:
    """0 passed, 1 a check failed, 130 interrupted."""
    if summary["interrupted"]:
        return EXIT_INTERRUPTED
    return EXIT_PASSED if summary["passed"] else EXIT_FAILED
