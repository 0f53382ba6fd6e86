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

Dotted paths go through Scenario's fields and list indices
(``arms.1.X_WA.translation``); an optional block that is absent (``carry``,
``dynamic_allocation``) starts from its defaults. Every case is loaded back
through ``load_scenario`` and resolved, so a value of the wrong type, a bad
path or an invalid value makes the sweep file bad (exit 2) before anything
runs.

Engine: Dask distributed. Each task gets plain data (the resolved scenario
as YAML text) and returns plain JSON (``run_case_task``); it builds its own
diagram in the worker, so no Drake object crosses a process boundary. By
default a LocalCluster of processes forked from a server that imports this
module once (``_local_cluster``), one per core with one thread each;
``scheduler`` sends the same tasks to an existing cluster (``dask scheduler``
and ``dask worker ADDRESS``); ``workers=1`` runs in this process.

Files in the output folder: ``cases/<id>.json`` (written atomically as each
case finishes; with ``save_logs`` also ``cases/<id>.npz``, which on a cluster
needs a folder every worker can write), ``results.parquet`` and
``results.csv`` (one row per case), ``sweep.json`` (what ran, versions,
counts) and ``plots/``.
"""

import csv
import hashlib
import io
import itertools
import json
import logging
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from coopdrake.diagrams.config_yaml import read_file
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import (
    Scenario,
    load_scenario,
    scenario_to_yaml,
    with_overrides,
    yaml_error_message,
)
from coopdrake.experiments.checks import check_sampling
from coopdrake.experiments.commands import EXPERIMENTS
from coopdrake.experiments.outputs import (
    INTERRUPTED_EXIT_CODES,
    atomic_write,
    check_writable,
    output_lock,
    raise_pending_signal,
    report_interruption,
    save_log_npz,
    signal_name,
    versions,
    write_json,
    write_text,
)
from coopdrake.experiments.runner import (
    DEFAULT_OUT,
    EXIT_FAILED,
    EXIT_PASSED,
    simulate_case,
)

#: Commands a sweep can run: those that make one case from a scenario.
SWEEP_COMMANDS = ("hold", "carry", "carry-beam", "capacity-drop")
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}
SWEEP_KEYS = {"command", "scenario", "overrides", "grid", "samples", "seed", "random"}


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


def draw(distribution: dict, rng: np.random.Generator, path: str):
    """One draw of ``{distribution: uniform|normal, ...}`` (scalars or lists)."""
    kind = distribution.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise ValueError(
            f"random.{path}: distribution must be one of"
            f" {', '.join(DISTRIBUTIONS)}, got {kind!r}"
        )
    names = DISTRIBUTIONS[kind]
    extra = set(distribution) - {"distribution", *names}
    if extra or any(name not in distribution for name in names):
        raise ValueError(
            f"random.{path}: a {kind} distribution takes exactly {' and '.join(names)}"
        )
    try:
        first, second = (np.asarray(distribution[n], dtype=float) for n in names)
        np.broadcast(first, second)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"random.{path}: {' and '.join(names)} must be numbers"
        ) from error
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


#: A sweep larger than this many cases is refused unless --max-cases says more.
DEFAULT_MAX_CASES = 10_000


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
        text, _ = read_file(path)
        data = yaml.safe_load(text)
        return _expand(
            _checked_sweep(data), text, path.resolve().parent, max_cases, progress
        )
    except yaml.YAMLError as error:
        message = yaml_error_message(error)
        raise ValueError(f"sweep file {path}: malformed YAML: {message}") from error
    except ValueError as error:
        raise ValueError(
            f"sweep file {path}: {' '.join(str(error).split())}"
        ) from error


def _checked_sweep(data) -> dict:
    """The sweep file's keys, checked, with their defaults."""
    if not isinstance(data, dict):
        raise ValueError("must be a mapping of command, scenario, grid, ...")
    unknown = set(data) - SWEEP_KEYS
    if unknown:
        raise ValueError(
            f"unknown keys {sorted(unknown)} (known: {sorted(SWEEP_KEYS)})"
        )
    if data.get("command") not in SWEEP_COMMANDS:
        raise ValueError(
            f"command must be one of {', '.join(SWEEP_COMMANDS)}, got"
            f" {data.get('command')!r}"
        )
    checked = {"samples": 0, "seed": 0, **data}
    for name in ("overrides", "grid", "random"):
        checked[name] = data.get(name) or {}
        if not isinstance(checked[name], dict):
            raise ValueError(f"{name} must map dotted paths to values")
    for name in ("samples", "seed"):
        value = checked[name]
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            raise ValueError(f"{name} must be a whole number >= 0, got {value!r}")
    if checked["random"] and checked["samples"] == 0:
        raise ValueError("random draws need samples >= 1")
    for grid_path, values in checked["grid"].items():
        if not (isinstance(values, list) and values):
            raise ValueError(f"grid.{grid_path} must be a non-empty list of values")
    return checked


def case_count(data: dict) -> int:
    """How many cases a checked sweep file makes: the grid's product times
    the draws per grid point."""
    return math.prod(len(values) for values in data["grid"].values()) * max(
        data["samples"], 1
    )


def _expand(data: dict, text: str, folder: Path, max_cases: int, progress) -> Sweep:
    count = case_count(data)
    if count > max_cases:
        raise ValueError(
            f"the sweep has {count:,} cases, more than --max-cases {max_cases:,}"
        )
    if progress is not None:
        progress(count)
    command, grid, random = data["command"], data["grid"], data["random"]
    base = Scenario()
    if "scenario" in data:
        base = load_scenario(folder / str(data["scenario"]))
    (_, base), *more = EXPERIMENTS[command].cases(base, None)
    if more:
        raise ValueError(f"command {command} makes {len(more) + 1} cases")
    base = with_values(base, data["overrides"], "overrides")
    sweep = Sweep(command, text, list(grid), list(random))
    known = {}
    points = itertools.product(*grid.values()) if grid else [()]
    for point_index, point in enumerate(points):
        for sample in range(max(data["samples"], 1)):
            case_seed = derived_seed(data["seed"], point_index, sample)
            values = dict(zip(grid, point, strict=True))
            values |= _draws(random, np.random.default_rng(case_seed))
            where = f"case {len(sweep.cases) + 1} ({_describe(values)})"
            scenario = with_values(base, values, where)
            add_case(sweep, scenario, values, case_seed, where, known=known)
    return sweep


def _draws(random: dict, rng: np.random.Generator) -> dict:
    """One draw of each random path (path -> distribution)."""
    values = {}
    for random_path, distribution in random.items():
        if not isinstance(distribution, dict):
            raise ValueError(f"random.{random_path} must be a mapping")
        values[random_path] = draw(distribution, rng, random_path)
    return values


def add_case(
    sweep: Sweep, scenario: Scenario, values: dict, seed: int, where: str, *,
    known: dict | None = None,
) -> None:  # fmt: skip
    """Resolves ``scenario`` and appends it to the sweep as a SweepCase.

    Args:
        known: case id -> case number of the cases added so far (kept up to
            date here; None: looked up in ``sweep.cases``).

    Raises:
        ValueError: naming ``where`` when the scenario does not resolve or
            repeats an earlier case.
    """
    try:
        scenario = resolve_scenario(scenario)
        check_sampling(scenario)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from error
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


def with_values(base: Scenario, values: dict, where: str) -> Scenario:
    """The base scenario with ``values`` (dotted path -> value) layered on
    it (``with_overrides``), type-checked and validated."""
    try:
        return with_overrides(base, values)
    except (RuntimeError, TypeError, ValueError) as error:
        message = " ".join(str(error).split())
        raise ValueError(f"{where}: {_describe(values)}: {message}") from error


# The task: plain data in, plain JSON out.


def run_case_task(
    scenario_yaml: str, case_id: str, log_path: str | None = None, measure=None
) -> dict:
    """Builds and simulates one case from its scenario text; returns JSON
    (with ``measure``, see ``Sweep``, its metrics in the summary).

    Runs in a Dask worker or in-process. Never raises for a case that fails:
    the error is returned as ``error`` (its type and message) with the
    traceback's last line, so the sweep goes on.
    """
    start = time.perf_counter()
    try:
        scenario = load_scenario(data=scenario_yaml)
        stack, result = simulate_case(scenario, name=case_id)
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


#: Dask settings of every sweep: a worker that dies takes its task along
#: once, the second death fails the task (recorded), instead of Dask's
#: default of three; no HTTP routes (Dask always opens an HTTP listener: it
#: answers 404 to everything, /health and /metrics included).
DASK_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.scheduler.http.routes": [],
    "distributed.worker.http.routes": [],
    "distributed.worker.multiprocessing-method": "forkserver",
}


def _local_cluster(workers: int):
    """Worker processes forked from a server that has this module (and so
    drake) imported (DASK_CONFIG's multiprocessing method), one thread each,
    every listener on 127.0.0.1 (a random port; nothing on Dask's 8787).

    Spawned workers would each import drake and scipy first (about 1.5 s of
    CPU each); the fork server imports them once per process that starts
    clusters, and a worker that died is forked again at once.
    """
    import multiprocessing

    from dask.distributed import LocalCluster
    from distributed.utils import get_mp_context

    get_mp_context()  # sets Dask's own preload list once, which this replaces
    multiprocessing.get_context("forkserver").set_forkserver_preload(
        ["distributed", __name__]
    )
    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )


def _task_attempts(dask_scheduler, key: str) -> int:
    """Runs on the scheduler: 1 + how often a worker died running ``key``."""
    task = dask_scheduler.tasks.get(key)
    return 1 + (task.suspicious if task is not None else 0)


def _failed_outcome(case, error) -> dict:
    return {
        "case_id": case.case_id,
        "error": f"{type(error).__name__}: {error}",
        "summary": None,
        "wall_seconds": math.nan,
    }


def dask_map(function, tasks: dict, *, workers: int, scheduler: str | None, security):
    """Runs function(*arguments) for each key -> arguments of ``tasks`` on a
    local cluster of ``workers`` processes (or the ``scheduler``'s cluster);
    yields (key, result, attempts) as they finish (an exception raised in
    the task, e.g. KilledWorker, as the result); cancels them on exit."""
    import dask
    from dask.distributed import Client, as_completed

    with dask.config.set(DASK_CONFIG):
        cluster = _local_cluster(workers) if scheduler is None else None
        client = Client(
            cluster if cluster is not None else scheduler, security=security
        )
    try:
        futures = {
            client.submit(function, *arguments, key=key, pure=False): key
            for key, arguments in tasks.items()
        }
        try:
            for future in as_completed(futures):
                attempts = client.run_on_scheduler(_task_attempts, key=future.key)
                try:
                    result = future.result()
                except Exception as error:  # noqa: BLE001 - e.g. KilledWorker
                    result = error
                yield futures[future], result, attempts
        finally:
            client.cancel(list(futures))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _dask_results(cases, tasks, *, workers: int, scheduler: str | None, security):
    """Yields (case, outcome, attempts) as the cases' tasks finish."""
    by_key = {f"case-{case.case_id}": case for case in cases}
    keyed = dict(zip(by_key, tasks, strict=True))
    for key, result, attempts in dask_map(
        run_case_task, keyed, workers=workers, scheduler=scheduler, security=security
    ):
        case = by_key[key]
        if isinstance(result, Exception):
            result = _failed_outcome(case, result)
        yield case, result, attempts


def _serial_results(todo, tasks):
    """(case, outcome, attempts) of each case, run here one after another."""
    for case, task in zip(todo, tasks, strict=True):
        yield case, run_case_task(*task), 1


def run_sweep(
    sweep: Sweep,
    out_dir: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    security=None,
    resume: bool = False,
    save_logs: bool = False,
    finish=None,
) -> dict:
    """Runs the sweep's cases into out_dir; returns the sweep summary.

    ``finish(sweep, out_dir, interrupted)`` writes the tables and plots from
    cases/ and returns the summary (default: ``finish_sweep``).

    With ``resume``, cases that already have ``cases/<id>.json`` are kept and
    not run again. Ctrl-C (or SIGTERM) stops scheduling, keeps every
    finished case and returns with ``interrupted: true``. ``security``: a
    ``distributed.Security`` for ``scheduler`` (None: Dask's configuration).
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
    workers = workers or _default_workers()
    interrupted, failed = None, 0
    bar = tqdm(total=len(todo), file=sys.stderr, unit="case", desc="sweep")
    try:
        if workers == 1 and scheduler is None:
            results = _serial_results(todo, tasks)
        else:
            results = _dask_results(
                todo, tasks, workers=workers, scheduler=scheduler, security=security
            )
        for case, outcome, attempts in results:
            record = case_record(case, outcome, attempts)
            write_json(cases_dir / f"{case.case_id}.json", record)
            failed += not record["passed"]
            bar.set_postfix(checks_failed=failed)
            bar.update()
            raise_pending_signal()
    except KeyboardInterrupt as interruption:
        interrupted = signal_name(interruption)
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


def _default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)))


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


def write_tables(rows: list[dict], out_dir: Path, *, name: str = "results") -> None:
    """<name>.parquet and <name>.csv (lists as JSON text in the CSV)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = list(rows[0]) if rows else ["case_id", "passed", "wall_seconds", "error"]
    try:
        table = (
            pa.Table.from_pylist(rows) if rows else pa.table({c: [] for c in columns})
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # values of mixed types
        table = pa.Table.from_pylist(
            [
                {k: json.dumps(v) if isinstance(v, list) else v for k, v in r.items()}
                for r in rows
            ]
        )
    atomic_write(out_dir / f"{name}.parquet", lambda path: pq.write_table(table, path))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns)
    writer.writeheader()
    for row in rows:
        writer.writerow(
            {
                k: json.dumps(v) if isinstance(v, list | dict) else v
                for k, v in row.items()
            }
        )
    write_text(out_dir / f"{name}.csv", text.getvalue())


def exit_code(summary: dict) -> int:
    """0 every case passed, 1 some failed or raised, 130/143 interrupted."""
    if summary["interrupted"]:
        return INTERRUPTED_EXIT_CODES[summary["signal"]]
    return EXIT_PASSED if summary["passed"] else EXIT_FAILED


# The commands that run on the sweep engine.


def add_engine_arguments(command, out: Path) -> None:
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
    command.add_argument(
        "--no-plots", action="store_true", help="write no plots (.png)"
    )
    for flag, what in (
        ("--tls-ca-file", "the certificate authority that signed the scheduler's"),
        ("--tls-cert", "this client's certificate"),
        ("--tls-key", "this client's private key"),
    ):
        command.add_argument(
            flag,
            type=Path,
            metavar="FILE",
            help=f"with --scheduler tls://...: {what} (default: Dask's"
            " configuration, distributed.comm.tls)",
        )


def dask_security(arguments):
    """A ``distributed.Security`` from the --tls-* options, or None (Dask's
    own configuration then applies)."""
    files = (arguments.tls_ca_file, arguments.tls_cert, arguments.tls_key)
    if not any(files):
        return None
    if not (arguments.scheduler or "").startswith("tls://"):
        raise ValueError(
            "--tls-ca-file, --tls-cert and --tls-key need --scheduler tls://"
        )
    if not all(files):
        raise ValueError("--tls-ca-file, --tls-cert and --tls-key go together")
    for path in files:
        if not path.is_file():
            raise ValueError(f"TLS file {path}: no such file")
    from distributed import Security

    return Security(
        tls_ca_file=str(arguments.tls_ca_file),
        tls_client_cert=str(arguments.tls_cert),
        tls_client_key=str(arguments.tls_key),
        require_encryption=True,
    )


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
    add_engine_arguments(sweep, DEFAULT_OUT / "sweep")
    sweep.add_argument(
        "--save-logs", action="store_true", help="also write cases/<id>.npz"
    )
    sweep.add_argument(
        "--max-cases",
        type=int,
        default=DEFAULT_MAX_CASES,
        metavar="N",
        help="refuse a sweep of more cases",
    )
    return sweep


def check_engine_arguments(arguments):
    """Checks --workers and --scheduler; returns the Dask security to use."""
    if arguments.workers is not None and arguments.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {arguments.workers}")
    if arguments.workers is not None and arguments.scheduler is not None:
        raise ValueError("--workers and --scheduler exclude each other")
    return dask_security(arguments)


def report_sweep(summary: dict, out: Path) -> int:
    """Prints the sweep's counts (and failures on stderr); its exit code."""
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
    if summary["retried"]:
        print(
            f"coopdrake: {summary['retried']} cases ran again after their worker died",
            file=sys.stderr,
        )
    report_interruption(summary)
    return exit_code(summary)


def _announce(count: int) -> None:
    print(f"planning {count:,} cases", flush=True)


def run_sweep_command(arguments) -> int:
    """The sweep command: load, run, report; the exit code."""
    security = check_engine_arguments(arguments)
    if arguments.max_cases < 1:
        raise ValueError(f"--max-cases must be >= 1, got {arguments.max_cases}")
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
        )
    return report_sweep(summary, arguments.out)
