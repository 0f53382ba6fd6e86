"""Named checks of a simulated case: data, not prints.

Each check is a name, a value, a limit and whether it passed (value <= limit;
a NaN never passes). A case passes when all of its checks do; the exit code
of every command and the ``passed`` fields of summary.json come from here.

Notation: W world, O object frame at its center of mass; wrenches (f; t) in
N and N·m on the object at each grasp, expressed in O. ``log`` maps each
signal name of ``CooperativeStack.logs`` to its samples (T, n), and
``log[signals.TIME]`` to the sample times (T,), s.
"""

import math
from dataclasses import dataclass

import numpy as np

from coopdrake.diagrams import signals
from coopdrake.diagrams.scenario import DynamicNullSpace
from coopdrake.diagrams.signals import per_arm, per_arm_stack
from coopdrake.systems.dynamic_allocator import MIN_WRENCH_LIMIT, lyapunov_value
from coopdrake.systems.grasp import grasp_matrix


@dataclass(frozen=True)
class Check:
    """One named check: passed when value <= limit."""

    name: str
    value: float
    limit: float

    @property
    def passed(self) -> bool:
        return bool(self.value <= self.limit)  # False for NaN

    def to_json(self) -> dict:
        value = self.value if math.isfinite(self.value) else str(self.value)
        return {"value": value, "limit": self.limit, "passed": self.passed}


@dataclass(frozen=True)
class Windows:
    """Boolean masks over the samples of a case (T,).

    - ``stepped``: taken after the plant's first step (Drake reports zero
      reaction forces before it, so the wrist sensors read only the tool's
      weight at t = 0);
    - ``at_rest``: stepped, after the commanded motion, and within the last
      averaging window of the run (all of the stepped samples when the run
      is shorter; the last window's, moving or not, when the run ends
      before the motion does).
    """

    stepped: np.ndarray
    at_rest: np.ndarray


def sample_windows(times, *, time_step: float, motion_end: float, window: float):
    """The Windows of samples at ``times`` (s)."""
    times = np.asarray(times, dtype=float)
    stepped = times >= time_step * (1.0 - 1e-9)
    last_window = stepped & (times >= times[-1] - window - 1e-9)
    at_rest = last_window & (times >= motion_end)
    return Windows(stepped=stepped, at_rest=at_rest if at_rest.any() else last_window)


def motion_end(scenario) -> float:
    """When the commanded motion ends (s); 0 for a hold."""
    carry = scenario.carry
    return 0.0 if carry is None else carry.start + carry.duration


def case_windows(scenario, times) -> Windows:
    """The Windows of a case's samples at ``times`` (s)."""
    return sample_windows(
        times,
        time_step=scenario.time_step,
        motion_end=motion_end(scenario),
        window=scenario.checks.averaging_window_s,
    )


#: A rest mean needs at least this many samples in the averaging window.
MIN_REST_SAMPLES = 10


def check_sampling(scenario) -> None:
    """Raises ValueError (before anything is simulated) when the loggers
    would sample below the plant's time step (every value repeated), or
    leave fewer than MIN_REST_SAMPLES samples in the averaging window (the
    last ``checks.averaging_window_s`` of the run after the first step)."""
    period, step = scenario.log_period, scenario.time_step
    if period < step * (1.0 - 1e-9):
        raise ValueError(
            f"log_period ({period:g} s) must be at least the time_step ({step:g} s):"
            " a finer sampling repeats each plant state"
        )
    window = min(scenario.checks.averaging_window_s, scenario.duration - step)
    samples = math.floor(window / period + 1e-9) + 1
    if samples < MIN_REST_SAMPLES:
        raise ValueError(
            f"log_period ({period:g} s) leaves {samples} samples in the averaging"
            f" window ({window:g} s of the {scenario.duration:g} s run); a rest mean"
            f" needs at least {MIN_REST_SAMPLES}: log_period <="
            f" {window / (MIN_REST_SAMPLES - 1):.3g} s"
        )


def non_finite_count(log: dict) -> int:
    """How many logged values are NaN or infinite."""
    return int(sum(np.size(v) - np.isfinite(v).sum() for v in log.values()))


def rest_means(log: dict, arm_names, at_rest) -> list[dict]:
    """Mean desired and measured wrench (6,) of each arm over ``at_rest``."""
    return [
        {
            "name": name,
            "desired": log[per_arm(name, signals.DESIRED_WRENCH)][at_rest]
            .mean(axis=0)
            .tolist(),
            "measured": log[per_arm(name, signals.MEASURED_WRENCH)][at_rest]
            .mean(axis=0)
            .tolist(),
        }
        for name in arm_names
    ]


def max_grasp_residual(log: dict, p_OGs_O) -> float:
    """max |G h - h_o| (N and N·m) of the allocated wrenches over the run."""
    G = grasp_matrix(p_OGs_O)
    residual = log[signals.ARM_WRENCHES] @ G.T - log[signals.DESIRED_OBJECT_WRENCH]
    return float(np.abs(residual).max())


def position_errors(log: dict) -> np.ndarray:
    """|p_WO - p_WO desired| (m) at each sample."""
    return np.linalg.norm(
        log[signals.OBJECT_STATE][:, 4:7] - log[signals.OBJECT_DESIRED_POSE][:, 4:7],
        axis=1,
    )


def clipped_fraction(log: dict, arm_names, after) -> float:
    """Fraction of the samples in ``after`` where some joint torque is clipped."""
    clipped = per_arm_stack(log, arm_names, signals.TORQUE_SATURATED)
    return float(clipped[after].any(axis=1).mean()) if after.any() else 0.0


def lyapunov_max_rise(log: dict, epsilon: float) -> float:
    """Largest rise of phi (errata item 5b) between consecutive samples, net
    of the limits' drift, relative to phi; 0 when it never rises.

    phi is non-increasing along the flow (20) at fixed limits. So each
    sample pair is judged at the earlier sample's limits:
    phi(h_tilde_{k+1}, hbar_k) - phi(h_tilde_k, hbar_k), over the pairs
    where the object wrench stays constant and the limits drift by at most
    LIMIT_DRIFT_PER_SAMPLE (a step is no drift), divided by phi_k (at least
    1e-9 N). Configuration limits drift by ~1e-6 N while the arms settle,
    and phi with them: the raw rise read 2.2e-7 on an ideal hold.
    """
    h_tilde = log[signals.ARM_WRENCHES]
    hbar = np.maximum(log[signals.WRENCH_LIMITS], MIN_WRENCH_LIMIT)
    candidates = _drifting(hbar) & _unchanged(log[signals.DESIRED_OBJECT_WRENCH])
    largest = 0.0
    for k in np.flatnonzero(candidates):
        before = lyapunov_value(h_tilde[k], hbar[k], epsilon)
        after = lyapunov_value(h_tilde[k + 1], hbar[k], epsilon)
        largest = max(largest, (after - before) / max(before, 1e-9))
    return largest


def _drifting(limits) -> np.ndarray:
    """Whether each consecutive pair of limit samples (T, 6N) changes by at
    most LIMIT_DRIFT_PER_SAMPLE of itself (of 1 N when smaller); (T - 1,)."""
    scale = np.maximum(1.0, np.abs(limits[1:]))
    change = np.abs(np.diff(limits, axis=0))
    return np.all(change <= LIMIT_DRIFT_PER_SAMPLE * scale, axis=1)


def _unchanged(samples, relative: float = 1e-6) -> np.ndarray:
    """Whether each consecutive pair of samples (T, n) agrees to ``relative``
    (limits from the configuration of an arm at rest still change by about
    1e-7 as the allocation settles); (T - 1,)."""
    scale = np.maximum(1.0, np.abs(samples[1:]))
    return np.all(np.abs(np.diff(samples, axis=0)) <= relative * scale, axis=1)


#: An arm counts as weakening when its f_z limit ends at most this fraction
#: of what it started at (after the first step).
WEAKENING_RATIO = 0.9


def weakening_arm(log: dict, stepped) -> int | None:
    """Index of the arm whose f_z limit falls the most over the run, relative
    to where it started, when it ends below WEAKENING_RATIO of it; else None."""
    f_z_limits = log[signals.WRENCH_LIMITS][stepped][:, 2::6]
    if len(f_z_limits) < 2:
        return None
    ratios = f_z_limits[-1] / np.maximum(f_z_limits[0], 1e-12)
    index = int(np.argmin(ratios))
    return index if ratios[index] <= WEAKENING_RATIO else None


def f_z_shares(log: dict, samples) -> np.ndarray:
    """Each arm's share of the allocated f_z (its f_z over the sum of all
    arms') at ``samples``, (T, N); NaN where the arms carry no f_z."""
    f_z = log[signals.ARM_WRENCHES][samples][:, 2::6]
    total = f_z.sum(axis=1, keepdims=True)
    return f_z / np.where(np.abs(total) > 1e-9, total, np.nan)


#: A limit that changes by at most this fraction of itself (of 1 N when
#: smaller) between two samples drifts; more is a fall or a step. An arm
#: settling after a carry drifts its configuration limits by up to 5e-5 a
#: 10 ms sample, and every arm's limit drifts alike: the allocation's
#: equilibrium then moves with all of them, so a weakening arm's share may
#: rise by 1e-6 while it drifts (share_rise_while_weakening), and phi moves
#: with the limits (lyapunov_max_rise).
LIMIT_DRIFT_PER_SAMPLE = 1e-4


def share_rise_while_weakening(log: dict, index: int, stepped) -> float:
    """Largest rise of arm ``index``'s share of the allocated f_z
    (``f_z_shares``) between consecutive samples over which its f_z limit
    falls (by more than LIMIT_DRIFT_PER_SAMPLE); 0 when it never rises there."""
    share = f_z_shares(log, stepped)[:, index]
    limit = log[signals.WRENCH_LIMITS][stepped][:, 6 * index + 2]
    falling = np.diff(limit) < -LIMIT_DRIFT_PER_SAMPLE * np.maximum(1.0, limit[1:])
    return float(np.diff(share)[falling].max(initial=0.0))


def limit_ratios(log: dict, arm_names, settled) -> tuple[float, float]:
    """Largest |h_k| / hbar_k, allocated and measured, over ``settled`` (one
    definition for every strategy; each check sets its own bound); inf when
    no sample has settled (a run that ends before the limits may have
    settled fails these checks: nothing was verified)."""
    if not settled.any():
        return math.inf, math.inf
    limits = np.maximum(log[signals.WRENCH_LIMITS][settled], 1e-12)
    measured = per_arm_stack(log, arm_names, signals.MEASURED_WRENCH)
    return (
        float((np.abs(log[signals.ARM_WRENCHES][settled]) / limits).max()),
        float((np.abs(measured[settled]) / limits).max()),
    )


def case_checks(scenario, log: dict, arm_names, p_OGs_O, windows: Windows):
    """The checks every case evaluates, with limits from ``scenario.checks``.

    Returns:
        (list of Check, the per-arm rest means of ``rest_means``).
    """
    limits = scenario.checks
    times = log[signals.TIME]
    after_grace = windows.stepped & (times >= limits.torque_clip_grace_s)
    arms = rest_means(log, arm_names, windows.at_rest)
    checks = [
        Check("finite", non_finite_count(log), 0),
        Check(
            "torque_clipped_fraction",
            clipped_fraction(log, arm_names, after_grace),
            0.0,
        ),
        Check(
            "object_position_error_m",
            float(position_errors(log)[windows.stepped].max()),
            limits.position_error_m,
        ),
        Check(
            "grasp_residual", max_grasp_residual(log, p_OGs_O), limits.grasp_residual
        ),
    ]
    for arm in arms:
        error = np.abs(np.subtract(arm["measured"], arm["desired"]))
        checks.append(
            Check(
                f"{arm['name']}.force_error_N",
                float(error[:3].max()),
                limits.force_error_N,
            )
        )
        checks.append(
            Check(
                f"{arm['name']}.torque_error_Nm",
                float(error[3:].max()),
                limits.torque_error_Nm,
            )
        )
    if isinstance(scenario.allocation, DynamicNullSpace):
        checks += dynamic_allocation_checks(scenario, log, arm_names, windows.stepped)
    elif signals.WRENCH_LIMITS in log:
        checks += strategy_limit_checks(scenario, log, arm_names)
    return checks, arms


def limits_settle_time(scenario) -> float:
    """When the allocated wrenches must be within their limits again (s):
    ``limit_settle_s`` after the last scripted limit change (after t = 0
    for limits from the configuration)."""
    limits = limits_config(scenario)
    changes_end = getattr(limits, "changes_end", 0.0)
    return changes_end + scenario.checks.limit_settle_s


def limits_config(scenario):
    """The wrench limits a case's log holds: its strategy's, or those
    monitored beside it."""
    return getattr(scenario.allocation, "limits", scenario.monitored_limits)


#: LimitQP holds its limits to its solver's tolerance.
QP_LIMIT_TOLERANCE = 1e-6
#: The measured wrenches stay within the limits to the sensors' accuracy
#: (5 %, the dynamic allocator's margin eps by default).
MEASURED_LIMIT_TOLERANCE = 0.05


def strategy_limit_checks(scenario, log: dict, arm_names) -> list[Check]:
    """Limit ratios max |h_k| / hbar_k (no margin in the ratio) after
    settling, of a strategy other than the dynamic allocator: against
    1 + QP_LIMIT_TOLERANCE for LimitQP, 1 for those that ignore limits."""
    settled = log[signals.TIME] >= limits_settle_time(scenario)
    allocated, measured = limit_ratios(log, arm_names, settled)
    takes_limits = hasattr(scenario.allocation, "limits")
    limit = 1.0 + QP_LIMIT_TOLERANCE if takes_limits else 1.0
    return [
        Check("allocated_limit_ratio", allocated, limit),
        Check("measured_limit_ratio", measured, limit + MEASURED_LIMIT_TOLERANCE),
    ]


def dynamic_allocation_checks(scenario, log: dict, arm_names, stepped) -> list[Check]:
    """Limits respected after settling (allocated and measured, with the
    margin eps of eq. (18)), phi non-increasing while nothing changes, and,
    when an arm weakens (its f_z limit falls by a tenth or more), its share
    of the load never rising while its limit falls."""
    settled = log[signals.TIME] >= limits_settle_time(scenario)
    allocated, measured = limit_ratios(log, arm_names, settled)
    bound = 1.0 + scenario.allocation.epsilon  # (1 + eps) hbar, eq. (18)
    checks = [
        Check("allocated_limit_ratio", allocated, bound),
        Check("measured_limit_ratio", measured, bound),
        Check(
            "lyapunov_rise",
            lyapunov_max_rise(log, scenario.allocation.epsilon),
            scenario.checks.lyapunov_rise,
        ),
    ]
    weakening = weakening_arm(log, stepped)
    if weakening is not None:
        checks.append(
            Check(
                f"{arm_names[weakening]}.f_z_share_rise_while_weakening",
                share_rise_while_weakening(log, weakening, stepped),
                0.0,
            )
        )
    return checks


def internal_wrench_summary(log: dict, windows: Windows) -> dict:
    """Means at rest and maxima after the first step of the monitor's
    outputs (grasp-line tensions in pair order (1,2), (1,3), ..., (2,3))."""
    tensions = log[signals.INTERNAL_TENSIONS]
    norms = log[signals.INTERNAL_NORMS]
    return {
        "grasp_line_tensions_N": tensions[windows.at_rest].mean(axis=0).tolist(),
        "force_norm_N": float(norms[windows.at_rest, 0].mean()),
        "torque_norm_Nm": float(norms[windows.at_rest, 1].mean()),
        "max_force_norm_N": float(norms[windows.stepped, 0].max()),
        "max_torque_norm_Nm": float(norms[windows.stepped, 1].max()),
    }


def infeasible_time(log: dict, log_period: float) -> dict:
    """``qp_infeasible_s``: how long LimitQP could not meet every limit (s),
    from its logged ``infeasible`` flag; {} for other strategies."""
    if signals.ALLOCATOR_INFEASIBLE not in log:
        return {}
    infeasible = log[signals.ALLOCATOR_INFEASIBLE]
    return {"qp_infeasible_s": float(infeasible.sum() * log_period)}


def allocation_name(scenario) -> str:
    """The resolved strategy's YAML tag name (WeightedInverse, ...)."""
    return type(scenario.allocation).__name__


def evaluate_welded_case(stack, log: dict, windows: Windows):
    """The checks of a welded-grasp case and its summary fields: beta and
    lambda, each arm's rest means, the internal wrench, the largest |G h -
    h_o| and the object position error.

    G h = h_o is checked for the allocator's own (believed) grasp points.
    """
    scenario = stack.scenario
    checks, arms = case_checks(
        scenario, log, stack.arm_names, stack.believed.p_OGs_O, windows
    )
    values = {check.name: check.value for check in checks}
    beta = list(getattr(scenario.allocation, "beta", None) or [])
    lam = list(getattr(scenario.allocation, "lam", None) or beta)
    return checks, {
        "allocation": allocation_name(scenario),
        "beta": beta,
        "lam": lam,
        "arms": arms,
        "internal_wrench": internal_wrench_summary(log, windows),
        "max_grasp_residual": values["grasp_residual"],
        **infeasible_time(log, scenario.log_period),
        "object_position_error_m": values["object_position_error_m"],
    }
