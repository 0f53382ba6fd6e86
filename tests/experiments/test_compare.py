"""``coopdrake compare``: the strategies' physics in the ideal rows, paired
error draws, repeatable tables (to the bit, on 1 or 2 workers), bad study
files, and a study that fails only when a case cannot be measured."""

import json
import math
import types
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from coopdrake.experiments import compare
from coopdrake.experiments.checks import limits_config
from coopdrake.experiments.cli import main
from coopdrake.experiments.compare import load_study, problems
from coopdrake.experiments.metrics import METRICS
from coopdrake.experiments.settings import load_case_scenario
from tests.commands import coopdrake, interrupt_after_first_case

ROOT = Path(__file__).resolve().parents[2]

STRATEGIES = """strategies:
  zero_offset: !WeightedInverse {}
  moore_penrose: !MoorePenrose {}
  dynamic: !DynamicNullSpace {}
  qp: !LimitQP {}
  minimum_effort: !MinimumEffort {}
"""
#: The capacity drop, short: the limit falls at 1 s, settles by 1.5 s.
DROP = """scenarios:
  drop: {command: capacity-drop, overrides: {duration: 1.8, log_period: 0.02}}
"""


def write_study(tmp_path, text: str, name: str = "study.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def rows_by_case(out) -> dict:
    table = pq.read_table(out / "comparison.parquet").to_pylist()
    return {(row["strategy"], row["scenario"], row["trial"]): row for row in table}


@pytest.fixture(scope="module")
def drop_study(tmp_path_factory):
    """Every strategy through the capacity drop, ideal and one error draw."""
    folder = tmp_path_factory.mktemp("compare")
    study = write_study(folder, STRATEGIES + DROP + "trials: 1\nseed: 3\n")
    out = folder / "out"
    code = main(["compare", str(study), "--workers", "1", "--out", str(out)])
    return code, out


def test_the_ideal_rows_show_each_strategy_s_physics(drop_study):
    code, out = drop_study
    assert code == 0
    rows = rows_by_case(out)
    ideal = {strategy: rows[(strategy, "drop", 0)] for strategy, _, _ in rows}
    # Limits ignored: the dropped 12 N limit is exceeded by the static share.
    for strategy in ("zero_offset", "moore_penrose"):
        assert ideal[strategy]["limit_ratio_settled"] >= 1.3
        assert ideal[strategy]["time_over_limit_s"] > 0.7  # from 1 s to the end
    assert ideal["dynamic"]["limit_ratio_settled"] <= 1.05
    assert ideal["qp"]["limit_ratio_settled"] <= 1.0 + 1e-6
    assert ideal["qp"]["qp_infeasible_s"] == 0.0
    efforts = {strategy: row["effort_at_rest"] for strategy, row in ideal.items()}
    assert min(efforts, key=efforts.get) == "minimum_effort"
    # The zero-offset weights leave no internal force (eq. (12)); the
    # null-space allocation moves load between the arms through one.
    assert ideal["zero_offset"]["internal_force_N"] < 1e-3
    assert ideal["dynamic"]["internal_force_N"] > 1.0
    assert ideal["zero_offset"]["allocation"] == "WeightedInverse"
    for row in rows.values():
        assert all(math.isfinite(row[name]) for name in METRICS)
        assert row["error"] == ""


def test_the_study_writes_its_table_csv_plots_and_record(drop_study):
    _, out = drop_study
    table = (out / "comparison.md").read_text()
    assert "## drop (capacity-drop)" in table
    assert table.count("| zero_offset |") == 1
    header = (out / "comparison.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["strategy", "scenario", "trial", "allocation", "command"]
    assert set(METRICS) <= set(header)
    assert {p.name for p in (out / "plots").glob("*.png")} == {
        f"{name}.png" for name in METRICS
    }
    record = json.loads((out / "study.json").read_text())
    assert record["cases"] == record["finished"] == 10
    assert record["passed"] and record["problems"] == []
    assert record["strategies"]["qp"] == "!LimitQP"
    assert "drake" in record["versions"]


def test_the_table_counts_passed_trials_and_names_every_failed_check(drop_study):
    code, out = drop_study
    assert code == 0  # a failed check is a finding about a strategy
    table = (out / "comparison.md").read_text()
    rows = rows_by_case(out)
    for strategy in ("zero_offset", "moore_penrose", "dynamic", "qp"):
        passed = sum(bool(rows[(strategy, "drop", t)]["checks_passed"]) for t in (0, 1))
        assert f"| {strategy} | {passed}/2 |" in table, strategy
    # The strategies that ignore limits fail the ideal drop's limit check.
    assert "| zero_offset | 0/2 |" in table
    failed = table.split("## Failed checks")[1]
    lines = failed.splitlines()
    line = next(text for text in lines if "zero_offset on drop, trial 0" in text)
    ratio = rows[("zero_offset", "drop", 0)]["limit_ratio_settled"]
    assert f"allocated_limit_ratio = {ratio:.4g} (limit 1)" in line
    named = [text for text in lines if text.startswith("- ")]
    failing = [key for key, row in rows.items() if not row["checks_passed"]]
    assert len(named) == len(failing)


def test_a_rerun_on_two_workers_gives_the_same_table_to_the_bit(tmp_path, drop_study):
    _, first = drop_study
    subset = """strategies:
  dynamic: !DynamicNullSpace {}
"""
    study = write_study(tmp_path, subset + DROP + "trials: 1\nseed: 3\n")
    out = tmp_path / "out"
    arguments = [
        "compare",
        str(study),
        "--workers",
        "2",
        "--no-plots",
        "--out",
        str(out),
    ]
    assert main(arguments) == 0
    assert not (out / "plots").exists()
    again, before = rows_by_case(out), rows_by_case(first)
    assert len(again) == 2
    for key, row in again.items():
        assert row["case_id"] == before[key]["case_id"]
        for name in METRICS:
            assert row[name] == before[key][name], (key, name)


def test_every_strategy_of_a_trial_meets_the_same_errors(tmp_path):
    study = write_study(
        tmp_path,
        STRATEGIES
        + DROP.replace("drop:", "beam: {command: hold}\n  drop:")
        + "trials: 2\nseed: 5\n",
    )
    loaded = load_study(study)
    errors = {}
    for case in loaded.sweep.cases:
        scenario = load_case_scenario(data=case.scenario_yaml)
        # Every case reports limit ratios: monitored when not taken.
        assert limits_config(scenario) is not None
        key = (case.values["scenario"], case.values["trial"])
        errors.setdefault(key, []).append(scenario.errors)
    assert len(errors) == 6 and all(len(e) == 5 for e in errors.values())
    for (_, trial), drawn in errors.items():
        assert all(e == drawn[0] for e in drawn[1:])  # paired
        assert (drawn[0].arms == []) == (trial == 0)
    assert errors[("drop", 1)][0] != errors[("drop", 2)][0]
    assert errors[("drop", 1)][0] != errors[("beam", 1)][0]
    grasp = errors[("drop", 1)][0].arms[0].grasp_position
    assert 0.0 < max(map(abs, grasp)) < 5 * 0.002  # sigma 2 mm


@pytest.mark.parametrize(
    "text, message",
    [
        (
            STRATEGIES + "scenarios:\n  x: {command: fly}\n",
            "scenarios.x.command must be",
        ),
        (
            STRATEGIES + "scenarios:\n  x: {command: squeeze-box}\n",
            "scenarios.x.command must be one of hold",
        ),
        ("strategies: {}\n" + DROP, "strategies must be a non-empty mapping"),
        (STRATEGIES + DROP + "trials: -1\n", "trials must be a whole number >= 0"),
        (STRATEGIES + "scenarios: {}\n", "scenarios must be a non-empty mapping"),
        (
            "strategies:\n  plain: {beta: [0.5, 0.5]}\n" + DROP,
            "strategies.plain: needs",
        ),
        ("strategies:\n  x: !Fancy {}\n" + DROP, "unknown tag !Fancy"),
        (
            STRATEGIES + DROP + "trails: 2\n",
            "trails: unknown key (the keys of the file are strategies, scenarios,"
            " trials, seed)",
        ),
        (
            STRATEGIES + "scenarios:\n  x: [hold]\n",
            "scenarios.x must be a mapping of keys to values",
        ),
        (
            STRATEGIES + "scenarios:\n  x: {command: hold, file: a.yaml}\n",
            "scenarios.x.file: unknown key (the keys of scenarios.x are command,"
            " scenario, overrides)",
        ),
        (
            STRATEGIES + "scenarios:\n  x: {command: hold, overrides: [1]}\n",
            "scenarios.x.overrides must map dotted paths to values",
        ),
        ("strategies: {a: !WeightedInverse {}\n", "malformed YAML"),
        (
            "strategies:\n  w: !WeightedInverse {beta: [0.2, 0.3, 0.5]}\n" + DROP,
            "strategy w, scenario drop: allocation.beta must have one entry per arm",
        ),
        (
            STRATEGIES + "scenarios:\n  x: {command: hold, scenario: grip.yaml}\n",
            "point contacts",
        ),
    ],
)
def test_a_bad_study_exits_2_with_one_line(tmp_path, capsys, text, message):
    (tmp_path / "grip.yaml").write_text("contact: {}\n")
    study = write_study(tmp_path, text)
    assert main(["compare", str(study), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_negative_trials_on_the_command_line_exit_2(tmp_path, capsys):
    study = write_study(tmp_path, STRATEGIES + DROP)
    assert main(["compare", str(study), "--trials", "-2"]) == 2
    assert "--trials must be >= 0" in capsys.readouterr().err


def test_a_case_that_cannot_be_measured_fails_the_study_naming_it(tmp_path, capsys):
    # Ends at 1.2 s, before the dropped limit may have settled (1.5 s).
    text = """strategies:
  zero_offset: !WeightedInverse {}
scenarios:
  short: {command: capacity-drop, overrides: {duration: 1.2, log_period: 0.02}}
trials: 0
"""
    study = write_study(tmp_path, text)
    out = tmp_path / "out"
    assert (
        main(["compare", str(study), "--workers", "1", "--no-plots", "--out", str(out)])
        == 1
    )
    error = capsys.readouterr().err
    assert "zero_offset on short, trial 0: non-finite limit_ratio_settled" in error
    assert json.loads((out / "study.json").read_text())["failed"] == 1


def test_ctrl_c_keeps_finished_cases_and_resume_completes_the_table(tmp_path):
    text = """strategies:
  zero_offset: !WeightedInverse {}
  moore_penrose: !MoorePenrose {}
scenarios:
  hold: {command: hold, overrides: {duration: 0.6, log_period: 0.02}}
trials: 1
"""
    study = write_study(tmp_path, text)
    out = tmp_path / "out"
    code, stderr = interrupt_after_first_case(
        "compare", study, "--workers", 1, "--no-plots", "--out", out, out=out
    )
    assert code == 130, stderr
    record = json.loads((out / "study.json").read_text())
    assert record["interrupted"] and 1 <= record["finished"] < 4
    assert len(rows_by_case(out)) == record["finished"]  # the table so far

    resumed = coopdrake(
        "compare", study, "--workers", 1, "--no-plots", "--out", out, "--resume"
    )
    assert resumed.returncode == 0, resumed.stderr
    assert len(rows_by_case(out)) == 4
    assert json.loads((out / "study.json").read_text())["passed"]


def test_a_case_that_raised_is_named_with_its_error():
    rows = [
        {"strategy": "qp", "scenario": "beam", "trial": 2, "error": "ValueError: x"}
    ]
    assert problems(rows) == ["qp on beam, trial 2: raised ValueError: x"]


def test_a_study_override_of_beta_or_k_keeps_the_rest_of_the_block(tmp_path):
    text = """strategies:
  dynamic: !DynamicNullSpace {K: 50.0, epsilon: 0.08}
  qp: !LimitQP {max_rate: [9, 9, 9, 1, 1, 1]}
scenarios:
  beam:
    command: hold
    overrides: {beta: [0.6, 0.4], allocation.lam: [1.0, 0.0], duration: 0.6}
trials: 0
"""
    cases = load_study(write_study(tmp_path, text)).sweep.cases
    dynamic, qp = (load_case_scenario(data=c.scenario_yaml).allocation for c in cases)
    assert (dynamic.K, dynamic.epsilon) == (50.0, 0.08)
    assert qp.max_rate == [9.0] * 3 + [1.0] * 3
    for allocation in (dynamic, qp):
        assert (allocation.beta, allocation.lam) == ([0.6, 0.4], [1.0, 0.0])


@pytest.mark.parametrize("metric, line", [("limit_ratio_settled", True),
                                          ("internal_force_N", False)])  # fmt: skip
def test_the_limit_ratio_plots_draw_the_limit_at_1(monkeypatch, tmp_path, metric, line):
    import coopdrake.experiments.figures as figures

    drawn = []
    monkeypatch.setattr(
        figures, "save_figure", lambda plt, figure, path: drawn.append(figure)
    )
    study = types.SimpleNamespace(
        scenarios=[types.SimpleNamespace(name="drop", command="capacity-drop")],
        strategies={"a": None, "b": None},
    )
    rows = [
        {"scenario": "drop", "strategy": s, "trial": t, "error": "", metric: value}
        for s, t, value in (("a", 0, 1.4), ("a", 1, 1.3), ("b", 0, 0.6), ("b", 1, 0.7))
    ]
    compare.plot_metric(rows, study, metric, tmp_path / "p.png")
    (figure,) = drawn
    at_one = [
        drawn_line for ax in figure.axes for drawn_line in ax.get_lines()
        if list(drawn_line.get_ydata()) == [1.0, 1.0]
    ]  # fmt: skip
    assert bool(at_one) == line


def test_a_custom_strategy_of_a_study_finds_its_file_and_shaped_parameters(
    tmp_path, monkeypatch
):
    (tmp_path / "lab").mkdir()
    (tmp_path / "studies").mkdir()
    source = ROOT / "examples/strategies/proportional_split.py"
    (tmp_path / "lab/split.py").write_text(source.read_text())
    text = (
        "strategies:\n  split: !Custom\n"
        "    factory: ../lab/split.py:proportional_split\n"
        "    parameters: {shares: [0.7, 0.3]}\n"
        "scenarios:\n  beam: {command: hold}\ntrials: 0\n"
    )
    monkeypatch.chdir(tmp_path)  # where ../lab is not the lab
    (case,) = load_study(write_study(tmp_path / "studies", text)).sweep.cases
    allocation = load_case_scenario(data=case.scenario_yaml).allocation
    assert allocation.factory == f"{tmp_path}/lab/split.py:proportional_split"
    assert allocation.parameters == {"shares": [0.7, 0.3]}
    bad = text.replace("[0.7, 0.3]", "[0.7, 0.2, 0.1]")
    with pytest.raises(ValueError, match=r"needs one share per arm \(2\), got 3"):
        load_study(write_study(tmp_path / "studies", bad))
