"""What a comparison of allocation strategies measures in one case.

Every metric is computed from the case's log (``CooperativeStack.logs``:
signal name -> samples (T, n), ``log[signals.TIME]`` the sample times, s) and the
arms' effort limits, the same way for every strategy. Wrenches are (f; t)
on the object at each grasp, in the object frame O, N and N·m; torques are
the joint torques each arm's controller commands, N·m.

Windows (``checks.sample_windows``): *at rest* is the last averaging window
after the commanded motion; *after start-up* skips the first
``checks.torque_clip_grace_s`` (the controllers pull the arms onto the
object there); *settled* starts ``checks.limit_settle_s`` after the last
limit change. Peaks are taken after start-up.

A metric that a case cannot have is not invented: ``qp_infeasible_s`` is 0
for strategies without a QP (they always produce a wrench).
"""

import math

import numpy as np

from coopdrake.diagrams import signals
from coopdrake.diagrams.signals import per_arm, per_arm_stack
from coopdrake.experiments.checks import (
    case_windows,
    limits_settle_time,
    position_errors,
)
from coopdrake.systems.internal_wrench_monitor import force_torque_norms

#: The metrics every case reports, in the order of the table: name -> unit.
METRICS = {
    "internal_force_N": "N",
    "internal_torque_Nm": "N·m",
    "internal_force_peak_N": "N",
    "internal_force_mp_N": "N",
    "peak_torque_ratio": "",
    "effort_at_rest": "",
    "limit_ratio_settled": "",
    "limit_ratio_peak": "",
    "measured_limit_ratio_settled": "",
    "time_over_limit_s": "s",
    "object_position_error_peak_m": "m",
    "object_rotation_error_peak_rad": "rad",
    "wrench_rate_peak": "N/s",
    "torque_clipped_fraction": "",
    "qp_infeasible_s": "s",
}


def stacked_norms(h) -> tuple[np.ndarray, np.ndarray]:
    """|forces| (N) and |torques| (N·m) of each sample of stacked wrenches
    (T, 6N), as the internal-wrench monitor computes them (T,) each."""
    norms = np.array([force_torque_norms(sample) for sample in h])
    return norms[:, 0], norms[:, 1]


def internal_wrench_metrics(log: dict, at_rest, after_start) -> dict:
    """The internal wrench h - A* G h of the allocated wrenches (zero-offset
    decomposition, eq. (12)) and h - G^+ G h (Moore-Penrose):

    - ``internal_force_N``, ``internal_torque_Nm``: A*, mean at rest of the
      norms of ``stacked_norms``;
    - ``internal_force_peak_N``: A*, largest force norm after start-up;
    - ``internal_force_mp_N``: Moore-Penrose, mean force norm at rest.
    """
    force, torque = stacked_norms(log[signals.INTERNAL_WRENCH])
    force_mp, _ = stacked_norms(log[signals.INTERNAL_WRENCH_PINV])
    return {
        "internal_force_N": float(force[at_rest].mean()),
        "internal_torque_Nm": float(torque[at_rest].mean()),
        "internal_force_peak_N": float(force[after_start].max()),
        "internal_force_mp_N": float(force_mp[at_rest].mean()),
    }


def torque_ratios(log: dict, arm_names, effort_limits) -> np.ndarray:
    """|tau_j| / tau_max,j of every joint of every arm, (T, sum n_i)."""
    return np.hstack(
        [
            np.abs(log[per_arm(name, signals.JOINT_TORQUES)]) / np.asarray(limits)
            for name, limits in zip(arm_names, effort_limits, strict=True)
        ]
    )


def torque_metrics(log: dict, arm_names, effort_limits, at_rest, after_start):
    """- ``peak_torque_ratio``: largest |tau_j| / tau_max,j over joints and
      arms after start-up (1: some joint at its effort limit), and the same
      per arm as ``peak_torque_ratio.<arm>``;
    - ``effort_at_rest``: the effort sum_i sum_j (tau_j / tau_max,j)^2 of all
      joints, mean at rest (what MinimumEffort minimizes, its weight
      included).
    """
    ratios = torque_ratios(log, arm_names, effort_limits)
    metrics = {
        "peak_torque_ratio": float(ratios[after_start].max()),
        "effort_at_rest": float((ratios[at_rest] ** 2).sum(axis=1).mean()),
    }
    column = 0
    for name, limits in zip(arm_names, effort_limits, strict=True):
        columns = slice(column, column + len(limits))
        metrics[f"peak_torque_ratio.{name}"] = float(ratios[after_start, columns].max())
        column += len(limits)
    return metrics


def limit_metrics(log: dict, arm_names, settled, after_start, log_period: float):
    """Ratios |h_k| / hbar_k of each wrench entry to its limit (eq. (15)):

    - ``limit_ratio_settled``: allocated, largest over the settled samples;
    - ``limit_ratio_peak``: allocated, largest after start-up;
    - ``measured_limit_ratio_settled``: the wrist sensors' reading, largest
      over the settled samples;
    - ``time_over_limit_s``: how long, after start-up, some allocated ratio
      exceeds 1 (s, samples times the log period).

    NaN when no sample has settled (the run ends before the limits may).
    """
    limits = np.maximum(log[signals.WRENCH_LIMITS], 1e-12)
    allocated = np.abs(log[signals.ARM_WRENCHES]) / limits
    measured = per_arm_stack(log, arm_names, signals.MEASURED_WRENCH)
    measured = np.abs(measured) / limits
    worst, worst_measured = allocated.max(axis=1), measured.max(axis=1)

    def settled_max(ratio):
        return float(ratio[settled].max()) if settled.any() else math.nan

    return {
        "limit_ratio_settled": settled_max(worst),
        "limit_ratio_peak": float(worst[after_start].max()),
        "measured_limit_ratio_settled": settled_max(worst_measured),
        "time_over_limit_s": float((worst[after_start] > 1.0).sum() * log_period),
    }


def rotation_angles(quaternions_a, quaternions_b) -> np.ndarray:
    """The angle (rad, in [0, pi]) of the rotation between unit quaternions
    (w, x, y, z) sample by sample: 2 atan2(|vec(a* b)|, |w(a* b)|)."""
    a, b = np.asarray(quaternions_a), np.asarray(quaternions_b)
    w = np.sum(a * b, axis=1)
    vector = a[:, :1] * b[:, 1:] - b[:, :1] * a[:, 1:] - np.cross(a[:, 1:], b[:, 1:])
    return 2.0 * np.arctan2(np.linalg.norm(vector, axis=1), np.abs(w))


def motion_metrics(log: dict, after_start) -> dict:
    """- ``object_position_error_peak_m``: largest |p_WO - p_WO desired|
      after start-up, m;
    - ``object_rotation_error_peak_rad``: largest angle between R_WO and its
      desired value after start-up, rad;
    - ``wrench_rate_peak``: largest |Δf| / Δt of any allocated force entry
      between consecutive samples after start-up, N/s (the torque entries:
      ``torque_rate_peak``, N·m/s).
    """
    rotation = rotation_angles(
        log[signals.OBJECT_STATE][:, :4], log[signals.OBJECT_DESIRED_POSE][:, :4]
    )
    times = log[signals.TIME][after_start]
    h = log[signals.ARM_WRENCHES][after_start].reshape(len(times), -1, 6)
    dt = np.diff(times)[:, None, None]
    rate = np.abs(np.diff(h, axis=0)) / dt if len(times) > 1 else np.zeros((1, 1, 6))
    return {
        "object_position_error_peak_m": float(position_errors(log)[after_start].max()),
        "object_rotation_error_peak_rad": float(rotation[after_start].max()),
        "wrench_rate_peak": float(rate[:, :, :3].max()),
        "torque_rate_peak": float(rate[:, :, 3:].max()),
    }


def saturation_metrics(log: dict, arm_names, after_start, log_period: float):
    """- ``torque_clipped_fraction``: fraction of the samples after start-up
      at which some joint torque is clipped to its effort limit;
    - ``qp_infeasible_s``: how long LimitQP could not meet every limit (s;
      0 for strategies without a QP)."""
    clipped = per_arm_stack(log, arm_names, signals.TORQUE_SATURATED)
    infeasible = log.get(signals.ALLOCATOR_INFEASIBLE)
    return {
        "torque_clipped_fraction": float(clipped[after_start].any(axis=1).mean()),
        "qp_infeasible_s": (
            0.0 if infeasible is None else float(infeasible.sum() * log_period)
        ),
    }


def case_metrics(scenario, log: dict, arm_names, effort_limits) -> dict:
    """Every metric of one case (``METRICS`` and the per-arm extras):
    name -> value, in the units of the name."""
    windows = case_windows(scenario, log[signals.TIME])
    after_start = windows.stepped & (
        log[signals.TIME] >= scenario.checks.torque_clip_grace_s
    )
    settled = windows.stepped & (log[signals.TIME] >= limits_settle_time(scenario))
    period = scenario.log_period
    return {
        **internal_wrench_metrics(log, windows.at_rest, after_start),
        **torque_metrics(log, arm_names, effort_limits, windows.at_rest, after_start),
        **limit_metrics(log, arm_names, settled, after_start, period),
        **motion_metrics(log, after_start),
        **saturation_metrics(log, arm_names, after_start, period),
    }
