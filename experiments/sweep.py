"""Sweeps: many cases of one command, in parallel, resumable, nothing lost.

A sweep file (YAML) names a command, an optional base scenario, overrides, a
grid and random draws::

    command: hold                 # hold, carry, carry-beam or capacity-drop
    scenario: beam.yaml           # optional, relative to the sweep file
    overrides: {duration: 2.0}    # dotted path into Scenario -> value
    grid:                         # dotted path -> values; cases = product
      beta: [[0.5, 0.5], [0.7, 0.3]]
      lam: [[], [1.0, 0.0]]
    samples: 0                    # random draws per grid point (0: none)
    seed: 0
    random:                       # dotted path -> distribution
      impedance.nullspace_stiffness: {distribution: uniform, low: 5.0, high: 20.0}
      X_WO.translation: {distribution: normal, mean: [0.45, 0, 0.4], std: [0, 0.01, 0]}

The file is read with Drake's ``yaml_load_typed`` into ``SweepFile`` (an
unknown key or a wrong type is one line naming it); ``overrides`` and
``grid`` map dotted paths to values, typed at their paths by the scenario's
schema. Dotted paths go through the scenario's fields and list indices
(``arms.1.X_WA.translation``); an optional block that is absent (``carry``)
starts from its defaults. Every case is planned through the one pipeline
(``experiments/pipeline.py``: the command's cases, then the overrides and
the case's values, resolved once), so a value of the wrong type, a bad path
or an invalid value makes the sweep file bad (exit 2) before anything runs.

Engine: Dask distributed (``experiments/cluster.py``). Each task gets plain
data (the resolved scenario as YAML text) and returns plain JSON
(``run_case_task``); it builds its own diagram in the worker, so no Drake
object crosses a process boundary. By default a LocalCluster of one
single-threaded process per core; ``scheduler`` sends the same tasks to an
existing cluster (``dask scheduler`` and ``dask worker ADDRESS``);
``workers=1`` runs in this process.

Files in the output folder: ``cases/<id>.json`` (written atomically as each
case finishes; with ``save_logs`` also ``cases/<id>.npz``, which on a cluster
needs a folder every worker can write), ``results.parquet`` and
``results.csv`` (one row per case), ``sweep.json`` (what ran, versions,
counts) and ``plots/``.
"""

import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from coopdrake.diagrams.config_yaml import (
    check_keys,
    load_typed,
    mapping_pop,
    read_file,
    to_text,
)
from coopdrake.diagrams.scenario import scenario_to_yaml, yaml_error_message
from coopdrake.experiments.cluster import (
    check_case_count,
    check_engine_arguments,
    dask_map,
    default_workers,
)
from coopdrake.experiments.flags import DEFAULT_MAX_CASES, ENGINE_FLAGS, add_flags
from coopdrake.experiments.interrupts import (
    INTERRUPTED_EXIT_CODES,
    NEVER,
    Interrupted,
)
from coopdrake.experiments.outputs import (
    check_writable,
    output_lock,
    report_interruption,
    save_log_npz,
    versions,
    write_json,
)
from coopdrake.experiments.pipeline import case_from_yaml, load_base, plan
from coopdrake.experiments.runner import (
    DEFAULT_OUT,
    EXIT_FAILED,
    EXIT_PASSED,
    simulate_case,
)
from coopdrake.experiments.tables import write_tables
from coopdrake.experiments.verbosity import note, quiet

#: Commands a sweep can run: those that make one case from a scenario.
SWEEP_COMMANDS = ("hold", "carry", "carry-beam", "capacity-drop")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}


@dataclass
class RandomDraw:
    """One random path's distribution: ``uniform`` (``low``, ``high``) or
    ``normal`` (``mean``, ``std``), scalars or lists (broadcast together)."""

    distribution: str = ""
    low: np.ndarray = field(default_factory=lambda: np.zeros(0))
    high: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mean: np.ndarray = field(default_factory=lambda: np.zeros(0))
    std: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass
class SweepFile:
    """A sweep file's typed keys (``overrides`` and ``grid`` beside them map
    dotted scenario paths to values, ``PATH_KEYS``)."""

    # hold, carry, carry-beam or capacity-drop.
    command: str = ""
    # The base scenario file, relative to the sweep file; empty: Sec. V.
    scenario: str = ""
    # Random draws per grid point (0: none), and their seed.
    samples: int = 0
    seed: int = 0
    # Dotted path -> its distribution.
    random: dict[str, RandomDraw] = field(default_factory=dict)


#: The keys whose values are dotted scenario paths to values, typed at their
#: paths by the scenario's schema: applied to every case, and the grid.
PATH_KEYS = ("overrides", "grid")
SWEEP_KEYS = (*(f.name for f in dataclasses.fields(SweepFile)), *PATH_KEYS)


@dataclass
class SweepCase:
    """One case of a sweep: its id, seed, swept values and scenario text."""

    case_id: str
    seed: int
    values: dict
    scenario_yaml: str


@dataclass
class Sweep:
    """The cases of a sweep and what each reports.

    ``measure``: None, or a module-level function (Dask pickles it by name)
    called in the worker as measure(stack, result) after each case; its
    plain-JSON dict becomes the summary's ``metrics``.
    """

    command: str
    text: str
    grid_paths: list[str]
    random_paths: list[str]
    cases: list[SweepCase] = field(default_factory=list)
    measure: object = None


# The sweep file.


def _plain(value):
    """numpy values as plain Python (JSON and YAML safe)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def draw(distribution: RandomDraw, rng: np.random.Generator, path: str):
    """One draw of a RandomDraw (scalars or lists, as given)."""
    kind = distribution.distribution
    if kind not in DISTRIBUTIONS:
        raise ValueError(
            f"random.{path}.distribution must be one of {', '.join(DISTRIBUTIONS)}"
        )
    names = DISTRIBUTIONS[kind]
    given = [n for n in ("low", "high", "mean", "std") if getattr(distribution, n).size]
    if sorted(given) != sorted(names):
        raise ValueError(
            f"random.{path}: a {kind} distribution takes exactly {' and '.join(names)}"
        )
    first, second = (getattr(distribution, name) for name in names)
    try:
        np.broadcast(first, second)
    except ValueError as error:
        raise ValueError(
            f"random.{path}: {' and '.join(names)} must have the same length"
        ) from error
    if not (np.isfinite(first).all() and np.isfinite(second).all()):
        raise ValueError(f"random.{path}: {' and '.join(names)} must be finite")
    if kind == "uniform":
        if np.any(second < first):
            raise ValueError(f"random.{path}: high must be >= low")
        return _plain(rng.uniform(first, second))
    if np.any(second < 0.0):
        raise ValueError(f"random.{path}: std must be >= 0")
    return _plain(rng.normal(first, second))


def derived_seed(*keys: int) -> int:
    """A seed for one case, derived from the study's seed and the case's
    place in it (numpy's SeedSequence: independent streams per key)."""
    return int(np.random.SeedSequence(list(keys)).generate_state(1)[0])


def case_id_of(command: str, scenario_yaml: str) -> str:
    """A stable id: a hash of the command and the resolved scenario."""
    digest = hashlib.sha256(f"{command}\n{scenario_yaml}".encode()).hexdigest()
    return digest[:12]


def load_sweep(path: Path, *, max_cases: int = DEFAULT_MAX_CASES, progress=None):
    """Reads and expands a sweep file into resolved cases.

    The case count is known before anything is expanded: a sweep of more
    than ``max_cases`` cases, or a file that expands into more than
    ``config_yaml.MAX_NODES`` values (YAML aliases), is refused at once.

    Args:
        progress: called as progress(count) once the case count is known.

    Raises:
        ValueError: one line naming the file and the problem.
    """
    path = Path(path)
    try:
        text, node = read_file(path)
        sweep_file, paths = read_sweep_file(node)
        return _expand(
            sweep_file, paths, text, path.resolve().parent, max_cases, progress
        )
    except yaml.YAMLError as error:
        message = yaml_error_message(error)
        raise ValueError(f"sweep file {path}: malformed YAML: {message}") from error
    except ValueError as error:
        raise ValueError(
            f"sweep file {path}: {' '.join(str(error).split())}"
        ) from error


def path_mappings(node, keys, where: str = "") -> dict:
    """The mappings of dotted paths under each of ``keys``, removed from
    ``node`` (at ``where``; for ``load_typed`` of the rest), as plain data
    ({} when absent)."""
    mappings = {}
    for key in keys:
        value = mapping_pop(node, key)
        plain = {} if value is None else yaml.safe_load(to_text(value))
        if plain is None:
            plain = {}
        if not isinstance(plain, dict):
            path = f"{where}.{key}" if where else key
            raise ValueError(f"{path} must map dotted paths to values")
        mappings[key] = {str(path): item for path, item in plain.items()}
    return mappings


def read_sweep_file(node) -> tuple[SweepFile, dict]:
    """The typed SweepFile of a composed sweep file and its path mappings
    (``PATH_KEYS``), checked."""
    check_keys(node, SWEEP_KEYS)
    paths = path_mappings(node, PATH_KEYS)
    sweep_file = load_typed(SweepFile, node)
    if sweep_file.command not in SWEEP_COMMANDS:
        raise ValueError(f"command must be one of {', '.join(SWEEP_COMMANDS)}")
    for name in ("samples", "seed"):
        value = getattr(sweep_file, name)
        if value < 0:
            raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")
    if sweep_file.random and sweep_file.samples == 0:
        raise ValueError("random draws need samples >= 1")
    for grid_path, values in paths["grid"].items():
        if not (isinstance(values, list) and values):
            raise ValueError(f"grid.{grid_path} must be a non-empty list of values")
    return sweep_file, paths


def case_count(sweep_file: SweepFile, grid: dict) -> int:
    """How many cases a sweep file makes: the grid's product times the
    draws per grid point."""
    return math.prod(len(values) for values in grid.values()) * max(
        sweep_file.samples, 1
    )


def _expand(sweep_file, paths, text, folder, max_cases, progress) -> Sweep:
    grid, overrides = paths["grid"], paths["overrides"]
    count = case_count(sweep_file, grid)
    check_case_count(count, max_cases, "the sweep")
    if progress is not None:
        progress(count)
    command = sweep_file.command
    base = load_base(folder / sweep_file.scenario if sweep_file.scenario else None)
    sweep = Sweep(command, text, list(grid), list(sweep_file.random))
    known = {}
    points = itertools.product(*grid.values()) if grid else [()]
    for point_index, point in enumerate(points):
        for sample in range(max(sweep_file.samples, 1)):
            case_seed = derived_seed(sweep_file.seed, point_index, sample)
            values = dict(zip(grid, point, strict=True))
            values |= _draws(sweep_file.random, np.random.default_rng(case_seed))
            where = f"case {len(sweep.cases) + 1} ({_describe(values)})"
            cases = plan(base, command, every=overrides | values, where=where)
            if len(cases) != 1:
                raise ValueError(f"command {command} makes {len(cases)} cases")
            add_case(sweep, cases[0][1], values, case_seed, where, known=known)
    return sweep


def _draws(random: dict, rng: np.random.Generator) -> dict:
    """One draw of each random path (path -> RandomDraw)."""
    return {
        path: draw(distribution, rng, path) for path, distribution in random.items()
    }


def add_case(
    sweep: Sweep, scenario, values: dict, seed: int, where: str, *,
    known: dict | None = None,
) -> None:  # fmt: skip
    """Appends a resolved ``scenario`` to the sweep as a SweepCase.

    Args:
        known: case id -> case number of the cases added so far (kept up to
            date here; None: looked up in ``sweep.cases``).

    Raises:
        ValueError: naming ``where`` when the scenario repeats an earlier
            case.
    """
    scenario_yaml = scenario_to_yaml(scenario)
    case_id = case_id_of(sweep.command, scenario_yaml)
    if known is None:
        known = {case.case_id: n for n, case in enumerate(sweep.cases, start=1)}
    if case_id in known:
        raise ValueError(f"{where} is the same scenario as case {known[case_id]}")
    sweep.cases.append(SweepCase(case_id, seed, values, scenario_yaml))
    known[case_id] = len(sweep.cases)


def _describe(values: dict) -> str:
    return ", ".join(f"{key} = {json.dumps(value)}" for key, value in values.items())


# The task: plain data in, plain JSON out.


def run_case_task(
    scenario_yaml: str, case_id: str, log_path: str | None = None, measure=None,
    stop=NEVER,
) -> dict:  # fmt: skip
    """Builds and simulates one resolved case from its scenario text;
    returns JSON (with ``measure``, see ``Sweep``, its metrics in the
    summary).

    Runs in a Dask worker or in-process (``stop``: asked every 0.1 s of
    simulated time there). Never raises for a case that fails: the error is
    returned as ``error`` (its type and message) with the traceback's last
    line, so the sweep goes on.
    """
    start = time.perf_counter()
    try:
        scenario = case_from_yaml(scenario_yaml)
        stack, result = simulate_case(scenario, name=case_id, stop=stop)
        if measure is not None:
            result.summary["metrics"] = measure(stack, result)
        if log_path is not None:
            save_log_npz(Path(log_path), result.log, stack.signal_columns())
        return {
            "case_id": case_id,
            "error": "",
            "summary": result.summary,
            "wall_seconds": time.perf_counter() - start,
        }
    except Exception as error:  # noqa: BLE001 - recorded, the sweep goes on
        where = traceback.extract_tb(error.__traceback__)[-1]
        return {
            "case_id": case_id,
            "error": f"{type(error).__name__}: {' '.join(str(error).split())}"
            f" ({Path(where.filename).name}:{where.lineno})",
            "summary": None,
            "wall_seconds": time.perf_counter() - start,
        }


# Running a sweep.


def case_record(case: SweepCase, outcome: dict, attempts: int = 1) -> dict:
    """What cases/<id>.json holds (``attempts``: 2 after a worker died
    running the case and it was run again)."""
    return {
        "case_id": case.case_id,
        "seed": case.seed,
        "values": case.values,
        "attempts": attempts,
        "error": outcome["error"],
        "passed": bool(outcome["summary"] and outcome["summary"]["passed"]),
        "wall_seconds": outcome["wall_seconds"],
        "summary": outcome["summary"],
    }


def _failed_outcome(case, error) -> dict:
    return {
        "case_id": case.case_id,
        "error": f"{type(error).__name__}: {error}",
        "summary": None,
        "wall_seconds": math.nan,
    }


def _dask_results(cases, tasks, *, workers, scheduler, security, stop):
    """Yields (case, outcome, attempts) as the cases' tasks finish."""
    by_key = {f"case-{case.case_id}": case for case in cases}
    keyed = dict(zip(by_key, tasks, strict=True))
    finished = dask_map(
        run_case_task, keyed, workers=workers, scheduler=scheduler,
        security=security, stop=stop,
    )  # fmt: skip
    with contextlib.closing(finished):  # the cluster ends with this generator
        for key, result, attempts in finished:
            case = by_key[key]
            if isinstance(result, Exception):
                result = _failed_outcome(case, result)
            yield case, result, attempts


def _serial_results(todo, tasks, stop):
    """(case, outcome, attempts) of each case, run here one after another."""
    for case, task in zip(todo, tasks, strict=True):
        yield case, run_case_task(*task, stop=stop), 1


def run_sweep(
    sweep: Sweep, out_dir: Path, *, workers: int | None = None,
    scheduler: str | None = None, security=None, resume: bool = False,
    save_logs: bool = False, finish=None, stop=NEVER,
) -> dict:  # fmt: skip
    """Runs the sweep's cases into out_dir; returns the sweep summary.

    ``finish(sweep, out_dir, interrupted)`` writes the tables and plots from
    cases/ and returns the summary (default: ``finish_sweep``).

    With ``resume``, cases that already have ``cases/<id>.json`` are kept and
    not run again. A stop request (``stop``: Ctrl-C or SIGTERM) stops
    scheduling, keeps every finished case and returns with ``interrupted:
    true``. ``security``: a ``distributed.Security`` for ``scheduler``
    (None: Dask's configuration).
    """
    from tqdm import tqdm

    cases_dir = out_dir / "cases"
    todo = _cases_to_run(sweep, cases_dir, resume=resume)
    tasks = [
        (
            case.scenario_yaml,
            case.case_id,
            str(cases_dir / f"{case.case_id}.npz") if save_logs else None,
            sweep.measure,
        )
        for case in todo
    ]
    workers = workers or default_workers()
    interrupted, failed = None, 0
    bar = tqdm(
        total=len(todo), file=sys.stderr, unit="case", desc="sweep", disable=quiet()
    )
    try:
        if workers == 1 and scheduler is None:
            results = _serial_results(todo, tasks, stop)
        else:
            results = _dask_results(
                todo, tasks, workers=workers, scheduler=scheduler,
                security=security, stop=stop,
            )  # fmt: skip
        # Closed on any error (a full disk): the cluster ends then, not at exit.
        with contextlib.closing(results):
            for case, outcome, attempts in results:
                record = case_record(case, outcome, attempts)
                write_json(cases_dir / f"{case.case_id}.json", record)
                failed += not record["passed"]
                bar.set_postfix(checks_failed=failed)
                bar.update()
                stop.check()
    except Interrupted as interruption:
        interrupted = interruption.signal
    finally:
        bar.close()
    if finish is None:
        return finish_sweep(sweep, out_dir, interrupted=interrupted)
    return finish(sweep, out_dir, interrupted)


def _cases_to_run(sweep: Sweep, cases_dir: Path, *, resume: bool) -> list:
    """The cases without a result (with ``resume``), or all of them after
    removing the results of an earlier run; either way without the
    temporary files a killed run left."""
    cases_dir.mkdir(parents=True, exist_ok=True)
    for partial in cases_dir.glob(".*.partial"):
        partial.unlink(missing_ok=True)
    if resume:
        return [
            case
            for case in sweep.cases
            if not (cases_dir / f"{case.case_id}.json").exists()
        ]
    for case in sweep.cases:
        for suffix in (".json", ".npz"):
            (cases_dir / f"{case.case_id}{suffix}").unlink(missing_ok=True)
    return list(sweep.cases)


def finished_records(sweep: Sweep, out_dir: Path) -> list[dict]:
    """The records in ``out_dir/cases`` of the sweep's finished cases."""
    records = []
    for case in sweep.cases:
        path = out_dir / "cases" / f"{case.case_id}.json"
        if path.exists():
            records.append(json.loads(path.read_text()))
    return records


def finish_sweep(
    sweep: Sweep, out_dir: Path, *, interrupted: str | None, plots: bool = True
) -> dict:
    """Writes results.parquet/.csv, plots (with ``plots``) and sweep.json
    from cases/."""
    records = finished_records(sweep, out_dir)
    rows = result_rows(sweep, records)
    write_tables(rows, out_dir)
    if records and plots:
        from coopdrake.experiments.sweep_plots import plot_sweep

        plot_sweep(sweep, records, out_dir / "plots")
    failed = [record for record in records if not record["passed"]]
    summary = {
        "command": sweep.command,
        "versions": versions(),
        "sweep": sweep.text,
        "cases": len(sweep.cases),
        "finished": len(records),
        "failed": len(failed),
        "errors": sum(bool(record["error"]) for record in records),
        "retried": sum(record.get("attempts", 1) > 1 for record in records),
        "interrupted": interrupted is not None,
        "signal": interrupted,
        "passed": not interrupted and len(records) == len(sweep.cases) and not failed,
    }
    write_json(out_dir / "sweep.json", summary)
    return summary


def finish_without_plots(sweep: Sweep, out_dir: Path, interrupted: str | None):
    """``finish_sweep`` for --no-plots."""
    return finish_sweep(sweep, out_dir, interrupted=interrupted, plots=False)


def result_rows(sweep: Sweep, records: list[dict]) -> list[dict]:
    """One row per finished case: id, swept values, check values, outcome."""
    check_names = sorted(
        {
            name
            for record in records
            if record["summary"]
            for name in record["summary"]["checks"]
        }
    )
    rows = []
    for record in records:
        row = {"case_id": record["case_id"]}
        for path in sweep.grid_paths + sweep.random_paths:
            row[path] = record["values"].get(path)
        checks = record["summary"]["checks"] if record["summary"] else {}
        for name in check_names:
            value = checks.get(name, {}).get("value")
            row[f"check.{name}"] = float(value) if value is not None else None
        row["passed"] = record["passed"]
        row["wall_seconds"] = record["wall_seconds"]
        row["error"] = record["error"]
        rows.append(row)
    return rows


def exit_code(summary: dict) -> int:
    """0 every case passed, 1 some failed or raised, 130/143 interrupted."""
    if summary["interrupted"]:
        return INTERRUPTED_EXIT_CODES[summary["signal"]]
    return EXIT_PASSED if summary["passed"] else EXIT_FAILED


# The command.


def add_sweep_arguments(commands, *, formatter_class):
    """The ``sweep`` subcommand; returns its parser."""
    sweep = commands.add_parser(
        "sweep",
        help="many cases of one command, in parallel (Dask), resumable",
        description="Runs the cases of a sweep file (see experiments/sweep.py) on"
        " a local Dask cluster, an existing one, or in this process.",
        formatter_class=formatter_class,
    )
    sweep.add_argument("file", type=Path, metavar="SWEEP.yaml", help="sweep file")
    add_flags(sweep, *ENGINE_FLAGS, out=DEFAULT_OUT / "sweep")
    sweep.add_argument(
        "--save-logs", action="store_true", help="also write cases/<id>.npz"
    )
    return sweep


def report_sweep(summary: dict, out: Path) -> int:
    """Prints the sweep's counts (and failures on stderr); its exit code."""
    print(  # the result: printed even with --quiet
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
    if summary["retried"]:
        print(
            f"coopdrake: {summary['retried']} cases ran again after their worker died",
            file=sys.stderr,
        )
    report_interruption(summary)
    return exit_code(summary)


def _announce(count: int) -> None:
    note(f"planning {count:,} cases")


def run_sweep_command(arguments, stop=NEVER) -> int:
    """The sweep command: load, run, report; the exit code."""
    security = check_engine_arguments(arguments)
    sweep = load_sweep(
        arguments.file, max_cases=arguments.max_cases, progress=_announce
    )
    check_writable(arguments.out)
    with output_lock(arguments.out, "sweep"):
        summary = run_sweep(
            sweep,
            arguments.out,
            workers=arguments.workers,
            scheduler=arguments.scheduler,
            security=security,
            resume=arguments.resume,
            save_logs=arguments.save_logs,
            finish=finish_without_plots if arguments.no_plots else None,
            stop=stop,
        )
    return report_sweep(summary, arguments.out)
