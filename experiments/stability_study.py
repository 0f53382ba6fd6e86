"""``coopdrake stability``: how fast may a limit fall? The rate bound of
``systems/limit_rate_bound.py`` against simulations of the allocator
subsystem, the global convexity certificate, and today's local checks.

The case is the scenario's capacity drop (``commands.capacity_drop_scenario``:
by default arm 2's f_z limit from 40 N to 12 N, the Sec. V beam at rest),
the drop made a linear ramp. For each gain K (N/s): the derived bound, and
the measured boundary (the smallest fall rate whose peak |h_k| / hbar_k
exceeds 1 + eps, bisected to 5 %), and the peak ratio at each of the given
rates (default: nine from a quarter to four times the bound). The gains run
as tasks on the sweep engine (``--workers``).

Outputs: ``stability.md``, ``stability.json`` (per gain ``{"K", "rate_bound",
"measured_boundary", ...}``, rates in N/s) and ``stability.png`` (peak ratio
against fall rate per K, the bounds drawn). Exit 0 when every check holds,
1 when a bound and its simulations disagree by more than 25 %, the
certificate finds a negative curvature, or a local check fails.
"""

import dataclasses
import functools
import math
import sys
from pathlib import Path

import numpy as np

from coopdrake.analysis.limit_ramps import (
    RampCase,
    hessian_certificate,
    measured_boundary,
    predicted_boundary,
    ramp_peak,
)
from coopdrake.analysis.stability import check_stability
from coopdrake.diagrams import signals
from coopdrake.diagrams.cooperative_plant import object_grasp_points, object_mass
from coopdrake.diagrams.scenario import (
    DynamicNullSpace,
    parse_scenario,
    scenario_to_yaml,
)
from coopdrake.experiments.cluster import (
    check_engine_arguments,
    dask_map,
    default_workers,
)
from coopdrake.experiments.flags import ENGINE_FLAGS, add_flags
from coopdrake.experiments.interrupts import NEVER
from coopdrake.experiments.outputs import (
    check_writable,
    output_lock,
    versions,
    write_json,
    write_text,
)
from coopdrake.experiments.pipeline import load_base, plan, resolve_case
from coopdrake.experiments.runner import DEFAULT_OUT, EXIT_FAILED, EXIT_PASSED
from coopdrake.experiments.settings import CaseScenario

#: Gains of the study unless --gains says otherwise, N/s.
DEFAULT_GAINS = (25.0, 100.0, 400.0)
#: A bound and its measured boundary agree when within this fraction.
AGREEMENT = 0.25
#: The certificate: (arms, samples) and the most negative relative curvature.
CERTIFICATE_SAMPLES = ((2, 1000), (3, 1000))
CERTIFICATE_TOLERANCE = 1e-9
AXES = ("f_x", "f_y", "f_z", "t_x", "t_y", "t_z")
GRAVITY_W = np.array([0.0, 0.0, -9.81])


def dynamic_base(base: CaseScenario) -> CaseScenario:
    """``base`` allocating with the dynamic allocator: its own
    ``!DynamicNullSpace``, or one with its strategy's beta and lam."""
    allocation = base.allocation
    if isinstance(allocation, DynamicNullSpace):
        return base
    dynamic = DynamicNullSpace(
        beta=getattr(allocation, "beta", None),
        lam=list(getattr(allocation, "lam", [])),
    )
    return dataclasses.replace(base, allocation=dynamic)


def ramp_case(base: CaseScenario) -> tuple[RampCase, float]:
    """The scenario's capacity drop (``capacity-drop`` with the dynamic
    allocator) as a ramp case (its first limit change) and the scenario's
    own gain K."""
    ((_, scenario),) = plan(dynamic_base(base), "capacity-drop")
    dynamic = scenario.allocation
    limits = dynamic.limits
    if not limits.limit_changes:
        raise ValueError(
            "stability needs scripted limits with a limit change"
            " (allocation.limits: !ScriptedLimits)"
        )
    change = limits.limit_changes[0]
    index = 6 * (change.arm - 1) + AXES.index(change.axis)
    initial = np.array(limits.initial_limits, dtype=float)
    if not change.value < initial[index]:
        raise ValueError(
            f"the limit change must lower limit {index} ({initial[index]:g}), got"
            f" {change.value:g}"
        )
    R_WO = scenario.X_WO.GetDeterministicValue().rotation()
    weight_O = R_WO.inverse().multiply(-object_mass(scenario) * GRAVITY_W)
    case = RampCase(
        p_OGs_O=object_grasp_points(scenario),
        beta=tuple(dynamic.beta),
        F_O=np.r_[weight_O, np.zeros(3)],
        initial_limits=initial,
        index=index,
        final_limit=float(change.value),
        epsilon=dynamic.epsilon,
    )
    return case, dynamic.K


def case_to_json(case: RampCase) -> dict:
    return {
        key: value.tolist() if isinstance(value, np.ndarray) else value
        for key, value in dataclasses.asdict(case).items()
    }


def case_from_json(data: dict) -> RampCase:
    arrays = {"p_OGs_O", "F_O", "initial_limits"}
    return RampCase(
        **{k: np.array(v) if k in arrays else v for k, v in data.items()}
        | {"beta": tuple(data["beta"])}
    )


def gain_task(case_json: dict, K: float, rates: list | None) -> dict:
    """One gain's bound, measured boundary and peak ratios (runs in a
    worker; plain data in and out)."""
    case = case_from_json(case_json)
    bound = predicted_boundary(case, K)
    found = measured_boundary(case, K, bound)
    points = rates or list(bound * np.geomspace(0.25, 4.0, 9))
    error = found["boundary"] / bound - 1.0
    # The bound errs high by ~2 % on the capacity drop (docs/stability.md).
    return {
        "K": K,
        "rate_bound": bound,
        "measured_boundary": found["boundary"],
        "bracket": [found["low"], found["high"]],
        "relative_error": error,
        "agrees": abs(error) <= AGREEMENT,
        "bisection_runs": len(found["runs"]),
        "points": [ramp_peak(case, K, rate) for rate in points],
    }


def run_gains(
    case: RampCase, gains, rates, *, workers, scheduler, security, stop=NEVER
):
    """gain_task of every gain: in this process with one worker, else on
    Dask; in the order of ``gains``. ``stop`` is asked between gains."""
    tasks = {f"gain-{K:g}": (case_to_json(case), K, rates) for K in gains}
    if (workers or default_workers()) == 1 and scheduler is None:
        results = []
        for arguments in tasks.values():
            stop.check()
            results.append(gain_task(*arguments))
        return results
    results = {}
    for key, result, _ in dask_map(
        gain_task, tasks, workers=workers or default_workers(),
        scheduler=scheduler, security=security, stop=stop,
    ):  # fmt: skip
        if isinstance(result, Exception):
            raise result
        results[key] = result
    return [results[key] for key in tasks]


def local_checks(case: RampCase, K: float) -> dict:
    """Today's checks at the final limits (``analysis/stability.py``)."""
    limits = case.initial_limits.copy()
    limits[case.index] = case.final_limit
    report = check_stability(
        case.p_OGs_O, list(case.beta), case.F_O, limits, K=K, epsilon=case.epsilon
    )
    return {"K": K, "stable": report.is_stable, "report": report.format()}


def format_report(result: dict) -> str:
    case = result["case"]
    lines = [
        "# Stability of the dynamic allocator",
        "",
        f"Limit {case['index']} falls linearly from"
        f" {case['initial_limits'][case['index']]:g} to {case['final_limit']:g}"
        f" (eps = {case['epsilon']:g}); boundary: the smallest fall rate whose"
        " peak |h_k| / hbar_k exceeds 1 + eps (bisected to 5 %).",
        "",
        "| K (N/s) | bound (N/s) | measured boundary (N/s) | measured / bound |"
        " agrees (25 %) |",
        "|---|---|---|---|---|",
    ]
    for gain in result["gains"]:
        lines.append(
            f"| {gain['K']:g} | {gain['rate_bound']:.1f} |"
            f" {gain['measured_boundary']:.1f} |"
            f" {1.0 + gain['relative_error']:.3f} |"
            f" {'yes' if gain['agrees'] else 'no'} |"
        )
    lines += ["", "Convexity of w -> phi(h + G_perp w), the global certificate:"]
    lines.append("")
    for check in result["certificate"]:
        lines.append(
            f"- {check['arms']} arms, {check['samples']} sampled states: smallest"
            f" relative Hessian eigenvalue {check['min_relative_eigenvalue']:.2e}"
            f" ({'holds' if check['holds'] else 'FAILS'})"
        )
    if result.get("carry") is not None:
        lines += ["", carry_report(result["carry"])]
    local = result["local"]
    lines += ["", f"Local checks at the final limits, K = {local['K']:g}:", "", "```"]
    lines += [local["report"], "```"]
    return "\n".join(lines) + "\n"


def carry_report(carry: dict) -> str:
    """The carry study in one paragraph."""
    head = (
        f"Carry: the limit falls at up to {carry['largest_fall_rate']:.1f} N/s in"
        f" the {carry['reference_duration']:g} s carry (peak ratio"
        f" {carry['reference_peak_ratio']:.3f}); "
    )
    verdict = "agrees" if carry["agrees"] else "DISAGREES"
    if carry["predicted_shortest_s"] == 0.0:
        check = carry["runs"][-1]
        return head + (
            "no carry speed overloads the arm (the bound: even an instant fall"
            " keeps the allocation within (1 + eps) hbar); a carry of"
            f" {check['duration']:.2f} s peaks at {check['peak_ratio']:.3f}"
            f" ({verdict})."
        )
    return head + (
        f"shortest carry within (1 + eps) hbar: predicted"
        f" {carry['predicted_shortest_s']:.2f} s, measured"
        f" {carry['measured_shortest_s']:.2f} s (bisected to 5 %; measured /"
        f" predicted {1.0 + carry['relative_error']:.3f}, {verdict} within 25 %)."
    )


def plot_study(result: dict, path: Path) -> None:
    """Peak ratio against fall rate per K, the bounds as dashed lines."""
    from coopdrake.experiments.figures import pyplot, save_figure

    plt = pyplot()
    figure, ax = plt.subplots(figsize=(7.0, 4.2))
    for gain in result["gains"]:
        points = sorted(gain["points"], key=lambda point: point["rate"])
        (line,) = ax.semilogx(
            [p["rate"] for p in points], [p["peak_ratio"] for p in points], "o-",
            label=f"K = {gain['K']:g} N/s",
        )  # fmt: skip
        ax.axvline(gain["rate_bound"], color=line.get_color(), linestyle="--")
    epsilon = result["case"]["epsilon"]
    ax.axhline(1.0 + epsilon, color="k", linewidth=0.8, label="1 + eps")
    ax.set_xlabel("limit fall rate (N/s)")
    ax.set_ylabel("peak |h_k| / hbar_k (allocated, O frame)")
    ax.set_title("Allocation against a falling limit; dashed: derived bounds")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(plt, figure, path)


# The carry: a limit that falls because the arm reaches out.


#: Simulated seconds after the carry (the ratio falls once the arm stops).
CARRY_TAIL_S = 0.5


def carry_scenario_at(base: CaseScenario, duration: float) -> CaseScenario:
    """``base``'s carry lasting ``duration`` s, the run ending CARRY_TAIL_S
    after it, resolved."""
    carry = base.carry
    return resolve_case(
        dataclasses.replace(
            base,
            carry=dataclasses.replace(carry, duration=duration),
            duration=carry.start + duration + CARRY_TAIL_S,
        )
    )


def carry_task(scenario_yaml: str, duration: float, stop=NEVER) -> dict:
    """One carry of ``duration`` s on the full stack (runs in a worker): the
    weakening arm's f_z entry k, its peak allocated |h_k| / hbar_k from the
    carry's start, and what the prediction needs from the run (the limit's
    profile during the carry and the allocation at its start)."""
    from coopdrake.experiments.checks import weakening_arm
    from coopdrake.experiments.runner import simulate_case

    base = parse_scenario(scenario_yaml, CaseScenario)  # validated when loaded
    scenario = carry_scenario_at(base, duration)
    _, result = simulate_case(scenario, name="carry", stop=stop)
    log, start = result.log, scenario.carry.start
    arm = weakening_arm(log, log[signals.TIME] >= scenario.time_step)
    if arm is None:
        raise ValueError("no arm's f_z limit falls by a tenth in the carry")
    k = 6 * arm + 2
    moving = log[signals.TIME] >= start - 1e-9
    h, limits = log[signals.ARM_WRENCHES], log[signals.WRENCH_LIMITS]
    ratio = np.abs(h[moving, k]) / limits[moving, k]
    first = int(np.argmax(moving))
    during = moving & (log[signals.TIME] <= start + duration + 1e-9)
    return {
        "duration": duration,
        "index": k,
        "peak_ratio": float(ratio.max()),
        "times": log[signals.TIME][during].tolist(),
        "limits": limits[during, k].tolist(),
        "h_tilde_start": h[first].tolist(),
        "limits_start": limits[first].tolist(),
    }


def predicted_shortest_carry(scenario: CaseScenario, run: dict) -> float:
    """The shortest carry duration (s) the bound allows, from one run's
    logged limit profile (``slowest_overload_stretch`` times its duration)."""
    from coopdrake.systems.dynamic_allocator import null_space_projector
    from coopdrake.systems.limit_rate_bound import (
        ramp_coefficients,
        slowest_overload_stretch,
    )

    dynamic = scenario.allocation
    G_perp = null_space_projector(
        object_grasp_points(scenario), dynamic.beta, dynamic.lam or None
    )
    M_kk, c, rho0 = ramp_coefficients(
        np.array(run["h_tilde_start"]), np.array(run["limits_start"]),
        run["index"], G_perp, dynamic.K, dynamic.epsilon,
    )  # fmt: skip
    stretch = slowest_overload_stretch(
        run["times"], run["limits"], M_kk, c, rho0, dynamic.epsilon
    )
    return stretch * run["duration"]


def measured_shortest_carry(scenario: CaseScenario, guess: float, run_carry) -> dict:
    """The shortest carry duration (s) whose peak ratio stays within 1 + eps,
    bisected (geometrically) to 5 % from ``guess``; ``run_carry(duration)``
    returns carry_task's result."""
    bound = 1.0 + scenario.allocation.epsilon
    runs = []

    def tracks(duration):
        runs.append(run_carry(duration))
        return runs[-1]["peak_ratio"] <= bound

    fast, slow = guess / 1.5, guess * 1.5
    while tracks(fast):
        fast, slow = fast / 1.5, fast
    while not tracks(slow):
        fast, slow = slow, slow * 1.5
    while slow / fast > 1.05:
        middle = math.sqrt(fast * slow)
        if tracks(middle):
            slow = middle
        else:
            fast = middle
    peaks = [{"duration": r["duration"], "peak_ratio": r["peak_ratio"]} for r in runs]
    return {"shortest": math.sqrt(fast * slow), "fast": fast, "slow": slow,
            "runs": peaks}  # fmt: skip


def check_carry_base(base: CaseScenario, where: str) -> None:
    """Raises ValueError unless ``base`` has a carry and a DynamicNullSpace
    strategy (``allocation: !DynamicNullSpace``, or the
    ``dynamic_allocation`` block of earlier files)."""
    if base.carry is None or not isinstance(base.allocation, DynamicNullSpace):
        raise ValueError(
            f"{where}: needs a carry: block and allocation: !DynamicNullSpace"
        )


def carry_study(base: CaseScenario, stop=NEVER) -> dict:
    """The carry-speed consequence: predicted (from the logged fall of the
    limit at the scenario's own duration) and measured shortest carry
    (``stop`` asked every 0.1 s of simulated time)."""
    check_carry_base(base, "the carry scenario")
    text = scenario_to_yaml(base)
    reference = carry_task(text, base.carry.duration, stop)
    scenario = resolve_case(base)
    predicted = predicted_shortest_carry(scenario, reference)
    result = {
        "reference_duration": base.carry.duration,
        "reference_peak_ratio": reference["peak_ratio"],
        "largest_fall_rate": float(
            -np.min(np.gradient(reference["limits"], reference["times"]))
        ),
        "predicted_shortest_s": predicted,
    }
    run_carry = functools.partial(carry_task, text, stop=stop)
    if predicted == 0.0:
        return result | unbounded_carry(scenario, run_carry)
    found = measured_shortest_carry(scenario, predicted, run_carry)
    error = found["shortest"] / predicted - 1.0
    return result | {
        "measured_shortest_s": found["shortest"],
        "bracket_s": [found["fast"], found["slow"]],
        "relative_error": error,
        "agrees": abs(error) <= AGREEMENT,
        "runs": found["runs"],
    }


#: Where the bound says no carry speed overloads the arm, one carry this
#: many times faster than the scenario's checks it.
UNBOUNDED_CHECK_SPEEDUP = 4.0


def unbounded_carry(scenario: CaseScenario, run_carry) -> dict:
    """The measurement where the bound predicts no shortest carry: one carry
    UNBOUNDED_CHECK_SPEEDUP times faster stays within (1 + eps) hbar."""
    run = run_carry(scenario.carry.duration / UNBOUNDED_CHECK_SPEEDUP)
    peak = {"duration": run["duration"], "peak_ratio": run["peak_ratio"]}
    return {
        "measured_shortest_s": None,
        "bracket_s": [],
        "relative_error": None,
        "agrees": run["peak_ratio"] <= 1.0 + scenario.allocation.epsilon,
        "runs": [peak],
    }


def study_passed(result: dict) -> bool:
    """Every bound agrees with its simulations, the certificate holds and
    the local checks pass."""
    return (
        all(gain["agrees"] for gain in result["gains"])
        and all(check["holds"] for check in result["certificate"])
        and result["local"]["stable"]
        and (result.get("carry") is None or result["carry"]["agrees"])
    )


#: The largest gain (N/s) and fall rate (N/s) the study simulates: the
#: allocator's time constant 1/K and a 28 N ramp stay well above the
#: integrator's smallest steps. The bound is linear in K (docs/stability.md),
#: so larger gains need no simulation to be read off.
MAX_GAIN = 1e4
MAX_RATE = 1e7


def check_numbers(values, flag: str, largest: float) -> list[float] | None:
    """The values of ``flag`` (None: not given), each finite, > 0 and at most
    ``largest``."""
    if values is None:
        return None
    for value in values:
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{flag} must be finite and > 0, got {value:g}")
        if value > largest:
            raise ValueError(
                f"{flag} {value:g}: at most {largest:g} N/s are simulated (the rate"
                " bound is linear in K: scale it, docs/stability.md)"
            )
    return [float(value) for value in values]


def add_stability_arguments(commands, *, formatter_class):
    """The ``stability`` subcommand; returns its parser."""
    stability = commands.add_parser(
        "stability",
        help="how fast a limit may fall: the derived rate bound against"
        " simulations, and the convexity certificate",
        description="Ramps the scenario's capacity drop at many rates on the"
        " allocator subsystem, compares the smallest rate that overloads the"
        " arm with the derived bound per gain, and checks the convexity of phi.",
        formatter_class=formatter_class,
    )
    stability.add_argument(
        "--gains", type=float, nargs="+", metavar="K",
        help="allocator gains, N/s (default:"
        f" {' '.join(f'{gain:g}' for gain in DEFAULT_GAINS)})",
    )  # fmt: skip
    stability.add_argument(
        "--rates", type=float, nargs="+", metavar="R",
        help="fall rates to plot for every gain, N/s (default: nine from 1/4 to"
        " 4 times each gain's bound)",
    )  # fmt: skip
    stability.add_argument(
        "--carry", type=Path, metavar="FILE",
        help="also a carry scenario (carry: and allocation: !DynamicNullSpace"
        " blocks) whose limit falls as the arm reaches out: the shortest carry"
        " duration the bound predicts against the one found by bisection"
        " (default: none)",
    )  # fmt: skip
    add_flags(
        stability, "scenario",
        *(flag for flag in ENGINE_FLAGS if flag not in ("resume", "max-cases")),
        help={
            "scenario": "scenario YAML file whose capacity drop is ramped"
            " (default: the Sec. V beam, arm 2's f_z limit 40 -> 12 N)",
        },
        out=DEFAULT_OUT / "stability",
    )  # fmt: skip
    return stability


def run_stability_command(arguments, stop=NEVER) -> int:
    """The stability command: plan, run, report; the exit code."""
    security = check_engine_arguments(arguments)
    gains = check_numbers(arguments.gains, "--gains", MAX_GAIN) or list(DEFAULT_GAINS)
    rates = check_numbers(arguments.rates, "--rates", MAX_RATE)
    case, scenario_K = ramp_case(load_base(arguments.scenario))
    carry_base = None
    if arguments.carry is not None:
        carry_base = load_base(arguments.carry)
        check_carry_base(carry_base, f"--carry {arguments.carry}")
        resolve_case(carry_base, where=f"--carry {arguments.carry}")
    check_writable(arguments.out)
    with output_lock(arguments.out, "stability"):
        gain_results = run_gains(
            case, gains, rates, workers=arguments.workers,
            scheduler=arguments.scheduler, security=security, stop=stop,
        )  # fmt: skip
        certificate = [
            hessian_certificate(arms, samples) for arms, samples in CERTIFICATE_SAMPLES
        ]
        for check in certificate:
            check["holds"] = check["min_relative_eigenvalue"] >= -CERTIFICATE_TOLERANCE
        local = local_checks(case, scenario_K)
        carry = None if carry_base is None else carry_study(carry_base, stop)
        result = {
            "command": "stability",
            "versions": versions(),
            "case": case_to_json(case),
            "gains": gain_results,
            "certificate": certificate,
            "local": local,
            "carry": carry,
        }
        result["passed"] = study_passed(result)
        arguments.out.mkdir(parents=True, exist_ok=True)
        write_json(arguments.out / "stability.json", result)
        text = format_report(result)
        write_text(arguments.out / "stability.md", text)
        if not arguments.no_plots:
            plot_study(result, arguments.out / "stability.png")
    print(text)
    if not result["passed"]:
        print("coopdrake: the stability checks failed (stability.md)", file=sys.stderr)
    return EXIT_PASSED if result["passed"] else EXIT_FAILED
