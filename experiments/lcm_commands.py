"""``coopdrake control`` and ``coopdrake robots``: the stack over LCM.

    coopdrake robots  [--scenario FILE] --lcm-url URL [--realtime] ...
    coopdrake control [--scenario FILE] --lcm-url URL [--dry-run] ...

Both take --scenario, --lcm-url, --duration, --log-period and --out;
control also --no-plots, --beta/--lam (as ``hold``) and its safety limits,
robots --no-html (its replay). Each writes ``<out>/summary.json`` and
``<out>/<command>.npz`` (the same format as a simulated case); the control
process's summary has the welded-grasp checks (its object state from the
first arm's kinematics), the cycle times, the safety limits and the
messages that did not decode. ``run_lockstep`` runs both loops in one
process on ``memq://``, stepped in turn.

Exit codes: 0 passed; 1 a check failed, or commanding stopped for safety
(control, ``lcm_safety``), or the bus was lost (both); 2 bad input, a bus
that cannot be reached, no status from some arm within the start-up
timeout or another controller on the arms' channels (control); 130/143 on
SIGINT/SIGTERM, with the logs written. Nothing of an earlier run in --out
is removed before control commands, or before robots simulate.
"""

import sys
import time
from pathlib import Path

from coopdrake.diagrams import signals
from coopdrake.diagrams.scenario import scenario_to_yaml
from coopdrake.diagrams.visualization import start_meshcat, write_replay
from coopdrake.experiments.case_kinds import WELDED
from coopdrake.experiments.checks import non_finite_count
from coopdrake.experiments.flags import add_flags
from coopdrake.experiments.interrupts import (
    INTERRUPTED_EXIT_CODES,
    NEVER,
    Interrupted,
)
from coopdrake.experiments.lcm_bus import Bus, BusLostError
from coopdrake.experiments.lcm_control import (
    ControlLoop,
    command_until,
    gc_paused,
    wait_for_arms,
)
from coopdrake.experiments.lcm_messages import arm_channels, check_lcm_url
from coopdrake.experiments.lcm_robots import COMMAND_TIMEOUT_S, RobotsLoop, run_robots
from coopdrake.experiments.lcm_safety import (
    AnotherControllerError,
    CommandingStoppedError,
    SafetyLimits,
    StartupTimeoutError,
)
from coopdrake.experiments.outputs import (
    check_writable,
    output_lock,
    remove_previous_outputs,
    save_log_npz,
    versions,
    write_json,
)
from coopdrake.experiments.pipeline import load_base, plan_command
from coopdrake.experiments.runner import (
    DEFAULT_OUT,
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_PASSED,
    CaseResult,
    failed_checks,
    record_run,
    summarize,
)

#: Defaults of the control process's start-up (s); its safety limits are
#: ``lcm_safety.SafetyLimits``'.
STARTUP_TIMEOUT_S = 10.0
#: Statuses listened to before the first command (kuka_driver's own guard:
#: 0.25 s).
START_GUARD_S = 0.5


def lcm_scenario(arguments):
    """The resolved scenario of an LCM command (the pipeline's ``hold``
    case); ValueError if bad."""
    check_lcm_url(arguments.lcm_url)
    base = load_base(arguments.scenario)
    if base.contact is not None:
        raise ValueError("scenario: contact: the LCM processes run welded grasps only")
    arm_channels(base)
    ((_, scenario),) = plan_command(arguments, "hold", base)
    if (scenario.control_period or scenario.time_step) > scenario.time_step * (
        1.0 + 1e-9
    ):
        raise ValueError(
            f"control_period ({scenario.control_period:g} s): the LCM processes"
            f" command every time_step ({scenario.time_step:g} s) only"
        )
    return scenario


def run_lockstep(scenario, *, dry_run: bool = False):
    """The control and robots loops on one ``memq://`` bus, in turn: the
    robots publish their status, the controller answers, the robots step.
    Returns (control loop, robots loop) after ``scenario.duration``."""
    bus = Bus("memq://")
    robots = RobotsLoop(scenario, bus)
    control = ControlLoop(scenario, bus, dry_run=dry_run)
    robots.publish_status()
    while robots.time < scenario.duration - 1e-9:
        bus.handle()
        control.check_messages()
        control.cycle()
        robots.step()
    return control, robots


#: The help of the LCM commands' --scenario.
SCENARIO_HELP = (
    "scenario YAML file; its drivers: entries name each arm's messages and"
    " channels (default: the Sec. V beam, iiwa messages on IIWA_STATUS_<arm>,"
    " IIWA_COMMAND_<arm>, FT_<arm>)"
)


def add_control_arguments(commands, *, formatter_class):
    """The ``control`` subcommand; returns its parser."""
    control = commands.add_parser(
        "control",
        help="the control stack over LCM, commanding torque-mode arm drivers",
        description="Runs the control diagram against Drake's iiwa or Panda"
        " driver messages (torque mode) and lcmt_force_torque wrist readings:"
        " real drivers, or coopdrake robots.",
        formatter_class=formatter_class,
    )
    add_flags(
        control, "scenario", "lcm-url", "duration", "log-period", "out",
        "no-plots", "beta", "lam",
        help={
            "scenario": SCENARIO_HELP,
            "duration": "seconds to run (default: the scenario's, 5 s)",
        },
        out=DEFAULT_OUT / "control",
    )  # fmt: skip
    control.add_argument(
        "--dry-run", action="store_true",
        help="run the loop on the statuses, publish no command",
    )  # fmt: skip
    limits = SafetyLimits()
    control.add_argument(
        "--status-timeout", type=float, default=limits.status_timeout, metavar="S",
        help="stop commanding (exit 1) when an arm's status is this old, or its"
        " status clock steps by more than its status period plus this",
    )  # fmt: skip
    control.add_argument(
        "--max-pose-error", type=float, nargs=2, metavar=("M", "RAD"),
        default=[limits.max_position_error_m, limits.max_rotation_error_rad],
        help="stop commanding (exit 1) when the estimated object or a tool is"
        " this far from its commanded pose",
    )  # fmt: skip
    control.add_argument(
        "--max-saturation", type=float, default=limits.max_saturation_s,
        metavar="S",
        help="stop commanding (exit 1) when an arm stays clipped at its effort"
        " limits this long",
    )  # fmt: skip
    control.add_argument(
        "--startup-timeout", type=float, default=STARTUP_TIMEOUT_S, metavar="S",
        help="exit 2 when an arm has not reported within this",
    )  # fmt: skip
    control.add_argument(
        "--start-guard", type=float, default=START_GUARD_S, metavar="S",
        help="listen to every arm this long before the first command",
    )  # fmt: skip
    return control


def add_robots_arguments(commands, *, formatter_class):
    """The ``robots`` subcommand; returns its parser."""
    robots = commands.add_parser(
        "robots",
        help="the simulated arms behind the drivers' LCM messages",
        description="Simulates the plant and answers as torque-mode drivers"
        " do: status and F/T at the drivers' rates, received torques applied,"
        " a joint hold while no command arrives.",
        formatter_class=formatter_class,
    )
    add_flags(
        robots, "scenario", "lcm-url", "duration", "log-period", "out", "no-html",
        help={
            "scenario": SCENARIO_HELP,
            "duration": "seconds to run (default: the scenario's, 5 s)",
        },
        out=DEFAULT_OUT / "robots",
    )  # fmt: skip
    robots.add_argument(
        "--realtime", action="store_true", help="pace the simulation at wall-clock rate"
    )
    robots.add_argument(
        "--command-timeout", type=float, default=COMMAND_TIMEOUT_S, metavar="S",
        help="hold an arm whose newest command is this old (simulated s)",
    )  # fmt: skip
    return robots


def _positive(arguments, *names) -> None:
    for name in names:
        values = getattr(arguments, name)
        for value in values if isinstance(values, list) else [values]:
            if not value > 0.0:
                raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {value}")


def safety_limits(arguments) -> SafetyLimits:
    """The control process's ``SafetyLimits`` from its flags, checked."""
    _positive(
        arguments, "status_timeout", "startup_timeout", "max_pose_error",
        "max_saturation",
    )  # fmt: skip
    if not arguments.start_guard >= 0.0:
        raise ValueError(f"--start-guard must be >= 0 s, got {arguments.start_guard}")
    position, rotation = arguments.max_pose_error
    return SafetyLimits(
        status_timeout=arguments.status_timeout,
        max_position_error_m=position,
        max_rotation_error_rad=rotation,
        max_saturation_s=arguments.max_saturation,
    )


def run_control_command(arguments, stop=NEVER) -> int:
    """``coopdrake control``; the exit code."""
    scenario = lcm_scenario(arguments)
    limits = safety_limits(arguments)
    out = arguments.out
    check_writable(out)
    bus = Bus(arguments.lcm_url)
    with output_lock(out, "control"):
        loop = ControlLoop(scenario, bus, limits=limits, dry_run=arguments.dry_run)
        failure = _start(loop, arguments, stop)
        if failure is not None:
            return failure
        remove_previous_outputs(out)  # commanding starts: this run's folder
        with gc_paused():
            start, stopped, interruption = _command(loop, scenario, arguments, stop)
        wall = time.perf_counter() - start
        summary = _control_summary(loop, scenario, wall, arguments, stopped)
        run = record_run(
            "control",
            loop.stack,
            CaseResult("control", summary, loop.log()),
            out,
            interrupted=interruption,
            plots=not arguments.no_plots,
        )
    return _report_control(run, summary, out, stopped, interruption)


def _start(loop, arguments, stop) -> int | None:
    """Waits for the arms and the start guard; the exit code when
    commanding cannot start (nothing written then), else None."""
    print(f"waiting for {len(loop.channels)} arms on {loop.bus.url}", flush=True)
    try:
        wait_for_arms(loop, arguments.startup_timeout, arguments.start_guard, stop=stop)
    except (StartupTimeoutError, AnotherControllerError) as error:
        print(f"coopdrake: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BusLostError as error:
        print(f"coopdrake: {error} (before commanding)", file=sys.stderr)
        return EXIT_FAILED
    except Interrupted as interruption:
        print(
            f"coopdrake: interrupted ({interruption.signal}) before commanding",
            file=sys.stderr,
        )
        return INTERRUPTED_EXIT_CODES[interruption.signal]
    return None


def _command(loop, scenario, arguments, stop):
    """Commands the arms until the duration, a safety stop or a signal;
    (start time, the stop's message or None, the signal's name or None)."""
    dry = " (dry run: publishing nothing)" if arguments.dry_run else ""
    print(f"commanding {len(loop.channels)} arms{dry}", flush=True)
    start = time.perf_counter()
    try:
        command_until(loop, scenario.duration, stop)
    except (CommandingStoppedError, BusLostError) as error:
        return start, str(error), stop.requested
    return start, None, stop.requested


def _control_summary(loop, scenario, wall, arguments, stopped) -> dict:
    summary = summarize(
        WELDED, loop.stack, loop.log(), name="control", wall_seconds=max(wall, 1e-9)
    )
    summary["object_state"] = f"estimated from {loop.channels[0].arm}'s kinematics"
    summary["lcm_url"] = arguments.lcm_url
    summary["dry_run"] = arguments.dry_run
    summary["commands_sent"] = loop.commands_sent
    summary["cycle"] = loop.cycle_times.stats()
    summary["safety_limits"] = loop.limits.to_json()
    summary["rejected_messages"] = loop.rejected_messages()
    summary["stopped"] = stopped
    if stopped:
        summary["passed"] = False
    return summary


def _report_control(run, summary, out, stopped, interruption) -> int:
    cycle = summary["cycle"]
    if cycle["cycles"]:
        print(
            f"{cycle['cycles']} cycles: mean {cycle['mean_ms']:.3f} ms, P99"
            f" {cycle['p99_ms']:.3f} ms, max {cycle['max_ms']:.3f} ms,"
            f" {100 * cycle['late_fraction']:.2f} % over 1 ms"
        )
    print(f"wrote {out}/summary.json")
    if interruption is not None:
        print(
            f"coopdrake: interrupted ({interruption}) after the last command",
            file=sys.stderr,
        )
        return INTERRUPTED_EXIT_CODES[interruption]
    if stopped:
        print(f"coopdrake: {stopped}", file=sys.stderr)
        return EXIT_FAILED
    for line in failed_checks(run):
        print(f"coopdrake: {line}", file=sys.stderr)
    return EXIT_PASSED if run["passed"] else EXIT_FAILED


def run_robots_command(arguments, stop=NEVER) -> int:
    """``coopdrake robots``; the exit code."""
    scenario = lcm_scenario(arguments)
    _positive(arguments, "command_timeout")
    out = arguments.out
    bus = Bus(arguments.lcm_url)  # an unreachable hub: exit 2, no folder made
    check_writable(out)
    with output_lock(out, "robots"):
        meshcat = None if arguments.no_html else start_meshcat()
        loop = RobotsLoop(
            scenario, bus, command_timeout=arguments.command_timeout, meshcat=meshcat
        )
        remove_previous_outputs(out)  # the plant is built: this run's folder
        print(f"simulating {len(loop.channels)} arms", flush=True)
        start = time.perf_counter()
        run_robots(loop, scenario.duration, realtime=arguments.realtime, stop=stop)
        interruption = stop.requested
        wall = time.perf_counter() - start
        summary = _write_robots(loop, scenario, out, meshcat, wall, interruption)
    print(f"wrote {out}/summary.json")
    if interruption is not None:
        print(f"coopdrake: interrupted ({interruption})", file=sys.stderr)
        return INTERRUPTED_EXIT_CODES[interruption]
    if loop.bus_lost is not None:
        lost_at, why = loop.bus_lost
        print(
            f"coopdrake: {why} at t = {lost_at:.3f} s; the arms held from then",
            file=sys.stderr,
        )
        return EXIT_FAILED
    for line in failed_checks(summary):
        print(f"coopdrake: {line}", file=sys.stderr)
    return EXIT_PASSED if summary["passed"] else EXIT_FAILED


def _write_robots(loop, scenario, out: Path, meshcat, wall, interruption) -> dict:
    """robots.npz, robots.html (with Meshcat) and summary.json; the summary."""
    log = loop.log()
    files = ["robots.npz"]
    save_log_npz(out / "robots.npz", log, loop.stack.signal_columns())
    if meshcat is not None:
        write_replay(loop.stack.visualizer, meshcat, out / "robots.html")
        files.append("robots.html")
    non_finite = non_finite_count(log)
    p_WO = log[signals.OBJECT_STATE][:, 4:7]
    case = {
        "name": "robots",
        "stack": "robots",
        "passed": non_finite == 0,
        "checks": {
            "finite": {"value": non_finite, "limit": 0, "passed": non_finite == 0}
        },
        "object_displacement_m": float(abs(p_WO - p_WO[0]).max()) if len(p_WO) else 0.0,
        **loop.summary_fields(),
        "real_time_factor": loop.time / max(wall, 1e-9),
        "wall_seconds": wall,
        "scenario": scenario_to_yaml(scenario),
    }
    summary = {
        "command": "robots",
        "versions": versions(),
        "passed": case["passed"] and interruption is None and not loop.bus_lost,
        "complete": interruption is None,
        "interrupted": interruption is not None,
        "signal": interruption,
        "cases": [case],
        "files": files,
        "notes": [],
    }
    write_json(out / "summary.json", summary)
    return summary
