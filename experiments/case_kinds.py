"""The kinds of case the runner knows, and the one place that tells them
apart.

A ``CaseKind`` bundles what the application does with one kind of stack:
how to build it (``diagrams``), which checks and summary fields its cases
have, which plots it draws and how its summaries print. The runner, the
sweeps and the CLI go through ``case_kind(scenario)`` (or the ``stack``
name a case summary records) and never ask which stack they have.
"""

from collections.abc import Callable
from dataclasses import dataclass

from coopdrake.diagrams.cooperative_stack import build_cooperative_stack
from coopdrake.diagrams.squeeze_stack import build_squeeze_stack
from coopdrake.experiments.checks import evaluate_welded_case
from coopdrake.experiments.plots import welded_plots
from coopdrake.experiments.squeeze_results import evaluate_squeeze_case, squeeze_plots
from coopdrake.experiments.tables import format_contact_table, format_welded_table


@dataclass(frozen=True)
class CaseKind:
    """What the application does with the cases of one kind of stack.

    ``build(scenario, *, meshcat)`` returns a ``diagrams.stack.Stack``;
    ``evaluate(stack, log, windows)`` its checks and summary fields (which
    include ``object_position_error_m``); ``plots(stack, result)`` maps a
    file-name suffix to a function writing that PNG; ``format_table(cases)``
    prints case summaries.
    """

    name: str
    build: Callable
    evaluate: Callable
    plots: Callable
    format_table: Callable


def build_welded_case(scenario, *, meshcat=None):
    """The welded-grasp stack of a resolved case, its ``monitored_limits``
    logged beside a strategy that takes none."""
    return build_cooperative_stack(
        scenario, monitored_limits=scenario.monitored_limits, meshcat=meshcat
    )


WELDED = CaseKind(
    "welded",
    build_welded_case,
    evaluate_welded_case,
    welded_plots,
    format_welded_table,
)
POINT_CONTACT = CaseKind(
    "point_contact",
    build_squeeze_stack,
    evaluate_squeeze_case,
    squeeze_plots,
    format_contact_table,
)
CASE_KINDS = {kind.name: kind for kind in (WELDED, POINT_CONTACT)}


def case_kind(scenario) -> CaseKind:
    """Point contacts when the scenario has ``contact``, else welded grasps."""
    return POINT_CONTACT if scenario.contact is not None else WELDED


def format_cases(cases: list[dict]) -> str:
    """The case summaries as tables, one per kind of stack, in run order."""
    kinds = list(dict.fromkeys(case["stack"] for case in cases))
    return "\n".join(
        CASE_KINDS[kind].format_table([c for c in cases if c["stack"] == kind])
        for kind in kinds
    )
