"""The one scenario pipeline: from a command's input to resolved, validated
cases. Every command plans through it: the case commands and squeeze-box,
control and robots, sweep, robustness, compare and stability.

    the base: the scenario file, or the Sec. V default     (load_base)
      -> the command's default strategy, where the file sets none
      -> the overrides that choose the cases (--beta, --lam)
      -> the command's cases (``commands.EXPERIMENTS``)
      -> the overrides of every case (--duration and --log-period; a
         sweep's and a study's dotted paths)
      -> each case resolved once: checked against its models, every choice
         filled in, its settings and sampling checked         (resolve_case)

Each layer is ``diagrams.scenario.with_overrides`` of the one before, so
an override of ``beta`` or ``allocation.K`` keeps the rest of the
allocation block. Nothing is simulated, and no output touched, before every
case of a command has passed.
"""

import copy
import dataclasses
from pathlib import Path

from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import (
    parse_scenario,
    require_resolved,
    with_overrides,
)
from coopdrake.experiments.checks import check_sampling
from coopdrake.experiments.commands import EXPERIMENTS, weight_overrides
from coopdrake.experiments.settings import CaseScenario, load_case_scenario


def load_base(path: Path | None) -> CaseScenario:
    """The scenario file at ``path`` (validated), or the Sec. V default."""
    return CaseScenario() if path is None else load_case_scenario(path)


def with_default_allocation(base: CaseScenario, command: str) -> CaseScenario:
    """``base`` with the command's default strategy where it sets none
    (``!DynamicNullSpace`` for capacity-drop, ``!WeightedInverse {}``
    elsewhere; point contacts take none)."""
    if base.allocation is not None or base.contact is not None:
        return base
    default = EXPERIMENTS[command].default_allocation
    return dataclasses.replace(base, allocation=copy.deepcopy(default))


def plan(
    base: CaseScenario, command: str, *, choose=None, every=None, arguments=None,
    where: str = "",
) -> list[tuple[str, CaseScenario]]:  # fmt: skip
    """The (name, resolved scenario) cases of ``command`` on ``base``
    (module docstring): ``choose`` and ``every`` are dotted-path overrides
    before and after the command's cases; ``arguments`` the parsed command
    line (None for a sweep or a study).

    Raises:
        ValueError: one line, prefixed by ``where`` when given.
    """
    try:
        base = with_overrides(with_default_allocation(base, command), choose or {})
        cases = EXPERIMENTS[command].cases(base, arguments)
        return [
            (name, resolve_case(with_overrides(scenario, every or {})))
            for name, scenario in cases
        ]
    except ValueError as error:
        raise ValueError(f"{where}: {error}" if where else str(error)) from error


def resolve_case(scenario: CaseScenario, *, where: str = "") -> CaseScenario:
    """One case resolved (``diagrams.resolve.resolve_scenario``: validated,
    models checked, choices filled in) and its sampling checked.

    Raises:
        ValueError: one line, prefixed by ``where`` when given.
    """
    try:
        scenario = resolve_scenario(scenario)
        check_sampling(scenario)
    except ValueError as error:
        message = " ".join(str(error).split())
        raise ValueError(f"{where}: {message}" if where else message) from error
    return scenario


def case_from_yaml(text: str) -> CaseScenario:
    """A resolved case read back in a worker from its YAML text
    (``scenario_to_yaml``): it was validated and resolved when planned, so
    it is neither again.

    Raises:
        ValueError: for text that is not a resolved case.
    """
    case = parse_scenario(text, CaseScenario)
    require_resolved(case, "a worker")
    return case


def run_overrides(arguments) -> dict:
    """``--duration``, ``--log-period`` and ``--control-period`` as
    overrides of every case."""
    overrides = {}
    for key in ("duration", "log_period", "control_period"):
        value = getattr(arguments, key, None)
        if value is None:
            continue
        if not value > 0.0:
            raise ValueError(f"--{key.replace('_', '-')} must be > 0 s, got {value}")
        overrides[key] = value
    return overrides


def plan_command(arguments, command: str | None = None, base=None):
    """The cases of a command line that runs one experiment (the case
    commands; ``command``: the experiment the LCM processes run, ``hold``):
    its ``--scenario`` (or ``base``, already loaded from it),
    ``--beta``/``--lam``, ``--duration``, ``--log-period`` and
    ``--control-period``."""
    if base is None:
        base = load_base(arguments.scenario)
    command = command or arguments.command
    weights = weight_overrides(arguments, with_default_allocation(base, command))
    return plan(
        base, command, choose=weights, every=run_overrides(arguments),
        arguments=arguments,
    )  # fmt: skip
