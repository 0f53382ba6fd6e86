"""The experiments of the main job: run a stack, measure it, write its files.

A case is one simulation of ``build_cooperative_stack``. Its summary holds,
for the last second, the mean desired (sent to the controllers) and measured
wrench of each arm ((f; t) on the object at its grasp, in the object frame,
N and N·m), the largest |G h - h_o| over the run, the largest object position
error (m), the real-time factor, and the checks of its experiment.

Files per case (prefix = case name): ``.png`` (desired and measured f_z and
t_x of each arm, as Figs. 5-7 of the IROS'15 paper), ``.npz`` (every logged
signal), ``.html`` (Meshcat replay); per run: ``diagram.svg`` /
``allocator.svg`` (and ``.dot``) and ``summary.json``, written last and
atomically.
"""

import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

from coopdrake.diagrams.cooperative_stack import (
    CooperativeStack,
    build_cooperative_stack,
)
from coopdrake.diagrams.graphviz import export_graph
from coopdrake.diagrams.scenario import (
    CarryConfig,
    DynamicAllocationConfig,
    LimitChange,
    Scenario,
)
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.object_trajectory_source import minimum_jerk

#: The three load distributions of Sec. V (Figs. 5-7): (beta, lambda).
SECTION_V_CASES = (
    ((0.5, 0.5), (0.5, 0.5)),
    ((0.7, 0.3), (0.7, 0.3)),
    ((0.7, 0.3), (1.0, 0.0)),
)
#: Summaries average over this last stretch of a run (s).
AVERAGE_SECONDS = 1.0
#: Capacity drop: limits 50 N / 10 N·m per axis, arm 2's f_z 40 -> 12 N at 1 s.
CAPACITY_DROP_TIME = 1.0
#: Time after a limit change before limits are checked (s).
SETTLING_SECONDS = 0.5


def case_name(beta, lam) -> str:
    def text(values):
        return "-".join(f"{value:g}" for value in values)

    return f"beta_{text(beta)}_lam_{text(lam)}"


def carry_beam_scenario(base: Scenario) -> Scenario:
    """Lift the object 0.2 m and move it 0.2 m sideways in 3 s, then hold."""
    return dataclasses.replace(
        base, carry=base.carry or CarryConfig([0.0, 0.2, 0.2], start=0.5, duration=3.0)
    )


def capacity_drop_scenario(base: Scenario) -> Scenario:
    """Dynamic allocation with scripted limits; arm 2's f_z limit drops at 1 s."""
    if base.dynamic_allocation is not None:
        return base
    per_arm = [50.0, 50.0, 50.0, 10.0, 10.0, 10.0]
    initial = per_arm * len(base.arms)
    initial[6 + 2] = 40.0
    config = DynamicAllocationConfig(
        K=100.0,
        epsilon=0.05,
        limits="scripted",
        initial_limits=initial,
        limit_changes=[
            LimitChange(
                start=CAPACITY_DROP_TIME, duration=0.0, arm=2, axis="f_z", value=12.0
            )
        ],
    )
    return dataclasses.replace(base, dynamic_allocation=config)


@dataclass
class CaseResult:
    name: str
    summary: dict
    log: dict


def simulate_case(
    scenario: Scenario, *, name: str, meshcat=None, progress=None
) -> tuple[CooperativeStack, CaseResult]:
    """Builds and simulates one case; returns the stack and its result.

    Args:
        progress: called as progress(simulated_s, duration_s) about ten times
            a second of wall time.
    """
    stack = build_cooperative_stack(scenario, meshcat=meshcat)
    simulator = Simulator(stack.diagram)
    if stack.diagram.CreateDefaultContext().num_continuous_states():
        integrator = ResetIntegratorFromFlags(
            simulator, scenario.integrator, scenario.integrator_step
        )
        integrator.set_fixed_step_mode(scenario.integrator == "explicit_euler")
    simulator.Initialize()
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
    log = {"time": stack.logs["arm_wrenches"].FindLog(context).sample_times()}
    for key, sink in stack.logs.items():
        log[key] = sink.FindLog(context).data().T
    summary = summarize(scenario, stack, log, name=name, wall_seconds=wall)
    return stack, CaseResult(name, summary, log)


def summarize(scenario, stack, log, *, name: str, wall_seconds: float) -> dict:
    """The summary of one case (see the module docstring)."""
    cooperative = stack.cooperative
    times = log["time"]
    last = times >= times[-1] - AVERAGE_SECONDS - 1e-9
    arms = [
        {
            "name": arm.name,
            "desired": log[f"{arm.name}.desired_wrench"][last].mean(axis=0).tolist(),
            "measured": log[f"{arm.name}.measured_wrench"][last].mean(axis=0).tolist(),
        }
        for arm in cooperative.arms
    ]
    G = grasp_matrix(cooperative.p_OGs_O)
    residual = log["arm_wrenches"] @ G.T - log["desired_object_wrench"]
    position = log["object.state"][:, 4:7]
    error = np.linalg.norm(
        position - desired_object_positions(scenario, cooperative, times), axis=1
    )
    torques = np.hstack([log[f"{arm.name}.joint_torques"] for arm in cooperative.arms])
    limits = np.concatenate(
        [arm.controller_plant.GetEffortUpperLimits() for arm in cooperative.arms]
    )
    signals = np.hstack([values for key, values in log.items() if key != "time"])
    summary = {
        "name": name,
        "beta": list(scenario.beta),
        "lam": list(scenario.compensation_weights or scenario.beta),
        "arms": arms,
        "max_grasp_residual": float(np.abs(residual).max()),
        "beam_position_error_m": float(error.max()),
        "real_time_factor": scenario.duration / wall_seconds,
        "max_joint_torque_ratio": float((np.abs(torques) / limits).max()),
        "torque_saturated": bool(
            np.hstack(
                [log[f"{arm.name}.torque_saturated"] for arm in cooperative.arms]
            ).any()
        ),
        "finite": bool(np.isfinite(signals).all()),
    }
    if scenario.dynamic_allocation is not None:
        summary.update(
            limit_checks(scenario, log, [arm.name for arm in cooperative.arms])
        )
    return summary


def limit_checks(scenario, log, arm_names) -> dict:
    """Largest |h| / ((1 + eps) hbar) once every limit change has settled.

    For the allocated wrenches (sent to the controllers) and the measured
    ones; also whether phi (errata item 5b) never rose.
    """
    config = scenario.dynamic_allocation
    changes_end = max(
        [change.start + change.duration for change in config.limit_changes] or [0.0]
    )
    settled_after = changes_end + SETTLING_SECONDS
    settled = log["time"] >= settled_after
    limits = (1.0 + config.epsilon) * np.maximum(log["wrench_limits"][settled], 1e-12)
    measured = np.hstack([log[f"{name}.measured_wrench"] for name in arm_names])
    phi = log["allocator.lyapunov_value"][:, 0]
    return {
        "settled_after_s": settled_after,
        "max_allocated_limit_ratio": float(
            (np.abs(log["arm_wrenches"][settled]) / limits).max()
        ),
        "max_measured_limit_ratio": float((np.abs(measured[settled]) / limits).max()),
        "lyapunov_max_rise": float(np.diff(phi[settled]).max(initial=0.0)),
    }


def desired_object_positions(scenario, cooperative, times) -> np.ndarray:
    """p_WO desired at each time (the carry profile, or the hold pose)."""
    start = cooperative.X_WO.translation()
    carry = scenario.carry
    if carry is None:
        return np.tile(start, (len(times), 1))
    s = np.array([minimum_jerk(t, carry.start, carry.duration)[0] for t in times])
    return start + s[:, None] * np.asarray(carry.displacement, dtype=float)


def write_case_files(result: CaseResult, out_dir: Path, arm_names) -> None:
    """``<name>.npz`` and ``<name>.png`` (f_z and t_x per arm)."""
    np.savez_compressed(
        out_dir / f"{result.name}.npz",
        **{key.replace(".", "__"): value for key, value in result.log.items()},
    )
    plot_case(result, out_dir / f"{result.name}.png", arm_names)


def plot_case(result: CaseResult, path: Path, arm_names) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    log = result.log
    # Reaction forces exist only after the plant's first step.
    stepped = log["time"] > 0.0
    figure, axes = plt.subplots(
        2, len(arm_names), figsize=(5 * len(arm_names), 6), sharex=True, squeeze=False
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
            if row == 1:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="best")
    lam = ", ".join(f"{value:g}" for value in result.summary["lam"])
    beta = ", ".join(f"{value:g}" for value in result.summary["beta"])
    figure.suptitle(f"{result.name}: beta = ({beta}), lambda = ({lam})")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def export_diagrams(stack: CooperativeStack, out_dir: Path) -> list[str]:
    """``diagram`` (whole stack, two levels) and ``allocator`` graphs; notes."""
    notes = []
    for written in (
        export_graph(stack.diagram, out_dir / "diagram", max_depth=1),
        export_graph(stack.allocator, out_dir / "allocator"),
    ):
        if written["note"]:
            notes.append(written["note"])
    return notes


def write_summary(path: Path, summary: dict) -> None:
    """Writes JSON atomically (a partial file never appears)."""
    temporary = path.with_suffix(".json.partial")
    temporary.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(temporary, path)


def format_table(cases: list[dict]) -> str:
    """A plain-text table of the case summaries."""
    lines = [
        "case                          arm   f_z des  f_z meas  t_x des  t_x meas"
        "  |Gh-h_o|   pos err (m)  RTF"
    ]
    for case in cases:
        for index, arm in enumerate(case["arms"]):
            first = index == 0
            lines.append(
                f"{case['name'] if first else '':<29} {arm['name']:<5}"
                f" {arm['desired'][2]:>8.3f} {arm['measured'][2]:>9.3f}"
                f" {arm['desired'][3]:>8.3f} {arm['measured'][3]:>9.3f}"
                + (
                    f"  {case['max_grasp_residual']:>8.1e}"
                    f"   {case['beam_position_error_m']:>10.2e}"
                    f"  {case['real_time_factor']:>4.2f}"
                    if first
                    else ""
                )
            )
    return "\n".join(lines)
