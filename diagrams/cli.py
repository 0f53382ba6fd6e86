"""The ``coopdrake`` command: parse, pick an experiment, run it, exit.

    coopdrake hold [--scenario FILE.yaml] [--beta B1 ... BN] [--lam L1 ... LN]
    coopdrake carry | hold-beam | carry-beam | capacity-drop [same options]
    coopdrake sweep SWEEP.yaml [--out DIR] [--workers N] [--scheduler ADDRESS]
                    [--resume] [--save-logs]

Every command also takes --duration S, --out DIR, --log-period S and
--no-html (``coopdrake <command> --help`` lists them with their defaults).

Exit codes: 0 every check passed; 1 a check failed (one stderr line per
failed check); 2 bad input (one stderr line, nothing simulated); 130 Ctrl-C
(the finished cases are written and summary.json says "interrupted": true).
A sweep exits 1 when some case failed a check or raised.
"""

import argparse
import dataclasses
import sys
from pathlib import Path

import yaml

import coopdrake
from coopdrake.diagrams.cooperative_stack import resolve_scenario
from coopdrake.diagrams.experiments import (
    EXPERIMENTS,
    SQUEEZE_OBJECTS,
    ContactOptions,
    Weights,
)
from coopdrake.diagrams.robustness import robustness_sweep, write_report
from coopdrake.diagrams.runner import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    exit_code,
    failed_checks,
    run_cases,
)
from coopdrake.diagrams.scenario import Scenario, load_scenario, validate_scenario
from coopdrake.diagrams.sweep import exit_code as sweep_exit_code
from coopdrake.diagrams.sweep import finished_records, load_sweep, run_sweep
from coopdrake.systems.contact_forces import HOLD_FORCE_METHODS

DEFAULT_OUT = Path("coopdrake-out")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), as for every other bad input."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"coopdrake: error: {message}\n")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds "(default: ...)" to each option whose help does not say it."""

    def _get_help_string(self, action):
        if "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="coopdrake", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--version", action="version", version=f"coopdrake {coopdrake.__version__}"
    )
    commands = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser
    )
    for experiment in EXPERIMENTS.values():
        out = DEFAULT_OUT / experiment.out_subfolder
        command = commands.add_parser(
            experiment.name,
            help=experiment.description,
            description=experiment.description,
            formatter_class=_HelpFormatter,
        )
        command.add_argument(
            "--scenario",
            type=Path,
            metavar="FILE",
            help="scenario YAML file (default: the Sec. V beam of"
            " examples/scenarios/sec_v_beam.yaml)",
        )
        command.add_argument(
            "--duration",
            type=float,
            metavar="S",
            help="simulated seconds per case (default: the scenario's, 5 s)",
        )
        if experiment.name == "squeeze-box":
            _add_contact_options(command)
        else:
            command.add_argument(
                "--beta",
                type=float,
                nargs="+",
                metavar="B",
                help="load shares, one per arm, summing to 1 (default: the"
                " scenario's; empty there: zero-offset weights)",
            )
            command.add_argument(
                "--lam",
                type=float,
                nargs="+",
                metavar="L",
                help="compensation weights, one per arm, summing to 1; needs"
                " --beta (default: lambda = beta)",
            )
        command.add_argument(
            "--out", type=Path, default=out, metavar="DIR", help="output folder"
        )
        command.add_argument(
            "--log-period",
            type=float,
            metavar="S",
            help="logger sampling period (default: the scenario's, 0.01 s)",
        )
        command.add_argument(
            "--no-html",
            action="store_true",
            help="write no Meshcat replay (.html)",
        )
    sweep = commands.add_parser(
        "sweep",
        help="many cases of one command, in parallel (Dask), resumable",
        description="Runs the cases of a sweep file (see diagrams/sweep.py) on"
        " a local Dask cluster, an existing one, or in this process.",
        formatter_class=_HelpFormatter,
    )
    sweep.add_argument("file", type=Path, metavar="SWEEP.yaml", help="sweep file")
    _add_engine_options(sweep, DEFAULT_OUT / "sweep")
    sweep.add_argument(
        "--save-logs", action="store_true", help="also write cases/<id>.npz"
    )
    robustness = commands.add_parser(
        "robustness",
        help="the Sec. V cases under drawn calibration, model and sensor errors",
        description="Runs the three Sec. V cases with K draws each from the"
        " scenario's robustness error distribution, on the sweep engine.",
        formatter_class=_HelpFormatter,
    )
    robustness.add_argument(
        "--trials", type=int, default=8, metavar="K", help="error draws per case"
    )
    robustness.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the draws"
    )
    robustness.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="scenario YAML file; its robustness block sets the standard"
        " deviations (default: the Sec. V beam, 2 mm / 0.5 deg grasps, 1 mm /"
        " 0.2 deg bases, 2 %% mass, 0.3 N / 0.03 N·m bias, 0.2 N / 0.02 N·m"
        " noise, 50 Hz)",
    )
    robustness.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="simulated seconds per trial (default: the scenario's, 5 s)",
    )
    _add_engine_options(robustness, DEFAULT_OUT / "robustness")
    return parser


def _add_contact_options(command) -> None:
    """squeeze-box's options (defaults: ContactConfig's)."""
    command.add_argument(
        "--object", choices=SQUEEZE_OBJECTS, default="box", help="the object"
    )
    command.add_argument(
        "--method",
        choices=HOLD_FORCE_METHODS,
        help="hold force: the exact SOCP or the paper's direction method"
        " (default: socp)",
    )
    command.add_argument(
        "--hold-margin",
        type=float,
        metavar="S",
        help="factor on the least hold force (default: 1.5)",
    )
    command.add_argument(
        "--mu",
        type=float,
        metavar="MU",
        help="the plant's friction coefficient (default: 0.6)",
    )
    command.add_argument(
        "--allocator-mu",
        type=float,
        metavar="MU",
        help="the friction coefficient the allocator believes (default: --mu)",
    )


def _add_engine_options(command, out: Path) -> None:
    """--out, --workers, --scheduler and --resume of the commands that sweep."""
    command.add_argument(
        "--out", type=Path, default=out, metavar="DIR", help="output folder"
    )
    command.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes (default: one per core; 1: in this"
        " process, without Dask)",
    )
    command.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="an existing Dask scheduler, e.g. tcp://HOST:8786 (default: a"
        " local cluster)",
    )
    command.add_argument(
        "--resume", action="store_true", help="run only the cases with no result"
    )


def run_robustness_command(arguments) -> int:
    """The robustness command: draw, run on the sweep engine, report."""
    _check_engine_options(arguments)
    base = (
        Scenario() if arguments.scenario is None else load_scenario(arguments.scenario)
    )
    if arguments.duration is not None:
        base = dataclasses.replace(base, duration=arguments.duration)
    validate_scenario(base)
    sweep = robustness_sweep(base, trials=arguments.trials, seed=arguments.seed)
    _check_writable(arguments.out)
    summary = run_sweep(
        sweep,
        arguments.out,
        workers=arguments.workers,
        scheduler=arguments.scheduler,
        resume=arguments.resume,
    )
    print(write_report(finished_records(sweep, arguments.out), arguments.out))
    return _report_sweep(summary, arguments.out)


def _check_engine_options(arguments) -> None:
    if arguments.workers is not None and arguments.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {arguments.workers}")
    if arguments.workers is not None and arguments.scheduler is not None:
        raise ValueError("--workers and --scheduler exclude each other")


def _report_sweep(summary: dict, out: Path) -> int:
    print(
        f"{summary['finished']} of {summary['cases']} cases finished,"
        f" {summary['failed']} failed ({summary['errors']} raised);"
        f" wrote {out}/results.parquet"
    )
    if summary["failed"]:
        print(
            f"coopdrake: {summary['failed']} of {summary['finished']} cases failed"
            f" ({summary['errors']} raised)",
            file=sys.stderr,
        )
    if summary["interrupted"]:
        print("coopdrake: interrupted; the finished cases are written", file=sys.stderr)
    return sweep_exit_code(summary)


def run_sweep_command(arguments) -> int:
    """The sweep command: load, run, report; the exit code."""
    _check_engine_options(arguments)
    sweep = load_sweep(arguments.file)
    _check_writable(arguments.out)
    summary = run_sweep(
        sweep,
        arguments.out,
        workers=arguments.workers,
        scheduler=arguments.scheduler,
        resume=arguments.resume,
        save_logs=arguments.save_logs,
    )
    return _report_sweep(summary, arguments.out)


def plan_cases(arguments) -> list[tuple[str, Scenario]]:
    """The (name, resolved scenario) cases of a command; ValueError if bad."""
    if arguments.scenario is None:
        base, file_sets_beta = Scenario(), False
    else:
        base = load_scenario(arguments.scenario)
        # Which keys the file sets (composed, not constructed: the file may
        # hold Drake's tags such as !Rpy).
        node = yaml.compose(arguments.scenario.read_text(), Loader=yaml.SafeLoader)
        file_sets_beta = isinstance(node, yaml.MappingNode) and any(
            key.value == "beta" for key, _ in node.value
        )
    overrides = {"duration": arguments.duration, "log_period": arguments.log_period}
    for key, value in overrides.items():
        if value is not None and not value > 0.0:
            raise ValueError(f"--{key.replace('_', '-')} must be > 0 s, got {value}")
    base = dataclasses.replace(
        base, **{key: value for key, value in overrides.items() if value is not None}
    )
    validate_scenario(base)
    weights = Weights(
        beta=getattr(arguments, "beta", None), lam=getattr(arguments, "lam", None)
    )
    contact = None
    if arguments.command == "squeeze-box":
        contact = ContactOptions(
            object=arguments.object,
            method=arguments.method,
            hold_margin=arguments.hold_margin,
            mu=arguments.mu,
            allocator_mu=arguments.allocator_mu,
        )
    experiment = EXPERIMENTS[arguments.command]
    # Weights given on the command line are named after their flags.
    names = {
        "beta_name": "beta" if weights.beta is None else "--beta",
        "lam_name": "lam" if weights.lam is None else "--lam",
    }
    return [
        (name, resolve_scenario(scenario, **names))
        for name, scenario in experiment.cases(base, weights, file_sets_beta, contact)
    ]


def _check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".coopdrake-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise ValueError(
            f"output folder {folder} is not writable: {error.strerror}"
        ) from error


class _Progress:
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


def format_contact_table(cases: list[dict]) -> str:
    """A plain-text table of point-contact case summaries."""
    lines = [
        "case              contact  f_n alloc  f_n meas  max usage  max slip (mm)"
        "  squeeze (N)  RTF   passed"
    ]
    for case in cases:
        for index, contact in enumerate(case["contacts"]):
            first = index == 0
            usage = contact["max_friction_usage"]
            lines.append(
                f"{case['name'] if first else '':<17} {index + 1:>7}"
                f" {contact['desired_normal_N']:>10.2f}"
                f" {contact['measured_normal_N']:>9.2f}"
                f" {'-' if usage is None else f'{usage:.2f}':>10}"
                f" {1000 * contact['max_slip_m']:>14.2f}"
                + (
                    f"  {case['squeeze_N']:>11.2f}  {case['real_time_factor']:>4.2f}"
                    f"  {'yes' if case['passed'] else 'NO'}"
                    if first
                    else ""
                )
            )
    return "\n".join(lines)


def format_table(cases: list[dict]) -> str:
    """A plain-text table of the case summaries."""
    if cases and "contacts" in cases[0]:
        return format_contact_table(cases)
    lines = [
        "case                          arm   f_z des  f_z meas  t_x des  t_x meas"
        "  |Gh-h_o|   pos err (m)  RTF   passed"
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
                    f"   {case['object_position_error_m']:>10.2e}"
                    f"  {case['real_time_factor']:>4.2f}"
                    f"  {'yes' if case['passed'] else 'NO'}"
                    if first
                    else ""
                )
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    arguments = make_parser().parse_args(argv)
    engines = {"sweep": run_sweep_command, "robustness": run_robustness_command}
    if arguments.command in engines:
        try:
            return engines[arguments.command](arguments)
        except (OSError, ValueError) as error:
            print(f"coopdrake: error: {' '.join(str(error).split())}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print("coopdrake: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
    try:
        cases = plan_cases(arguments)
        _check_writable(arguments.out)
        summary = run_cases(
            arguments.command,
            cases,
            arguments.out,
            html=not arguments.no_html,
            progress=_Progress,
        )
    except (OSError, ValueError) as error:
        print(f"coopdrake: error: {' '.join(str(error).split())}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("coopdrake: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if summary["cases"]:
        print(format_table(summary["cases"]))
    for note in summary["notes"]:
        print(note)
    print(f"wrote {arguments.out}/summary.json")
    for line in failed_checks(summary):
        print(f"coopdrake: {line}", file=sys.stderr)
    if summary["interrupted"]:
        print("coopdrake: interrupted; the finished cases are written", file=sys.stderr)
    return exit_code(summary)


if __name__ == "__main__":
    sys.exit(main())
