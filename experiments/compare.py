"""``coopdrake compare``: allocation strategies side by side on shared
scenarios, ideal and under drawn errors, in one table.

A study file (YAML)::

    strategies:                 # name -> an allocation block (a tagged union)
      zero_offset: !WeightedInverse {}
      dynamic: !DynamicNullSpace {}
      qp: !LimitQP {max_rate: [50, 50, 50, 5, 5, 5]}
    scenarios:                  # name -> command, scenario file, overrides
      beam: {command: hold, scenario: ../scenarios/sec_v_beam.yaml}
      drop: {command: capacity-drop, overrides: {duration: 3.0}}
    trials: 8                   # error draws per (strategy, scenario)
    seed: 0

Every (strategy, scenario, trial) is one case on the sweep engine. Trial 0
is the ideal run; trial k >= 1 draws its errors from the scenario's
``robustness`` block (``robustness.draw_errors``), seeded by (seed, scenario,
trial) and never by the strategy: every strategy of a trial meets the same
errors (a paired comparison). A strategy replaces the scenario's own
allocation; the command is applied after it (``capacity-drop`` scripts the
strategy's limits), then the overrides. A strategy that takes no limits has
the configuration limits (eq. (15)) monitored beside it, so every case
reports its limit ratios.

Each case reports the metrics of ``experiments/metrics.py``. Outputs:
``comparison.md`` (per scenario, a row per strategy: the ideal value and
the median and 5-95 % range over the trials of each metric),
``comparison.csv`` / ``.parquet`` (a row per case), ``plots/<metric>.png``
and ``study.json`` (counts, versions, the resolved study). A strategy that
exceeds a limit is a finding, a row of the table; the study fails (exit 1)
only when a case raised or produced a non-finite metric.
"""

import copy
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from coopdrake.diagrams.config_yaml import (
    check_keys,
    load_typed,
    mapping_get,
    read_file,
)
from coopdrake.diagrams.scenario import (
    AllocationConfig,
    ConfigurationLimits,
    resolve_factory_path,
    yaml_error_message,
)
from coopdrake.experiments.cluster import check_case_count, check_engine_arguments
from coopdrake.experiments.flags import DEFAULT_MAX_CASES, ENGINE_FLAGS, add_flags
from coopdrake.experiments.interrupts import NEVER
from coopdrake.experiments.metrics import METRICS, case_metrics
from coopdrake.experiments.outputs import (
    check_writable,
    output_lock,
    report_interruption,
    versions,
    write_json,
    write_text,
)
from coopdrake.experiments.pipeline import load_base, plan
from coopdrake.experiments.robustness import draw_errors, spread
from coopdrake.experiments.runner import DEFAULT_OUT, EXIT_FAILED, EXIT_PASSED
from coopdrake.experiments.settings import CaseScenario
from coopdrake.experiments.sweep import (
    SWEEP_COMMANDS,
    Sweep,
    add_case,
    derived_seed,
    exit_code,
    finished_records,
    path_mappings,
    run_sweep,
)
from coopdrake.experiments.tables import write_tables
from coopdrake.experiments.verbosity import note

#: The columns of comparison.csv before the metrics.
CASE_COLUMNS = ("strategy", "scenario", "trial", "allocation", "command")


@dataclass
class StudyScenarioFile:
    """One scenario entry of a study file (``overrides`` beside it maps
    dotted scenario paths to values)."""

    # A welded-grasp command that takes a strategy (SWEEP_COMMANDS).
    command: str = ""
    # Its base scenario file, relative to the study file; empty: Sec. V.
    scenario: str = ""


@dataclass
class StudyFile:
    """A study file's typed keys."""

    # Name -> an allocation block (a tagged union: ``!WeightedInverse {}``).
    strategies: dict[str, AllocationConfig] = field(default_factory=dict)
    scenarios: dict[str, StudyScenarioFile] = field(default_factory=dict)
    # Error draws per (strategy, scenario) beside the ideal trial 0, and
    # their seed.
    trials: int = 8
    seed: int = 0


STUDY_KEYS = tuple(f.name for f in dataclasses.fields(StudyFile))
SCENARIO_KEYS = (*(f.name for f in dataclasses.fields(StudyScenarioFile)), "overrides")


@dataclass
class StudyScenario:
    """One scenario entry of a study: a command, its base scenario (loaded
    from the file, or the default Sec. V beam) and overrides."""

    name: str
    command: str
    base: CaseScenario
    overrides: dict


@dataclass
class Study:
    """A loaded study: its strategies (name -> allocation config), scenarios,
    trials and seed, and the sweep of its cases."""

    text: str
    strategies: dict
    scenarios: list[StudyScenario]
    trials: int
    seed: int
    sweep: Sweep


def load_study(
    path: Path, *, trials: int | None = None, seed: int | None = None,
    max_cases: int = DEFAULT_MAX_CASES,
):  # fmt: skip
    """Reads a study file and expands it into resolved cases (a Study).

    ``trials`` and ``seed`` replace the file's when given; a study of more
    than ``max_cases`` cases is refused before any is planned.

    Raises:
        ValueError: one line naming the file, the field and the rule.
    """
    path = Path(path)
    try:
        text, node = read_file(path)
        study = read_study(node, text, path.resolve().parent, trials, seed)
        count = len(study.strategies) * len(study.scenarios) * (study.trials + 1)
        check_case_count(count, max_cases, "the study")
        study.sweep = study_sweep(study)
        return study
    except yaml.YAMLError as error:
        message = yaml_error_message(error)
        raise ValueError(f"study file {path}: malformed YAML: {message}") from error
    except ValueError as error:
        message = " ".join(str(error).split())
        raise ValueError(f"study file {path}: {message}") from error


def read_study(node, text: str, folder: Path, trials, seed) -> Study:
    """The study of a composed study file (its sweep not yet expanded)."""
    check_keys(node, STUDY_KEYS)
    _require_tags(mapping_get(node, "strategies"))
    entries = mapping_get(node, "scenarios")
    overrides = {}
    if isinstance(entries, yaml.MappingNode):
        for key, entry in entries.value:
            if isinstance(entry, yaml.MappingNode):
                where = f"scenarios.{key.value}"
                check_keys(entry, SCENARIO_KEYS, where)
                paths = path_mappings(entry, ["overrides"], where)
                overrides[key.value] = paths["overrides"]
    study_file = load_typed(StudyFile, node)
    for strategy in study_file.strategies.values():
        resolve_factory_path(strategy, folder)  # relative to the study file
    trials = study_file.trials if trials is None else trials
    seed = study_file.seed if seed is None else seed
    for name, value in (("trials", trials), ("seed", seed)):
        if value < 0:
            raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")
    for name, value in (
        ("strategies", study_file.strategies),
        ("scenarios", study_file.scenarios),
    ):
        if not value:
            raise ValueError(f"{name} must be a non-empty mapping of names to entries")
    scenarios = [
        _study_scenario(name, entry, overrides.get(name, {}), folder)
        for name, entry in study_file.scenarios.items()
    ]
    return Study(text, study_file.strategies, scenarios, trials, seed, sweep=None)


def _require_tags(node) -> None:
    """Each strategy must name its tag (an untagged block would silently be
    the first strategy of the union)."""
    if not isinstance(node, yaml.MappingNode):
        return
    for key, value in node.value:
        if value.tag in ("tag:yaml.org,2002:map", "tag:yaml.org,2002:null"):
            raise ValueError(
                f"strategies.{key.value}: needs a strategy tag (!WeightedInverse,"
                " !DynamicNullSpace, !MoorePenrose, !LimitQP, !MinimumEffort,"
                " !Custom)"
            )


def _study_scenario(name: str, entry, overrides, folder: Path) -> StudyScenario:
    where = f"scenarios.{name}"
    if entry.command not in SWEEP_COMMANDS:
        raise ValueError(
            f"{where}.command must be one of {', '.join(SWEEP_COMMANDS)} (the"
            f" welded-grasp commands that take an allocation strategy)"
        )
    base = load_base(folder / entry.scenario if entry.scenario else None)
    if base.contact is not None:
        raise ValueError(
            f"{where}: the scenario has point contacts (contact:), whose hold"
            " forces come from the friction cones, not from an allocation strategy"
        )
    return StudyScenario(name, entry.command, base, overrides)


def strategy_base(base: CaseScenario, strategy) -> CaseScenario:
    """``base`` allocating with ``strategy`` instead of its own allocation;
    the configuration limits (eq. (15)) monitored beside a strategy that
    takes none (a scripted drop replaces them: ``capacity-drop``)."""
    monitored = base.monitored_limits
    if monitored is None and not hasattr(strategy, "limits"):
        monitored = ConfigurationLimits()
    return dataclasses.replace(
        base, allocation=copy.deepcopy(strategy), monitored_limits=monitored
    )


def case_scenarios(entry: StudyScenario, strategies: dict) -> dict:
    """Each strategy's case on ``entry``, resolved once: the strategy, then
    the command, then the overrides (trials replace only the errors)."""
    cases = {}
    for name, strategy in strategies.items():
        ((_, scenario),) = plan(
            strategy_base(entry.base, strategy),
            entry.command,
            every=entry.overrides,
            where=f"strategy {name}, scenario {entry.name}",
        )
        cases[name] = scenario
    return cases


def trial_errors(study: Study, scenario_index: int, trial: int):
    """The errors of one trial of one scenario, the same for every strategy:
    none for trial 0, else drawn with the seed (study seed, scenario, trial)."""
    entry = study.scenarios[scenario_index]
    if trial == 0:
        return dataclasses.replace(entry.base.errors, arms=[], object_mass=0.0)
    trial_seed = derived_seed(study.seed, scenario_index, trial)
    return draw_errors(entry.base, np.random.default_rng(trial_seed), trial_seed)


def study_sweep(study: Study) -> Sweep:
    """Every (strategy, scenario, trial) as one case of a sweep."""
    sweep = Sweep("compare", study.text, ["strategy", "scenario", "trial"], [])
    sweep.measure = measure_case
    known = {}
    for index, entry in enumerate(study.scenarios):
        cases = case_scenarios(entry, study.strategies)
        for trial in range(study.trials + 1):
            errors = trial_errors(study, index, trial)
            for name, scenario in cases.items():
                where = f"strategy {name}, scenario {entry.name}, trial {trial}"
                values = {"strategy": name, "scenario": entry.name, "trial": trial}
                values |= {"command": entry.command}
                seed = derived_seed(study.seed, index, trial)
                case = dataclasses.replace(scenario, errors=errors)
                add_case(sweep, case, values, seed, where, known=known)
    return sweep


def measure_case(stack, result) -> dict:
    """The metrics of one finished case (runs in the worker)."""
    metrics = case_metrics(
        stack.scenario,
        result.log,
        stack.arm_names,
        [arm.plant.GetEffortUpperLimits() for arm in stack.believed.controller_arms],
    )
    return {name: float(value) for name, value in metrics.items()}


# Reports.


def comparison_rows(records: list[dict]) -> list[dict]:
    """One row per finished case: the case's place, each metric, outcome."""
    names = list(METRICS)
    extra = sorted(
        {
            name
            for record in records
            if record["summary"]
            for name in record["summary"]["metrics"]
            if name not in METRICS
        }
    )
    rows = []
    for record in records:
        summary = record["summary"] or {}
        metrics = summary.get("metrics", {})
        row = {
            key: record["values"][key] for key in CASE_COLUMNS if key != "allocation"
        }
        row["allocation"] = summary.get("allocation")
        for name in names + extra:
            row[name] = metrics.get(name, math.nan)
        row["checks_passed"] = record["passed"]
        row["failed_checks"] = ", ".join(
            f"{name} = {check['value']:.4g} (limit {check['limit']:.4g})"
            if isinstance(check["value"], int | float) else name
            for name, check in summary.get("checks", {}).items()
            if not check["passed"]
        )  # fmt: skip
        row["case_id"] = record["case_id"]
        row["wall_seconds"] = record["wall_seconds"]
        row["error"] = record["error"]
        rows.append({key: row[key] for key in (*CASE_COLUMNS, *row) if key in row})
    return rows


def problems(rows: list[dict]) -> list[str]:
    """One line per case that raised or has a non-finite metric."""
    lines = []
    for row in rows:
        where = f"{row['strategy']} on {row['scenario']}, trial {row['trial']}"
        if row["error"]:
            lines.append(f"{where}: raised {row['error']}")
            continue
        bad = [name for name in METRICS if not math.isfinite(row[name])]
        if bad:
            lines.append(f"{where}: non-finite {', '.join(bad)}")
    return lines


def _cell(values: list[float], ideal: float | None) -> str:
    text = "–" if ideal is None else f"{ideal:.4g}"
    if values:
        band = spread(values)
        text += f" · {band['median']:.4g} [{band['p5']:.4g}, {band['p95']:.4g}]"
    return text


def comparison_table(rows: list[dict], study: Study) -> str:
    """comparison.md: per scenario, a row per strategy; each cell the ideal
    value, then the median [5 %, 95 %] over the trials with errors; the
    ``checks`` column counts the trials whose checks all passed; then every
    failed check by case."""
    lines = [
        "# Allocation strategies compared",
        "",
        f"{len(study.strategies)} strategies, {len(study.scenarios)} scenarios,"
        f" trial 0 ideal and {study.trials} error draws each (seed {study.seed}).",
        "Each cell: ideal · median [5 %, 95 %] over the draws. checks: the",
        "trials whose checks all passed, of those that ran. A failed check is a",
        "finding about a strategy, not a failure of the study: the command",
        "exits 0 (1 only when a case raised or a metric is not finite).",
    ]
    header = "| strategy | checks | " + " | ".join(METRICS) + " |"
    units = "| | | " + " | ".join(unit or "–" for unit in METRICS.values()) + " |"
    for entry in study.scenarios:
        lines += ["", f"## {entry.name} ({entry.command})", "", header, units]
        lines.append("|---" * (len(METRICS) + 2) + "|")
        for strategy in study.strategies:
            mine = [
                r for r in rows
                if r["scenario"] == entry.name and r["strategy"] == strategy
                and not r["error"]
            ]  # fmt: skip
            cells = [f"{sum(bool(r['checks_passed']) for r in mine)}/{len(mine)}"]
            for metric in METRICS:
                ideal = [r[metric] for r in mine if r["trial"] == 0]
                drawn = [r[metric] for r in mine if r["trial"] > 0]
                cells.append(_cell(drawn, ideal[0] if ideal else None))
            lines.append(f"| {strategy} | " + " | ".join(cells) + " |")
    return "\n".join(lines + failed_check_lines(rows)) + "\n"


def failed_check_lines(rows: list[dict]) -> list[str]:
    """comparison.md's "Failed checks" section: one line per case with a
    failed check, naming each with its value and limit."""
    failed = [row for row in rows if not row["error"] and row["failed_checks"]]
    lines = ["", "## Failed checks", ""]
    if not failed:
        return [*lines, "None: every check of every case passed."]
    return lines + [
        f"- {row['strategy']} on {row['scenario']}, trial {row['trial']}:"
        f" {row['failed_checks']}"
        for row in failed
    ]


def plot_metric(rows: list[dict], study: Study, metric: str, path: Path) -> None:
    """Per scenario, the strategies side by side: box plots of ``metric``
    over the trials with errors, the ideal run as a cross."""
    from coopdrake.experiments.figures import pyplot, save_figure

    plt = pyplot()
    count = len(study.scenarios)
    figure, axes = plt.subplots(1, count, figsize=(4.0 * count, 3.8), squeeze=False)
    names = list(study.strategies)
    for ax, entry in zip(axes[0], study.scenarios, strict=True):
        mine = [r for r in rows if r["scenario"] == entry.name and not r["error"]]
        drawn = [
            [r[metric] for r in mine if r["strategy"] == s and r["trial"] > 0]
            for s in names
        ]
        if any(drawn):
            ax.boxplot(drawn, positions=range(1, len(names) + 1))
        for position, strategy in enumerate(names, start=1):
            ideal = [
                r[metric] for r in mine if r["strategy"] == strategy and r["trial"] == 0
            ]
            ax.plot(
                [position] * len(ideal),
                ideal,
                "rx",
                label="ideal" if position == 1 else None,
            )
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, fontsize=8)
        ax.set_title(f"{entry.name} ({entry.command})", fontsize=10)
        unit = METRICS.get(metric, "")
        ax.set_ylabel(f"{metric} ({unit})" if unit else metric)
        if metric.startswith(("limit_ratio", "measured_limit_ratio")):
            ax.axhline(1.0, color="k", linewidth=0.8, linestyle="--")  # the limit
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=8)
    save_figure(plt, figure, path)


def finish_study(
    study: Study, out_dir: Path, *, interrupted: str | None, plots: bool = True
) -> dict:
    """comparison.md/.csv/.parquet, plots/ (with ``plots``) and study.json
    from cases/."""
    records = finished_records(study.sweep, out_dir)
    rows = comparison_rows(records)
    write_tables(rows, out_dir, name="comparison")
    write_text(out_dir / "comparison.md", comparison_table(rows, study))
    if rows and plots:
        (out_dir / "plots").mkdir(parents=True, exist_ok=True)
        for metric in METRICS:
            plot_metric(rows, study, metric, out_dir / "plots" / f"{metric}.png")
    lines = problems(rows)
    summary = {
        "command": "compare",
        "versions": versions(),
        "study": study.text,
        "strategies": {
            name: f"!{type(config).__name__}"
            for name, config in study.strategies.items()
        },
        "scenarios": {e.name: e.command for e in study.scenarios},
        "trials": study.trials,
        "seed": study.seed,
        "cases": len(study.sweep.cases),
        "finished": len(records),
        "failed": len(lines),
        "errors": sum(bool(row["error"]) for row in rows),
        "problems": lines,
        "retried": sum(record.get("attempts", 1) > 1 for record in records),
        "interrupted": interrupted is not None,
        "signal": interrupted,
        "passed": not interrupted and len(records) == len(study.sweep.cases)
        and not lines,
    }  # fmt: skip
    write_json(out_dir / "study.json", summary)
    return summary


# The command.


def add_compare_arguments(commands, *, formatter_class):
    """The ``compare`` subcommand; returns its parser."""
    compare = commands.add_parser(
        "compare",
        help="allocation strategies side by side on shared scenarios, ideal and"
        " with errors",
        description="Runs every (strategy, scenario, trial) of a study file (see"
        " experiments/compare.py) on the sweep engine and writes one table.",
        formatter_class=formatter_class,
    )
    compare.add_argument("file", type=Path, metavar="STUDY.yaml", help="study file")
    add_flags(
        compare, "trials", "seed", *ENGINE_FLAGS,
        help={
            "trials": "error draws per case (default: the study's)",
            "seed": "seed of the draws (default: the study's)",
        },
        out=DEFAULT_OUT / "compare",
    )  # fmt: skip
    return compare


def run_compare_command(arguments, stop=NEVER) -> int:
    """The compare command: load, run on the sweep engine, report."""
    security = check_engine_arguments(arguments)
    for flag in ("trials", "seed"):
        value = getattr(arguments, flag)
        if value is not None and value < 0:
            raise ValueError(f"--{flag} must be >= 0, got {value}")
    study = load_study(
        arguments.file, trials=arguments.trials, seed=arguments.seed,
        max_cases=arguments.max_cases,
    )  # fmt: skip
    note(f"planning {len(study.sweep.cases):,} cases")
    check_writable(arguments.out)
    with output_lock(arguments.out, "compare"):
        summary = run_sweep(
            study.sweep,
            arguments.out,
            workers=arguments.workers,
            scheduler=arguments.scheduler,
            security=security,
            resume=arguments.resume,
            finish=lambda sweep, out, interrupted: finish_study(
                study, out, interrupted=interrupted, plots=not arguments.no_plots
            ),
            stop=stop,
        )
    print(  # the result: printed even with --quiet
        f"{summary['finished']} of {summary['cases']} cases finished;"
        f" wrote {arguments.out}/comparison.md"
    )
    for line in summary["problems"]:
        print(f"coopdrake: {line}", file=sys.stderr)
    report_interruption(summary)
    if summary["interrupted"]:
        return exit_code(summary)
    return EXIT_PASSED if summary["passed"] else EXIT_FAILED
