"""The ``coopdrake`` command: parse, dispatch, exit.

    coopdrake hold [--scenario FILE.yaml] [--beta B1 ... BN] [--lam L1 ... LN]
    coopdrake carry | hold-beam | carry-beam | capacity-drop [same options]
    coopdrake squeeze-box [--object box|wedge|object_a] [--method socp|paper] ...
    coopdrake sweep SWEEP.yaml [--out DIR] [--workers N] [--scheduler ADDRESS]
                    [--resume] [--save-logs]
    coopdrake robustness [--trials K] [--seed S] [--workers N] ...
    coopdrake compare STUDY.yaml [--trials K] [--seed S] [--workers N] ...
    coopdrake stability [--scenario FILE] [--gains K ...] [--rates R ...] ...
    coopdrake robots [--scenario FILE] --lcm-url URL [--realtime] ...
    coopdrake control [--scenario FILE] --lcm-url URL [--dry-run] ...

Each command takes exactly the flags it honours (``experiments/flags.py``
declares the shared ones once; ``coopdrake <command> --help`` lists them
with their defaults).

Exit codes: 0 every check passed; 1 a check failed (one stderr line per
failed check); 2 bad input (one stderr line, nothing simulated); 130 on
Ctrl-C and 143 on SIGTERM (the finished cases are written and summary.json
says "interrupted": true). A sweep exits 1 when some case failed a check or
raised.
"""

import argparse
import re
import sys

import coopdrake
from coopdrake.experiments.commands import EXPERIMENTS
from coopdrake.experiments.compare import add_compare_arguments, run_compare_command
from coopdrake.experiments.flags import CASE_FLAGS, add_flags
from coopdrake.experiments.interrupts import INTERRUPTED_EXIT_CODES, StopRequests
from coopdrake.experiments.lcm_commands import (
    add_control_arguments,
    add_robots_arguments,
    run_control_command,
    run_robots_command,
)
from coopdrake.experiments.robustness import (
    add_robustness_arguments,
    run_robustness_command,
)
from coopdrake.experiments.runner import DEFAULT_OUT, EXIT_BAD_INPUT, run_experiment
from coopdrake.experiments.stability_study import (
    add_stability_arguments,
    run_stability_command,
)
from coopdrake.experiments.sweep import add_sweep_arguments, run_sweep_command
from coopdrake.experiments.verbosity import add_verbosity_flags, configure

#: What argparse takes for a negative number rather than an option:
#: -1, -.5, -2.5e-3, -inf, -nan.
NEGATIVE_NUMBER = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), as for every other bad input,
    that reads negative numbers as values (``--beta inf -inf`` reaches the
    finiteness check instead of failing as an unknown option ``-inf``)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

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
        command = commands.add_parser(
            experiment.name,
            help=experiment.description,
            description=experiment.description,
            formatter_class=_HelpFormatter,
        )
        add_flags(command, *CASE_FLAGS, out=DEFAULT_OUT / experiment.out_subfolder)
        experiment.add_arguments(command)
        add_verbosity_flags(command)
        command.set_defaults(run=run_experiment)
    for add_arguments, run in (
        (add_sweep_arguments, run_sweep_command),
        (add_robustness_arguments, run_robustness_command),
        (add_compare_arguments, run_compare_command),
        (add_stability_arguments, run_stability_command),
        (add_robots_arguments, run_robots_command),
        (add_control_arguments, run_control_command),
    ):
        command = add_arguments(commands, formatter_class=_HelpFormatter)
        add_verbosity_flags(command)
        command.set_defaults(run=run)
    return parser


def main(argv=None) -> int:
    arguments = make_parser().parse_args(argv)
    configure(quiet=arguments.quiet, verbose=arguments.verbose)
    with StopRequests() as stop:
        try:
            return arguments.run(arguments, stop)
        except (OSError, ValueError) as error:
            message = " ".join(str(error).split())
            print(f"coopdrake: error: {message}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt as interruption:
            name = getattr(interruption, "signal", "SIGINT")
            print(f"coopdrake: interrupted ({name})", file=sys.stderr)
            return INTERRUPTED_EXIT_CODES[name]


if __name__ == "__main__":
    sys.exit(main())
