"""``coopdrake stability``: its files and verdict, and bad input."""

import json
from pathlib import Path

import pytest

from coopdrake.diagrams.scenario import DynamicNullSpace, scenario_to_yaml
from coopdrake.experiments import stability_study
from coopdrake.experiments.cli import main
from coopdrake.experiments.pipeline import resolve_case
from coopdrake.experiments.settings import CaseScenario, load_case_scenario

ROOT = Path(__file__).resolve().parents[2]


def test_one_gain_writes_the_bound_the_boundary_and_the_certificate(tmp_path, capsys):
    out = tmp_path / "out"
    arguments = ["stability", "--gains", "100", "--rates", "500", "3000"]
    assert main([*arguments, "--workers", "1", "--out", str(out)]) == 0
    result = json.loads((out / "stability.json").read_text())
    (gain,) = result["gains"]
    assert gain["K"] == 100.0
    assert abs(gain["measured_boundary"] / gain["rate_bound"] - 1.0) <= 0.25
    assert [point["rate"] for point in gain["points"]] == [500.0, 3000.0]
    peaks = [point["peak_ratio"] for point in gain["points"]]
    assert peaks[0] <= 1.05 < peaks[1]  # either side of the ~1300 N/s bound
    assert [c["arms"] for c in result["certificate"]] == [2, 3]
    assert result["local"]["stable"] and result["passed"]
    assert "| 100 |" in (out / "stability.md").read_text()
    assert (out / "stability.png").stat().st_size > 0
    assert "measured / bound" in capsys.readouterr().out


def test_the_study_fails_when_any_of_its_checks_does():
    good = {
        "gains": [{"agrees": True}, {"agrees": True}],
        "certificate": [{"holds": True}],
        "local": {"stable": True},
    }
    assert stability_study.study_passed(good)
    for path in (("gains", 1, "agrees"), ("certificate", 0, "holds")):
        bad = json.loads(json.dumps(good))
        bad[path[0]][path[1]][path[2]] = False
        assert not stability_study.study_passed(bad)
    assert not stability_study.study_passed({**good, "local": {"stable": False}})


@pytest.fixture
def quick_extras(monkeypatch):
    """A 10-sample certificate and no local checks: the runs that test the
    gains or the carry skip what other tests check."""
    monkeypatch.setattr(stability_study, "CERTIFICATE_SAMPLES", ((2, 10),))
    monkeypatch.setattr(
        stability_study,
        "local_checks",
        lambda case, K: {"K": K, "stable": True, "report": ""},
    )


@pytest.mark.usefixtures("quick_extras")
def test_a_bound_the_simulations_disagree_with_exits_1(tmp_path, monkeypatch):
    monkeypatch.setattr(stability_study, "AGREEMENT", 1e-4)
    out = tmp_path / "out"
    arguments = ["stability", "--gains", "100", "--rates", "500", "--no-plots"]
    assert main([*arguments, "--workers", "1", "--out", str(out)]) == 1
    result = json.loads((out / "stability.json").read_text())
    assert not result["passed"] and not result["gains"][0]["agrees"]
    assert (out / "stability.md").exists() and not (out / "stability.png").exists()


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--rates", "-5"], "--rates must be finite and > 0, got -5"),
        (["--gains", "0"], "--gains must be finite and > 0, got 0"),
        (["--gains"], "expected at least one argument"),
        (["--workers", "0"], "--workers must be >= 1"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, arguments, message):
    out = tmp_path / "out"
    try:
        code = main(["stability", *arguments, "--out", str(out)])
    except SystemExit as exit:  # argparse's own errors
        code = exit.code
    assert code == 2
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1
    assert not out.exists()


HEAVY_CARRY = ROOT / "examples" / "scenarios" / "plate_reach_out_heavy.yaml"


def test_the_carry_the_bound_allows_is_the_shortest_within_25_per_cent():
    base = load_case_scenario(HEAVY_CARRY)
    text = scenario_to_yaml(base)
    reference = stability_study.carry_task(text, base.carry.duration)
    assert reference["index"] == 2 * 6 + 2  # arm3's f_z limit falls
    assert reference["peak_ratio"] <= 1.05
    predicted = stability_study.predicted_shortest_carry(resolve_case(base), reference)
    assert 0.5 < predicted < base.carry.duration
    # The measured shortest carry lies within 25 % of the prediction: a
    # quarter faster lags, a quarter slower tracks.
    faster = stability_study.carry_task(text, 0.75 * predicted)
    slower = stability_study.carry_task(text, 1.25 * predicted)
    assert faster["peak_ratio"] > 1.05 >= slower["peak_ratio"]


def test_the_carry_bisection_brackets_the_shortest_tracking_duration():
    scenario = load_case_scenario(HEAVY_CARRY)

    def run_carry(duration):  # tracks from 1.6 s on
        return {"duration": duration, "peak_ratio": 1.05 * 1.6 / duration}

    found = stability_study.measured_shortest_carry(scenario, 0.5, run_carry)
    assert found["fast"] < 1.6 <= found["slow"] <= 1.05 * found["fast"]
    assert found["shortest"] == pytest.approx(1.6, rel=0.05)
    assert all(set(run) == {"duration", "peak_ratio"} for run in found["runs"])


def fake_carry_task(text, duration, stop=None):
    """A carry whose limit 14 falls linearly 400 -> 187 N over ``duration``,
    with the heavy carry's 245 N share; it tracks from 1.6 s on."""
    times = [1.0 + duration * i / 50 for i in range(51)]
    limits = [400.0 - 213.0 * i / 50 for i in range(51)]
    start = [0.0] * 18
    start[14] = 245.0
    return {
        "duration": duration, "index": 14, "peak_ratio": 1.05 * 1.6 / duration,
        "times": times, "limits": limits, "h_tilde_start": start,
        "limits_start": [400.0] * 18,
    }  # fmt: skip


@pytest.mark.usefixtures("quick_extras")
def test_the_carry_study_reports_predicted_and_measured(tmp_path, monkeypatch):
    monkeypatch.setattr(stability_study, "carry_task", fake_carry_task)
    out = tmp_path / "out"
    arguments = ["stability", "--gains", "100", "--rates", "500", "--carry"]
    main([*arguments, str(HEAVY_CARRY), "--workers", "1", "--out", str(out)])
    carry = json.loads((out / "stability.json").read_text())["carry"]
    assert carry["measured_shortest_s"] == pytest.approx(1.6, rel=0.05)
    assert carry["predicted_shortest_s"] > 0
    duration = load_case_scenario(HEAVY_CARRY).carry.duration
    assert carry["largest_fall_rate"] == pytest.approx(213.0 / duration, rel=1e-6)
    assert carry["agrees"] == (abs(carry["relative_error"]) <= 0.25)
    assert "shortest carry within (1 + eps)" in (out / "stability.md").read_text()


REACH_OUT = ROOT / "examples" / "scenarios" / "plate_reach_out.yaml"


@pytest.mark.usefixtures("quick_extras")
@pytest.mark.parametrize("fast_peak, exit_code", [(1.049, 0), (1.051, 1)])
def test_a_carry_no_speed_overloads_is_checked_by_one_faster_carry(
    tmp_path, monkeypatch, fast_peak, exit_code
):
    # The reach-out plate: arm3's 15.6 N share against a limit falling from
    # 400 to 187 N; even an instant fall keeps 15.6 / 187 far below 1.05.
    def light_carry_task(text, duration, stop=None):
        run = fake_carry_task(text, duration, stop)
        run["h_tilde_start"][14] = 15.6
        run["peak_ratio"] = 0.056 if duration == 4.0 else fast_peak
        return run

    monkeypatch.setattr(stability_study, "carry_task", light_carry_task)
    out = tmp_path / "out"
    arguments = ["stability", "--gains", "100", "--rates", "500", "--carry"]
    code = main([*arguments, str(REACH_OUT), "--workers", "1", "--out", str(out)])
    carry = json.loads((out / "stability.json").read_text())["carry"]
    assert carry["predicted_shortest_s"] == 0.0
    assert carry["measured_shortest_s"] is None
    assert carry["runs"] == [{"duration": 1.0, "peak_ratio": fast_peak}]  # 4 s / 4
    assert carry["agrees"] == (exit_code == 0) and code == exit_code
    assert "no carry speed overloads the arm" in (out / "stability.md").read_text()


def test_gains_run_as_tasks_in_their_order(monkeypatch):
    def fake_map(function, tasks, **_):
        for key in reversed(list(tasks)):  # finishing out of order
            yield key, {"K": tasks[key][1]}, 1

    monkeypatch.setattr(stability_study, "dask_map", fake_map)
    case, _ = stability_study.ramp_case(CaseScenario())
    results = stability_study.run_gains(
        case, [25.0, 100.0], None, workers=2, scheduler=None, security=None
    )
    assert [result["K"] for result in results] == [25.0, 100.0]

    def failing_map(function, tasks, **_):
        yield next(iter(tasks)), RuntimeError("worker died"), 2

    monkeypatch.setattr(stability_study, "dask_map", failing_map)
    with pytest.raises(RuntimeError, match="worker died"):
        stability_study.run_gains(
            case, [25.0], None, workers=2, scheduler=None, security=None
        )


@pytest.mark.parametrize(
    "scenario, message",
    [
        (
            "allocation: !DynamicNullSpace\n  limits: !ScriptedLimits\n"
            "    initial_limits: [50, 50, 50, 10, 10, 10, 50, 50, 40, 10, 10, 10]\n",
            "stability needs scripted limits with a limit change",
        ),
        (
            "dynamic_allocation:\n  limits: !ScriptedLimits\n"
            "    initial_limits: [50, 50, 50, 10, 10, 10, 50, 50, 40, 10, 10, 10]\n"
            "    limit_changes: [{start: 1.0, arm: 2, axis: f_z, value: 45.0}]\n",
            "the limit change must lower limit 8",
        ),
    ],
)
def test_a_scenario_without_a_falling_limit_exits_2(
    tmp_path, capsys, scenario, message
):
    path = tmp_path / "scenario.yaml"
    path.write_text(scenario)
    assert (
        main(["stability", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 2
    )
    assert message in capsys.readouterr().err


def test_a_carry_scenario_without_a_carry_exits_2(tmp_path, capsys):
    path = tmp_path / "hold.yaml"
    path.write_text("duration: 1.0\n")
    arguments = ["stability", "--carry", str(path), "--out", str(tmp_path / "o")]
    assert main(arguments) == 2
    assert "needs a carry: block and allocation: !DynamicNullSpace" in (
        capsys.readouterr().err
    )


@pytest.mark.parametrize("name", ["plate_reach_out.yaml", "plate_reach_out_heavy.yaml"])
def test_a_shipped_carry_with_a_dynamic_null_space_block_is_taken(name):
    base = load_case_scenario(ROOT / "examples/scenarios" / name)
    assert isinstance(base.allocation, DynamicNullSpace)
    stability_study.check_carry_base(base, "--carry")
    # The same carry in the keys of earlier files is taken too.
    text = (ROOT / "examples/scenarios" / name).read_text()
    earlier = text.replace("allocation: !DynamicNullSpace", "dynamic_allocation:")
    earlier = earlier.replace("  beta: []\n", "").replace(
        "dynamic_allocation:", "beta: []\ndynamic_allocation:"
    )
    assert load_case_scenario(data=earlier).allocation == base.allocation


def test_the_ramp_case_of_any_strategy_is_the_dynamic_allocator_s_with_its_shares():
    base = load_case_scenario(data="allocation: !LimitQP {beta: [0.6, 0.4]}\n")
    case, K = stability_study.ramp_case(base)
    assert case.beta == (0.6, 0.4) and K == 100.0
    assert (case.index, case.final_limit) == (8, 12.0)  # arm 2's f_z: 40 -> 12 N
