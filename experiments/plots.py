"""Plots of a welded-grasp case (Figs. 5-7 of the IROS'15 paper and more).

``plot_case``: per arm, desired and measured f_z and t_x (on the object at
the grasp, in O; N and N·m) with the f_z limit under dynamic allocation, and
a third row with the internal-wrench monitor. ``plot_shares``: each arm's
share of the allocated f_z above its f_z limit.
"""

from pathlib import Path

import numpy as np

from coopdrake.diagrams import signals
from coopdrake.diagrams.signals import per_arm
from coopdrake.experiments.checks import f_z_shares
from coopdrake.experiments.figures import pyplot, write_figure
from coopdrake.systems.internal_wrench_monitor import grasp_pairs


def _stepped(log: dict, time_step: float) -> np.ndarray:
    """Samples after the plant's first step (no reaction force before it)."""
    return log[signals.TIME] >= time_step * (1.0 - 1e-9)


def plot_shares(result, path: Path, arm_names, time_step: float) -> None:
    """Each arm's share of the allocated f_z (its f_z over all arms') above
    its f_z limit (N): how dynamic allocation follows the limits."""
    plt = pyplot()
    log = result.log
    stepped = _stepped(log, time_step)
    times = log[signals.TIME][stepped]
    shares = f_z_shares(log, stepped)
    limits = log[signals.WRENCH_LIMITS][stepped][:, 2::6]
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for index, arm in enumerate(arm_names):
        (line,) = top.plot(times, shares[:, index], label=arm)
        bottom.plot(times, limits[:, index], color=line.get_color(), label=arm)
    top.set_ylabel("share of the allocated f_z (1)")
    top.legend(loc="best")
    bottom.set_ylabel("f_z limit hbar_z (N, in O)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    figure.suptitle(f"{result.name}: load shares and their limits")
    write_figure(plt, figure, path, dpi=110)


def _plot_wrench_panels(axes, log: dict, arm_names, stepped) -> None:
    """Rows 1-2: measured and desired f_z and t_x of each arm."""
    for column, arm in enumerate(arm_names):
        for row, (axis, label) in enumerate(((2, "f_z (N)"), (3, "t_x (N·m)"))):
            ax = axes[row, column]
            ax.plot(
                log[signals.TIME][stepped],
                log[per_arm(arm, signals.MEASURED_WRENCH)][stepped, axis],
                label="measured",
            )
            ax.plot(
                log[signals.TIME],
                log[per_arm(arm, signals.DESIRED_WRENCH)][:, axis],
                "--",
                label="desired",
            )
            if signals.WRENCH_LIMITS in log and row == 0:
                ax.plot(
                    log[signals.TIME],
                    log[signals.WRENCH_LIMITS][:, 6 * column + axis],
                    ":",
                    color="gray",
                    label="limit",
                )
            low, high = ax.get_ylim()
            if high - low < 1.0:  # keep round-off from filling the axis
                middle = 0.5 * (low + high)
                ax.set_ylim(middle - 0.5, middle + 0.5)
            ax.set_title(f"{arm}: {label.split()[0]}")
            ax.set_ylabel(f"{label}, on the object, in O")
            ax.legend(loc="best", fontsize=8)
            ax.grid(True, alpha=0.3)


def _plot_internal_panels(axes, log: dict, arm_names, stepped) -> None:
    """Row 3: the internal-wrench monitor (tensions; norms of h_int)."""
    times = log[signals.TIME][stepped]
    tensions = log[signals.INTERNAL_TENSIONS][stepped]
    ax = axes[2, 0]
    for pair, (i, j) in enumerate(grasp_pairs(len(arm_names))):
        ax.plot(times, tensions[:, pair], label=f"{arm_names[i]}-{arm_names[j]}")
    ax.set_ylabel("grasp-line tension (N)")
    ax.legend(loc="best", fontsize=8)
    norms = log[signals.INTERNAL_NORMS][stepped]
    for column in range(1, len(arm_names)):
        ax = axes[2, column]
        (force,) = ax.plot(times, norms[:, 0], label="|f_int| (N)")
        ax.set_ylabel("|f_int|, internal force (A*), N")
        # Forces and torques on their own axes: N and N·m never share a scale.
        torque_ax = ax.twinx()
        (torque,) = torque_ax.plot(
            times, norms[:, 1], color="tab:orange", label="|t_int| (N·m)"
        )
        torque_ax.set_ylabel("|t_int|, internal torque (A*), N·m")
        ax.legend(handles=[force, torque], loc="best", fontsize=8)
    for ax in axes[2]:
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("time (s)")


def plot_case(result, path: Path, arm_names, time_step: float) -> None:
    """The case's wrench plot (module docstring)."""
    plt = pyplot()
    log = result.log
    stepped = _stepped(log, time_step)
    figure, axes = plt.subplots(
        3, len(arm_names), figsize=(5 * len(arm_names), 8.5), sharex=True, squeeze=False
    )
    _plot_wrench_panels(axes, log, arm_names, stepped)
    _plot_internal_panels(axes, log, arm_names, stepped)
    summary = result.summary
    if summary.get("beta"):
        lam = ", ".join(f"{value:g}" for value in summary["lam"])
        beta = ", ".join(f"{value:.3g}" for value in summary["beta"])
        figure.suptitle(f"{result.name}: beta = ({beta}), lambda = ({lam})")
    elif "allocation" in summary:
        figure.suptitle(f"{result.name}: {summary['allocation']} allocation")
    else:  # a run stopped before its checks could be evaluated
        figure.suptitle(f"{result.name}: {summary.get('note', 'not checked')}")
    write_figure(plt, figure, path, dpi=110)


def welded_plots(stack, result) -> dict:
    """{file suffix: write(path)}: the wrench plot, and with wrench limits
    the load-share plot."""
    arm_names = stack.arm_names
    time_step = stack.scenario.time_step
    plots = {"": lambda path: plot_case(result, path, arm_names, time_step)}
    if signals.WRENCH_LIMITS in result.log:
        plots["_shares"] = lambda path: plot_shares(result, path, arm_names, time_step)
    return plots
