"""A control rate of its own: the controllers at control_period, the plant
at time_step (ControlSampleHold between them)."""

import json

import pytest

from tests.commands import coopdrake
from tests.experiments.test_cli import beam_with


@pytest.mark.parametrize("command", ["hold-beam", "capacity-drop", "carry-beam"])
def test_the_sec_v_commands_pass_their_checks_at_2_ms(tmp_path, command):
    result = coopdrake(
        command, "--control-period", "0.002", "--out", tmp_path, "--no-html",
        "--no-plots",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert all("control_period: 0.002" in case["scenario"] for case in summary["cases"])
    assert "arm1.sample_hold" in (tmp_path / "diagram.dot").read_text()


@pytest.mark.parametrize(
    ("period", "message"),
    [
        ("0.0015", "control_period (0.0015 s) must be a whole number of time_steps"),
        ("0.0005", "control_period (0.0005 s) must be a whole number of time_steps"),
        ("0", "--control-period must be > 0 s"),
    ],
)
def test_a_period_that_is_not_a_whole_number_of_steps_exits_2(
    tmp_path, period, message
):
    result = coopdrake("hold", "--control-period", period, "--out", tmp_path)
    assert result.returncode == 2
    assert message in result.stderr and result.stderr.strip().count("\n") == 0
    assert not (tmp_path / "summary.json").exists()


def test_the_lcm_processes_refuse_a_slower_control_period(tmp_path):
    path = beam_with(tmp_path, "slow.yaml", "control_period: 0.002\n")
    result = coopdrake("control", "--scenario", path, "--lcm-url", "memq://")
    assert result.returncode == 2
    assert "control_period (0.002 s): the LCM processes command every" in result.stderr
