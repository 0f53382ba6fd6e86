"""Sweeps: expansion, bad sweep files, parallel = serial to the bit, a
cluster started by the test, failures recorded, Ctrl-C and --resume."""

import json
import socket
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from coopdrake.diagrams.scenario import (
    DynamicNullSpace,
    Scenario,
    scenario_to_yaml,
    with_overrides,
)
from coopdrake.experiments.settings import CaseScenario, load_case_scenario
from coopdrake.experiments.sweep import (
    SweepCase,
    case_id_of,
    case_record,
    load_sweep,
)
from coopdrake.experiments.tables import write_tables
from tests.commands import (
    COOPDRAKE,
    Completed,
    coopdrake,
    interrupt_after_first_case,
    lose_a_ctrl_c,
    start_dask_worker,
)

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
SMALL = """command: hold
overrides: {duration: 0.3, log_period: 0.02}
grid:
  beta: [[0.5, 0.5], [0.7, 0.3]]
  lam: [[], [1.0, 0.0]]
"""


def write(tmp_path, text: str, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def sweep(*arguments) -> Completed:
    return coopdrake("sweep", *arguments)


def comparable_cases(out: Path) -> dict:
    """Each case's record without its timings."""
    cases = {}
    for path in sorted((out / "cases").glob("*.json")):
        record = json.loads(path.read_text())
        record.pop("wall_seconds")
        if record["summary"]:
            record["summary"].pop("wall_seconds")
            record["summary"].pop("real_time_factor")
        cases[path.stem] = record
    return cases


def test_the_grid_times_the_draws_with_stable_ids_and_seeds(tmp_path):
    text = SMALL + (
        "samples: 2\nseed: 7\nrandom:\n"
        "  impedance.nullspace_stiffness:"
        " {distribution: uniform, low: 5.0, high: 20.0}\n"
        "  X_WO.translation: {distribution: normal, mean: [0.45, 0.0, 0.4],"
        " std: [0.0, 0.01, 0.0]}\n"
    )
    first = load_sweep(write(tmp_path, text))
    again = load_sweep(write(tmp_path, text, "copy.yaml"))
    assert len(first.cases) == 8
    assert [c.case_id for c in first.cases] == [c.case_id for c in again.cases]
    assert len({c.case_id for c in first.cases}) == 8
    assert len({c.seed for c in first.cases}) == 8
    for case in first.cases:
        scenario = load_case_scenario(data=case.scenario_yaml)
        assert scenario.duration == 0.3
        assert scenario.allocation.beta == case.values["beta"]
        stiffness = case.values["impedance.nullspace_stiffness"]
        assert 5.0 <= stiffness <= 20.0
        assert scenario.impedance.nullspace_stiffness == stiffness
        assert list(scenario.X_WO.translation) == case.values["X_WO.translation"]
        assert case.values["X_WO.translation"][0] == 0.45
    other = load_sweep(write(tmp_path, text.replace("seed: 7", "seed: 8"), "o.yaml"))
    assert other.cases[0].values != first.cases[0].values


def test_paths_reach_list_entries_and_absent_blocks():
    scenario = with_overrides(
        CaseScenario(),
        {
            "arms.1.q_nominal": [0.0] * 7,
            "carry.duration": 1.0,
            "checks.position_error_m": 0.01,
        },
    )
    assert scenario.arms[1].q_nominal == [0.0] * 7
    assert scenario.arms[0].q_nominal == Scenario().arms[0].q_nominal
    assert scenario.arms[1].name == "arm2"
    assert scenario.carry.duration == 1.0 and scenario.carry.start == 0.5
    assert scenario.checks.position_error_m == 0.01


@pytest.mark.parametrize(
    "text, message",
    [
        ("command: dance\n", "command must be one of hold, carry"),
        (
            "command: hold\nspeed: 3\n",
            "speed: unknown key (the keys of the file are command, scenario,"
            " samples, seed, random, overrides, grid)",
        ),
        (
            "command: hold\nsamples: true\n",
            "samples must be a whole number, got true or false",
        ),
        ("command: hold\ngrid: {bet: [[0.5, 0.5]]}\n", "bet: unknown key"),
        ("command: hold\ngrid: {arms.7.name: [a]}\n", "arms.7.name: no list entry 7"),
        ("command: hold\ngrid: {beta: [0.5]}\n", "beta = 0.5"),
        ("command: hold\ngrid: {duration: [fast]}\n", 'duration = "fast"'),
        ("command: hold\ngrid: {beta: [[0.7, 0.5]]}\n", "beta must sum to 1, got 1.2"),
        ("command: hold\ngrid: {duration: []}\n", "grid.duration must be a non-empty"),
        ("command: hold\nsamples: -1\n", "samples must be a whole number >= 0"),
        (
            "command: hold\nrandom:"
            " {duration: {distribution: normal, mean: 1.0, std: 0.1}}\n",
            "random draws need samples >= 1",
        ),
        ("[1, 2]\n", "must be a mapping of keys to values"),
        ("command: hold\ngrid: [1]\n", "grid must map dotted paths to values"),
        ("command: hold\nscenario: nowhere.yaml\n", "no such file"),
        (
            "command: hold\nsamples: 2\nrandom: {duration: 1}\n",
            "random.duration must be a mapping of keys to values, got a number",
        ),
        ("command: hold\nrandom: 3\n", "random must map names to entries"),
        (
            "command: hold\nsamples: 2\nrandom:"
            " {duration: {distribution: uniform, low: .nan, high: 2}}\n",
            "low and high must be finite",
        ),
        (
            "command: hold\nsamples: 2\nrandom: {duration: {distribution: beta}}\n",
            "distribution must be one of uniform, normal",
        ),
        (
            "command: hold\nsamples: 2\nrandom:"
            " {duration: {distribution: uniform, low: 1, high: 2, mean: 1}}\n",
            "a uniform distribution takes exactly low and high",
        ),
        (
            "command: hold\nsamples: 2\nrandom:"
            " {duration: {distribution: uniform, low: a, high: 2}}\n",
            "random.duration.low must be numbers, got text",
        ),
        (
            "command: hold\nsamples: 2\nrandom:"
            " {duration: {distribution: uniform, low: 3, high: 2}}\n",
            "high must be >= low",
        ),
        (
            "command: hold\nsamples: 2\nrandom:"
            " {duration: {distribution: normal, mean: 1, std: -1}}\n",
            "std must be >= 0",
        ),
        (
            "command: hold\ngrid: {beta: [[0.5, 0.5], [0.5, 0.5]]}\n",
            "is the same scenario as case 1",
        ),
        (
            "command: hold\nsamples: 1\nrandom: {duration: {distribution: beta}}\n",
            "distribution must be one of uniform, normal",
        ),
        (
            "command: hold\nsamples: 1\n"
            "random: {duration: {distribution: uniform, low: 2}}\n",
            "takes exactly low and high",
        ),
        (
            "command: hold\ngrid: {duration: [1.0, 1.0]}\n",
            "is the same scenario as case 1",
        ),
        ("command: hold\nscenario: nowhere.yaml\n", "nowhere.yaml: no such file"),
        ("command: [hold\n", "malformed YAML"),
    ],
)
def test_bad_sweep_files_are_named_in_one_line_and_exit_2(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as raised:
        load_sweep(path)
    assert message in str(raised.value) and "sweep.yaml" in str(raised.value)
    assert "\n" not in str(raised.value)


def test_a_bad_sweep_file_exits_2_before_anything_runs(tmp_path):
    result = sweep(
        write(tmp_path, "command: hold\ngrid: {bet: [1]}\n"), "--out", tmp_path
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "unknown key" in result.stderr
    assert not (tmp_path / "cases").exists()


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("serial")
    path = write(folder, SMALL)
    result = sweep(path, "--workers", 1, "--out", folder / "out", "--save-logs")
    assert result.returncode == 0, result.stderr
    return path, folder / "out"


def test_serial_run_writes_cases_tables_and_plots(serial_run):
    _, out = serial_run
    cases = comparable_cases(out)
    assert len(cases) == 4 and all(record["passed"] for record in cases.values())
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert len(table) == 4
    row = table[0]
    assert {"case_id", "beta", "lam", "passed", "wall_seconds", "error"} <= set(row)
    assert "check.object_position_error_m" in row and row["error"] == ""
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("case_id,beta,lam,check.")
    for name in ("grid_beta.png", "grid_lam.png"):
        assert (out / "plots" / name).stat().st_size > 1000
    assert len(list((out / "cases").glob("*.npz"))) == 4
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["passed"] and summary["finished"] == 4 and summary["failed"] == 0


def test_two_local_workers_give_the_same_results_to_the_bit(serial_run, tmp_path):
    path, serial = serial_run
    result = sweep(path, "--workers", 2, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert comparable_cases(tmp_path) == comparable_cases(serial)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_an_external_cluster_gives_the_same_results(serial_run, tmp_path):
    _, serial = serial_run
    # Two of the serial run's four cases, on one worker.
    path = write(tmp_path, SMALL.replace("lam: [[], [1.0, 0.0]]", "lam: [[]]"))
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [
            BIN / "dask",
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
            "--dashboard-address",  # Dask's HTTP listener, even without one
            "127.0.0.1:0",
        ],
        **quiet,
    )
    workers = [start_dask_worker(address)]
    try:
        result = sweep(path, "--scheduler", address, "--out", tmp_path)
    finally:
        for process in (*workers, scheduler):
            process.terminate()
        for process in (*workers, scheduler):
            process.wait(timeout=30)
    assert result.returncode == 0, result.stderr
    external, serial = comparable_cases(tmp_path), comparable_cases(serial)
    assert len(external) == 2
    for key, record in external.items():  # seeds follow the grid position
        assert {**record, "seed": None} == {**serial[key], "seed": None}


def test_a_case_that_cannot_run_is_recorded_and_the_rest_finish(tmp_path):
    # X_WO 1.5 m up: no arm reaches its grasp (found when the case is built).
    text = (
        "command: hold\noverrides: {duration: 0.3}\n"
        "grid:\n  X_WO.translation: [[0.45, 0.0, 0.4], [0.45, 0.0, 1.9]]\n"
    )
    result = sweep(write(tmp_path, text), "--workers", 1, "--out", tmp_path / "out")
    assert result.returncode == 1, result.stderr
    assert "1 of 2 cases failed (1 raised)" in result.stderr
    rows = pq.read_table(tmp_path / "out/results.parquet").to_pylist()
    assert [row["passed"] for row in rows] == [True, False]
    assert rows[0]["error"] == ""
    assert "cannot reach its grasp" in rows[1]["error"]


def test_ctrl_c_keeps_finished_cases_and_resume_runs_only_the_rest(tmp_path):
    text = SMALL.replace("duration: 0.3", "duration: 0.5")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    code, stderr = interrupt_after_first_case(
        "sweep", path, "--workers", 1, "--out", out, out=out
    )
    assert code == 130, stderr
    finished = {p.stem: p.stat().st_mtime_ns for p in (out / "cases").glob("*.json")}
    assert 1 <= len(finished) < 4
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["interrupted"] and summary["finished"] == len(finished)
    assert len(pq.read_table(out / "results.parquet")) == len(finished)

    resumed = sweep(path, "--workers", 1, "--out", out, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{4 - len(finished)}/{4 - len(finished)}" in resumed.stderr
    for stem, mtime in finished.items():
        assert (out / "cases" / f"{stem}.json").stat().st_mtime_ns == mtime
    assert len(pq.read_table(out / "results.parquet")) == 4
    assert json.loads((out / "sweep.json").read_text())["passed"]


def test_a_ctrl_c_lost_during_a_case_stops_the_sweep_after_it(tmp_path, monkeypatch):
    from coopdrake.experiments import sweep as sweep_module

    def run_then_lose_a_ctrl_c(*task, **options):
        outcome = run_case_task(*task, **options)
        lose_a_ctrl_c()
        return outcome

    run_case_task = sweep_module.run_case_task
    monkeypatch.setattr(sweep_module, "run_case_task", run_then_lose_a_ctrl_c)
    out = tmp_path / "out"
    path = write(tmp_path, SMALL)
    code, _, stderr = sweep(path, "--workers", 1, "--no-plots", "--out", out)
    assert code == 130, stderr
    assert len(list((out / "cases").glob("*.json"))) == 1
    assert json.loads((out / "sweep.json").read_text())["finished"] == 1
    assert (out / "results.parquet").exists() and not (out / "plots").exists()


def test_a_case_that_fails_a_check_without_raising_is_recorded_as_failed():
    case = SweepCase("0123456789ab", 7, {"beta": [0.5, 0.5]}, "duration: 1.0\n")
    failing = {"error": "", "summary": {"passed": False}, "wall_seconds": 1.0}
    passing = {"error": "", "summary": {"passed": True}, "wall_seconds": 1.0}
    assert case_record(case, failing)["passed"] is False
    assert case_record(case, passing)["passed"] is True
    assert case_record(case, passing, attempts=2)["attempts"] == 2


def test_a_case_id_names_the_command_and_the_scenario():
    text = scenario_to_yaml(Scenario())
    ids = {case_id_of(command, text) for command in ("hold", "carry", "carry-beam")}
    assert len(ids) == 3
    assert case_id_of("hold", text) == case_id_of("hold", text)
    assert case_id_of("hold", text) != case_id_of("hold", text + "duration: 2.0\n")


def test_a_results_table_of_mixed_types_is_written(tmp_path):
    rows = [
        {"case_id": "a", "beta": [0.5, 0.5], "passed": True, "error": ""},
        {"case_id": "b", "beta": "zero-offset", "passed": False, "error": "x"},
    ]
    write_tables(rows, tmp_path)
    table = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert [row["beta"] for row in table] == ["[0.5, 0.5]", "zero-offset"]
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert lines[1] == 'a,"[0.5, 0.5]",True,'


def test_a_sweep_path_of_beta_or_k_keeps_the_rest_of_the_allocation_block(tmp_path):
    (tmp_path / "dynamic.yaml").write_text(
        "allocation: !DynamicNullSpace {K: 50.0, epsilon: 0.08, beta: [0.6, 0.4]}\n"
    )
    text = (
        "command: hold\nscenario: dynamic.yaml\n"
        "overrides: {duration: 0.3}\n"
        "grid:\n  beta: [[0.7, 0.3]]\n  allocation.K: [20.0, 80.0]\n"
    )
    sweep_cases = load_sweep(write(tmp_path, text)).cases
    allocations = [
        load_case_scenario(data=case.scenario_yaml).allocation for case in sweep_cases
    ]
    assert allocations == [
        DynamicNullSpace(beta=[0.7, 0.3], K=K, epsilon=0.08) for K in (20.0, 80.0)
    ]


def test_workers_leave_each_model_file_s_summary_to_the_planning_process(tmp_path):
    # panda_collision.urdf: Drake's parser ignores its 7 safety_controller
    # tags; the line that says so is printed once, not once per worker too.
    pandas = ROOT / "examples/scenarios/beam_two_pandas.yaml"
    text = (
        f"command: hold\nscenario: {pandas}\n"
        "overrides: {duration: 0.05, log_period: 0.005}\n"
        "grid:\n  allocation.beta: [[0.5, 0.5], [0.6, 0.4]]\n"
    )
    # A process of its own: pytest's log capture would take the line here.
    result = subprocess.run(
        [COOPDRAKE, "sweep", write(tmp_path, text), "--workers", "2", "--no-plots",
         "--out", tmp_path / "out"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    # Nor do Dask's INFO lines show without --verbose (57 of them did).
    assert "INFO" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if "panda_collision" in line]
    assert lines == [
        "WARNING:coopdrake.parsing:panda_collision.urdf: Drake's parser ignored"
        " 7 x safety_controller"
    ]
