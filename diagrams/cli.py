"""The ``coopdrake`` command: the Sec. V experiments and two scenarios.

    coopdrake hold-beam [--beta B1 B2] [--lam L1 L2] [--duration S]
                        [--out DIR] [--scenario FILE.yaml]
    coopdrake carry-beam [--duration S] [--out DIR] [--scenario FILE.yaml]
    coopdrake capacity-drop [--duration S] [--out DIR] [--scenario FILE.yaml]

hold-beam without --beta runs the three load distributions of Sec. V (5 s
each) into ./coopdrake-out; carry-beam and capacity-drop write into
./coopdrake-out/<command>. Bad input ends with one line on stderr and exit
code 2.
"""

import argparse
import dataclasses
import sys
from pathlib import Path

import coopdrake
from coopdrake.diagrams.experiments import (
    SECTION_V_CASES,
    capacity_drop_scenario,
    carry_beam_scenario,
    case_name,
    export_diagrams,
    format_table,
    simulate_case,
    write_case_files,
    write_summary,
)
from coopdrake.diagrams.scenario import Scenario, load_scenario
from coopdrake.diagrams.visualization import start_meshcat, write_replay
from coopdrake.systems.validation import as_compensation_weights, as_load_shares

DEFAULT_OUT = Path("coopdrake-out")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), as for every other bad input."""

    def error(self, message):
        self.exit(2, f"coopdrake: error: {message}\n")


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="coopdrake", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--version", action="version", version=f"coopdrake {coopdrake.__version__}"
    )
    commands = parser.add_subparsers(
        dest="command", required=True, parser_class=_Parser
    )
    for name, text in (
        ("hold-beam", "hold the beam at rest (Sec. V, Figs. 5-7)"),
        ("carry-beam", "lift the beam 0.2 m and move it 0.2 m sideways in 3 s"),
        ("capacity-drop", "arm 2's payload limit falls; dynamic allocation"),
    ):
        command = commands.add_parser(name, help=text, description=text)
        command.add_argument(
            "--duration", type=float, help="simulated seconds per case"
        )
        command.add_argument("--out", type=Path, help="output folder")
        command.add_argument("--scenario", type=Path, help="scenario YAML file")
        if name == "hold-beam":
            command.add_argument("--beta", type=float, nargs=2, metavar=("B1", "B2"))
            command.add_argument("--lam", type=float, nargs=2, metavar=("L1", "L2"))
    return parser


def plan_cases(arguments) -> tuple[Path, list[tuple[str, Scenario]]]:
    """The output folder and the (name, scenario) cases of a command."""
    base = (
        Scenario() if arguments.scenario is None else load_scenario(arguments.scenario)
    )
    if arguments.duration is not None:
        if not arguments.duration > 0.0:
            raise ValueError(f"--duration must be > 0 s, got {arguments.duration}")
        base = dataclasses.replace(base, duration=arguments.duration)
    if arguments.command == "hold-beam":
        out = arguments.out or DEFAULT_OUT
        if arguments.lam is not None and arguments.beta is None:
            raise ValueError("--lam needs --beta")
        weights = (
            [(arguments.beta, arguments.lam or arguments.beta)]
            if arguments.beta is not None
            else SECTION_V_CASES
        )
        cases = []
        for beta, lam in weights:
            as_load_shares(beta, len(base.arms), "--beta")
            as_compensation_weights(lam, len(base.arms), "--lam")
            cases.append(
                (
                    case_name(beta, lam),
                    dataclasses.replace(base, beta=list(beta), lam=list(lam)),
                )
            )
        return out, cases
    out = arguments.out or DEFAULT_OUT / arguments.command
    make = (
        carry_beam_scenario
        if arguments.command == "carry-beam"
        else capacity_drop_scenario
    )
    return out, [(arguments.command, make(base))]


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


def run(arguments) -> dict:
    out, cases = plan_cases(arguments)
    _check_writable(out)
    meshcat = start_meshcat()
    summaries, notes = [], []
    for index, (name, scenario) in enumerate(cases, start=1):
        meshcat.Delete()
        progress = _Progress(f"{arguments.command} case {index}/{len(cases)} {name}")
        stack, result = simulate_case(
            scenario, name=name, meshcat=meshcat, progress=progress
        )
        write_case_files(result, out, [arm.name for arm in stack.cooperative.arms])
        write_replay(stack.visualizer, meshcat, out / f"{name}.html")
        if index == 1:
            notes = export_diagrams(stack, out)
        summaries.append(result.summary)
    summary = {"command": arguments.command, "cases": summaries}
    write_summary(out / "summary.json", summary)
    print(format_table(summaries))
    for note in notes:
        print(note)
    print(f"wrote {out}/summary.json")
    return summary


def main(argv=None) -> int:
    arguments = make_parser().parse_args(argv)
    try:
        run(arguments)
    except (OSError, ValueError) as error:
        print(f"coopdrake: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
