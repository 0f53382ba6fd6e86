"""coopdrake squeeze-box: friction grasps that hold, and ones that slip."""

import json

import numpy as np
import pytest

from coopdrake.diagrams.scenario import Scenario, load_scenario
from coopdrake.experiments.commands import ContactOptions, squeeze_box_scenario
from coopdrake.experiments.runner import simulate_case
from tests.commands import coopdrake


def squeeze(tmp_path, *arguments):
    result = coopdrake("squeeze-box", *arguments, "--out", tmp_path, "--no-html")
    summary_path = tmp_path / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    return result, summary


@pytest.mark.parametrize("shape", ["box", "wedge"])
def test_the_default_squeeze_holds_through_the_lift(tmp_path, shape):
    result, summary = squeeze(tmp_path, "--object", shape)
    assert result.returncode == 0, result.stderr
    (case,) = summary["cases"]
    assert case["max_slip_m"] <= 0.002
    for contact in case["contacts"]:
        assert contact["measured_normal_N"] == pytest.approx(
            contact["desired_normal_N"], rel=0.1
        )
        # The hold margin 1.5 leaves about a third of the cone unused.
        assert contact["max_friction_usage"] < 0.9
    assert case["method"] == "socp" and case["hold_margin"] == 1.5
    assert case["mu"] == case["allocator_mu"] == 0.6
    least = case["least_squeeze_by_method_N"]
    assert least["socp"] <= least["paper"] + 1e-6
    assert case["squeeze_N"] == pytest.approx(1.5 * least["socp"], rel=1e-6)
    assert case["real_time_factor"] > 0
    scenario = load_scenario(data=case["scenario"])
    assert scenario.contact is not None and scenario.carry.displacement == [0, 0, 0.1]
    with np.load(tmp_path / f"{case['name']}.npz") as data:
        columns = json.loads(data["columns"].item())
        assert columns["contact.normal_forces"] == [
            "contact1.f_n (N)",
            "contact2.f_n (N)",
        ]
        lifted = data["object__state"][-1, 6] - data["object__state"][0, 6]
    assert lifted == pytest.approx(0.1, abs=0.005)
    assert (tmp_path / f"{case['name']}.png").stat().st_size > 10_000


def test_the_least_box_squeeze_is_m_g_over_2_mu():
    scenario = squeeze_box_scenario(Scenario(duration=0.4), ContactOptions())
    _, result = simulate_case(scenario, name="box")
    least = result.summary["least_squeeze_by_method_N"]["socp"]
    assert least == pytest.approx(1.5 * 9.81 / 0.6, rel=1e-6)  # two contacts


@pytest.mark.parametrize(
    "arguments",
    [["--hold-margin", "0.5"], ["--mu", "0.4", "--allocator-mu", "1.0"]],
)
def test_too_little_squeeze_slips_and_fails_held(tmp_path, arguments):
    result, summary = squeeze(tmp_path, *arguments, "--duration", "1.5")
    assert result.returncode == 1, result.stderr
    (case,) = summary["cases"]
    assert case["max_slip_m"] > 0.01
    assert "held.max_slip_m" in result.stderr
    assert not case["checks"]["held.max_slip_m"]["passed"]


def test_the_paper_method_holds_the_wedge_too(tmp_path):
    result, summary = squeeze(tmp_path, "--object", "wedge", "--method", "paper")
    assert result.returncode == 0, result.stderr
    (case,) = summary["cases"]
    assert case["method"] == "paper" and case["max_slip_m"] <= 0.002


@pytest.mark.parametrize("flag", ["--mu", "--allocator-mu"])
def test_a_wedge_no_squeeze_can_hold_exits_2_before_simulating(tmp_path, flag):
    # Faces leaning in by 10 degrees need mu > tan(10 deg) = 0.176.
    result, summary = squeeze(tmp_path, "--object", "wedge", flag, "0.15")
    assert result.returncode == 2
    assert "no squeeze can hold wedge with allocator mu 0.15" in result.stderr
    assert result.stderr.strip().count("\n") == 0
    assert summary is None


def test_squeeze_options_are_checked(tmp_path):
    result, _ = squeeze(tmp_path, "--object", "ball")
    assert result.returncode == 2 and "invalid choice: 'ball'" in result.stderr
    result, _ = squeeze(tmp_path, "--mu", "-1")
    assert (
        result.returncode == 2 and "contact.mu must be finite and > 0" in result.stderr
    )
