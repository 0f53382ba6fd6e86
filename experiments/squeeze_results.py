"""Checks, summary, columns and plot of a point-contact (squeeze) case.

Notation: O object frame, N_i the inner normal of face i (in O), F_i the
fingertip centers; forces in N, lengths in m.

- Slip of contact i: the tangential drift of its fingertip on the face since
  the grasp (the end of the handover), |P_i (p_OF_i(t) - p_OF_i(t_grasp))|
  with P_i = I - N_i N_i^T. For a sphere on a flat face it is the contact
  point's drift.
- Friction usage: |f_t| / (mu f_n) with the plant's mu, over the samples
  after the grasp where the fingertip presses (f_n > CONTACT_FORCE_N).
"""

import numpy as np

from coopdrake.diagrams import signals
from coopdrake.diagrams.contact_planning import check_holdable
from coopdrake.experiments.checks import Check, non_finite_count, position_errors
from coopdrake.experiments.figures import pyplot, write_figure

#: A fingertip presses on its face when its normal force exceeds this (N).
CONTACT_FORCE_N = 0.5


def slips(log: dict, normals_O, after) -> np.ndarray:
    """Slip (T, N) of each contact (m), from the first sample in ``after``."""
    tips = log[signals.FINGERTIP_POSITIONS].reshape(len(log[signals.TIME]), -1, 3)
    start = int(np.argmax(after))
    drift = tips - tips[start]
    normals = np.asarray(normals_O)
    tangential = drift - np.einsum("tij,ij->ti", drift, normals)[..., None] * normals
    result = np.linalg.norm(tangential, axis=2)
    result[~after] = 0.0
    return result


def friction_usage(log: dict, mu: float, after) -> np.ndarray:
    """Largest |f_t| / (mu f_n) of each contact while it presses (nan if never)."""
    normal = log[signals.CONTACT_NORMAL_FORCES]
    tangential = log[signals.CONTACT_TANGENTIAL_FORCES]
    pressing = (normal > CONTACT_FORCE_N) & after[:, None]
    usage = np.where(pressing, tangential / (mu * np.maximum(normal, 1e-12)), 0.0)
    return np.where(pressing.any(axis=0), usage.max(axis=0), np.nan)


def evaluate_squeeze_case(stack, log: dict, windows) -> tuple[list[Check], dict]:
    """The squeeze case's checks and its summary fields (module docstring)."""
    scenario, cooperative = stack.scenario, stack.cooperative
    contact = scenario.contact
    normals = cooperative.normals_O
    count = len(normals)
    after_grasp = windows.stepped & (log[signals.TIME] >= contact.handover_s)
    slip = slips(log, normals, after_grasp)
    rest = windows.at_rest
    allocated = log[signals.ALLOCATED_FORCES][rest].mean(axis=0).reshape(count, 3)
    desired_normal = np.einsum("ij,ij->i", allocated, normals)
    measured_normal = log[signals.CONTACT_NORMAL_FORCES][rest].mean(axis=0)
    hold = log[signals.HOLD_FORCES][rest].mean(axis=0).reshape(count, 3)
    usage = friction_usage(log, contact.mu, after_grasp)
    position_error = float(position_errors(log)[windows.stepped].max())
    checks = [
        Check("finite", non_finite_count(log), 0),
        Check("held.max_slip_m", float(slip.max()), contact.slip_limit_m),
        Check(
            "held.object_position_error_m",
            position_error,
            scenario.checks.position_error_m,
        ),
        *normal_force_checks(measured_normal, desired_normal, contact),
    ]
    fields = {
        "method": contact.method,
        "mu": contact.mu,
        "allocator_mu": contact.believed_mu,
        "hold_margin": contact.hold_margin,
        "max_slip_m": float(slip.max()),
        "squeeze_N": float(np.einsum("ij,ij->", hold, normals)),
        "least_squeeze_by_method_N": check_holdable(scenario, cooperative),
        "object_position_error_m": position_error,
        "contacts": [
            {
                "desired_normal_N": float(desired_normal[i]),
                "measured_normal_N": float(measured_normal[i]),
                "max_slip_m": float(slip[:, i].max()),
                "max_friction_usage": None if np.isnan(usage[i]) else float(usage[i]),
            }
            for i in range(count)
        ],
    }
    return checks, fields


def normal_force_checks(measured_normal, desired_normal, contact) -> list[Check]:
    """``contact<i>.normal_force_rel_error``: |measured - desired| / desired
    of each contact's mean normal force at rest (N / N)."""
    checks = []
    for index, (measured, desired) in enumerate(
        zip(measured_normal, desired_normal, strict=True)
    ):
        error = abs(measured - desired) / max(desired, 1e-9)
        checks.append(
            Check(
                f"contact{index + 1}.normal_force_rel_error",
                float(error),
                contact.normal_force_tolerance,
            )
        )
    return checks


def _plot_slip(ax, times, slip_mm, limit_m: float) -> None:
    """One contact's slip (mm) with its limit, from 0 to at least 1.5x the
    limit: no slip must not fill the axis with round-off."""
    limit_mm = 1000.0 * limit_m
    ax.plot(times, slip_mm, label="tangential slip on the face")
    ax.axhline(limit_mm, color="red", lw=0.8, label="slip limit")
    ax.set_ylim(0.0, max(1.5 * limit_mm, 1.1 * float(np.nanmax(slip_mm))))
    ax.set_ylabel("slip (mm, in O)")
    ax.set_xlabel("time (s)")
    ax.legend(loc="best", fontsize=8)


def plot_squeeze(result, path, stack) -> None:
    """Rows: desired vs measured normal force, friction usage with the 1.0
    line, slip (mm); one column per contact."""
    plt = pyplot()
    log = result.log
    scenario = stack.scenario
    contact = scenario.contact
    normals = stack.cooperative.normals_O
    count = len(normals)
    times = log[signals.TIME]
    stepped = times >= scenario.time_step * (1.0 - 1e-9)
    after = stepped & (times >= contact.handover_s)
    allocated = log[signals.ALLOCATED_FORCES].reshape(len(times), count, 3)
    slip = slips(log, normals, after)
    figure, axes = plt.subplots(3, count, figsize=(5 * count, 8), sharex=True)
    for i in range(count):
        ax = axes[0, i]
        ax.plot(
            times[stepped],
            log[signals.CONTACT_NORMAL_FORCES][stepped, i],
            label="measured",
        )
        ax.plot(times, allocated[:, i] @ normals[i], "--", label="allocated")
        ax.set_title(f"contact {i + 1}: normal force")
        ax.set_ylabel("f_n, along the face normal (N)")
        ax.legend(loc="best", fontsize=8)
        normal = log[signals.CONTACT_NORMAL_FORCES][:, i]
        usage = np.where(
            normal > CONTACT_FORCE_N,
            log[signals.CONTACT_TANGENTIAL_FORCES][:, i]
            / (contact.mu * np.maximum(normal, 1e-12)),
            np.nan,
        )
        ax = axes[1, i]
        ax.plot(times[stepped], usage[stepped], label="friction usage")
        ax.axhline(1.0, color="red", lw=0.8, label="cone edge")
        ax.set_ylabel("|f_t| / (mu f_n) (1)")
        ax.set_ylim(0.0, 1.2)
        ax.legend(loc="best", fontsize=8)
        _plot_slip(axes[2, i], times, 1000.0 * slip[:, i], contact.slip_limit_m)
        for row in range(3):
            axes[row, i].grid(True, alpha=0.3)
    figure.suptitle(
        f"{result.name}: {contact.method}, hold margin {contact.hold_margin:g},"
        f" mu {contact.mu:g} (allocator {contact.believed_mu:g})"
    )
    write_figure(plt, figure, path, dpi=110)


def squeeze_plots(stack, result) -> dict:
    """{file suffix: write(path)}: the normal-force, usage and slip plot."""
    return {"": lambda path: plot_squeeze(result, path, stack)}
