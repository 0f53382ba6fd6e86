"""``coopdrake stability``: its files and verdict, and bad input."""

import json
from pathlib import Path

import pytest

from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import load_scenario, scenario_to_yaml
from coopdrake.experiments import stability_study
from coopdrake.experiments.cli import main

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


def test_a_bound_the_simulations_disagree_with_exits_1(tmp_path, monkeypatch):
    monkeypatch.setattr(stability_study, "AGREEMENT", 1e-4)
    monkeypatch.setattr(stability_study, "CERTIFICATE_SAMPLES", ((2, 10),))
    monkeypatch.setattr(
        stability_study,
        "local_checks",
        lambda case, K: {"K": K, "stable": True, "report": ""},
    )
    out = tmp_path / "out"
    arguments = ["stability", "--gains", "100", "--rates", "500"]
    assert main([*arguments, "--workers", "1", "--out", str(out)]) == 1
    result = json.loads((out / "stability.json").read_text())
    assert not result["passed"] and not result["gains"][0]["agrees"]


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
    base = load_scenario(HEAVY_CARRY)
    text = scenario_to_yaml(base)
    reference = stability_study.carry_task(text, base.carry.duration)
    assert reference["index"] == 2 * 6 + 2  # arm3's f_z limit falls
    assert reference["peak_ratio"] <= 1.05
    predicted = stability_study.predicted_shortest_carry(
        resolve_scenario(base), reference
    )
    assert 0.5 < predicted < base.carry.duration
    # The measured shortest carry lies within 25 % of the prediction: a
    # quarter faster lags, a quarter slower tracks.
    faster = stability_study.carry_task(text, 0.75 * predicted)
    slower = stability_study.carry_task(text, 1.25 * predicted)
    assert faster["peak_ratio"] > 1.05 >= slower["peak_ratio"]
