"""coopdrake squeeze-box: friction grasps that hold, and ones that slip."""

import dataclasses
import json

import numpy as np
import pytest

from coopdrake.experiments.cli import main
from coopdrake.experiments.commands import ContactOptions, squeeze_box_scenario
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import CaseScenario, load_case_scenario
from coopdrake.experiments.squeeze_results import friction_usage, slips
from tests.cases import planned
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
    scenario = load_case_scenario(data=case["scenario"])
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
    scenario = planned(command="squeeze-box", every={"duration": 0.4})
    _, result = simulate_case(scenario, name="box")
    least = result.summary["least_squeeze_by_method_N"]["socp"]
    assert least == pytest.approx(1.5 * 9.81 / 0.6, rel=1e-6)  # two contacts


@pytest.mark.parametrize(
    "arguments",
    [["--hold-margin", "0.5"], ["--mu", "0.4", "--allocator-mu", "1.0"]],
)
def test_too_little_squeeze_slips_and_fails_held(tmp_path, arguments):
    result, summary = squeeze(tmp_path, *arguments, "--duration", "1.5", "--no-plots")
    assert result.returncode == 1, result.stderr
    (case,) = summary["cases"]
    assert case["max_slip_m"] > 0.01
    assert "held.max_slip_m" in result.stderr
    assert not case["checks"]["held.max_slip_m"]["passed"]


def test_the_paper_method_holds_the_wedge_too(tmp_path):
    result, summary = squeeze(
        tmp_path, "--object", "wedge", "--method", "paper", "--no-plots"
    )
    assert result.returncode == 0, result.stderr
    (case,) = summary["cases"]
    assert case["method"] == "paper" and case["max_slip_m"] <= 0.002


@pytest.mark.parametrize("flag", ["--mu", "--allocator-mu"])
def test_a_wedge_no_squeeze_can_hold_exits_2_before_simulating(tmp_path, flag):
    # Faces leaning in by 10 degrees need mu > tan(10 deg) = 0.176.
    result, summary = squeeze(tmp_path, "--object", "wedge", flag, "0.15", "--no-plots")
    assert result.returncode == 2
    assert "no squeeze can hold wedge with allocator mu 0.15" in result.stderr
    assert result.stderr.strip().count("\n") == 0
    assert summary is None


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--object", "ball"], "invalid choice: 'ball'"),
        (["--mu", "-1"], "contact.mu must be finite and > 0"),
        (["--beta", "0.5", "0.5"], "unrecognized arguments: --beta"),
    ],
)
def test_squeeze_options_are_checked(capsys, tmp_path, arguments, message):
    try:
        code = main(["squeeze-box", *arguments, "--out", str(tmp_path)])
    except SystemExit as exit:  # argparse
        code = exit.code
    stderr = capsys.readouterr().err
    assert code == 2 and message in stderr and stderr.strip().count("\n") == 0


def tip_log(tips, normal, tangential) -> dict:
    """A squeeze log of fingertip positions (T, N, 3) and force parts (T, N)."""
    tips = np.asarray(tips, dtype=float)
    return {
        "time": np.arange(len(tips)) * 0.01,
        "contact.fingertip_positions": tips.reshape(len(tips), -1),
        "contact.normal_forces": np.asarray(normal, dtype=float),
        "contact.tangential_forces": np.asarray(tangential, dtype=float),
    }


def test_slip_is_the_tangential_drift_only():
    normals = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    tips = np.zeros((4, 2, 3))
    tips[:, 0, 0] = [0.0, 0.0, 0.003, 0.003]  # contact 1 presses in: no slip
    tips[:, 1] = [[0, 0, 0], [0, 0, 0], [0.003, 0.0, 0.004], [0.003, -0.002, 0.004]]
    after = np.array([False, True, True, True])
    slip = slips(tip_log(tips, np.ones((4, 2)), np.zeros((4, 2))), normals, after)
    np.testing.assert_allclose(slip[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(slip[:, 1], [0.0, 0.0, 0.005, 0.005], atol=1e-15)


def test_friction_usage_is_the_tangential_force_over_mu_times_the_normal():
    normal = [[10.0, 0.2], [8.0, 0.3]]  # contact 2 never presses (< 0.5 N)
    tangential = [[3.0, 0.1], [4.0, 0.2]]
    log = tip_log(np.zeros((2, 2, 3)), normal, tangential)
    usage = friction_usage(log, 0.6, np.array([True, True]))
    assert usage[0] == pytest.approx(4.0 / (0.6 * 8.0), rel=1e-15)
    assert np.isnan(usage[1])


def test_a_scenario_with_contacts_keeps_its_own_arms_and_object():
    base = squeeze_box_scenario(CaseScenario(), ContactOptions(object="wedge"))
    again = squeeze_box_scenario(base, ContactOptions(mu=0.8))
    assert again.object_model == base.object_model and again.contact.mu == 0.8
    three = dataclasses.replace(base, arms=[*base.arms, base.arms[0]])
    with pytest.raises(ValueError, match="squeeze-box uses two arms, the scenario"):
        squeeze_box_scenario(three, ContactOptions())
    with pytest.raises(ValueError, match="--object must be one of box, wedge"):
        squeeze_box_scenario(base, ContactOptions(object="ball"))
