"""``coopdrake stability``: its files and verdict, and bad input."""

import json

import pytest

from coopdrake.experiments import stability_study
from coopdrake.experiments.cli import main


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


def test_a_bound_the_simulations_disagree_with_exits_1(tmp_path, monkeypatch):
    monkeypatch.setattr(stability_study, "AGREEMENT", 1e-4)
    out = tmp_path / "out"
    assert (
        main(["stability", "--gains", "100", "--workers", "1", "--out", str(out)]) == 1
    )
    assert not json.loads((out / "stability.json").read_text())["passed"]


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
