"""The coopdrake command: exit codes, checks, self-describing outputs."""

import base64
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from coopdrake.diagrams.scenario import (
    ConfigurationLimits,
    DynamicNullSpace,
    ScriptedLimits,
    WeightedInverse,
    scenario_to_yaml,
)
from coopdrake.experiments.cli import make_parser
from coopdrake.experiments.pipeline import plan_command
from coopdrake.experiments.settings import load_case_scenario
from coopdrake.systems.static_allocation import allocate_wrench
from tests.commands import COOPDRAKE, coopdrake, default_sigint, lose_a_ctrl_c

BEAM = Path(__file__).resolve().parents[2] / "examples/scenarios/sec_v_beam.yaml"


def beam_with(tmp_path, name: str, text: str) -> Path:
    """The Sec. V beam scenario with ``text`` appended (YAML, later keys win)."""
    lines = [line for line in BEAM.read_text().splitlines() if not line.startswith("#")]
    keys = {line.split(":")[0] for line in text.splitlines() if ":" in line}
    if keys & {"beta", "lam", "dynamic_allocation"}:  # the earlier keys
        keys.add("allocation")
    kept, skipping = [], False
    for line in lines:
        top = line.split(":")[0] if line and not line.startswith((" ", "-")) else None
        if top is not None:
            skipping = top in keys
        if not skipping:
            kept.append(line)
    path = tmp_path / name
    path.write_text("\n".join(kept) + "\n" + text)
    return path


THREE_ARMS = """arms:
- name: arm1
  model: package://coopdrake_models/arm7.sdf
  X_WA: {translation: [0.0, -0.4, 0.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp1
- name: arm2
  model: package://coopdrake_models/arm7_light.sdf
  X_WA: {translation: [0.0, 0.4, 0.0]}
  q_nominal: [0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0]
  grasp_frame: grasp2
- name: arm3
  model: package://coopdrake_models/arm7.sdf
  X_WA: {translation: [0.9, 0.0, 0.0]}
  q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]
  grasp_frame: grasp3
"""


@pytest.mark.parametrize(
    "arguments, file_text, message",
    [
        (["hold-beam", "--duration", "inf"], None, "duration must be finite and > 0"),
        (["hold-beam", "--duration", "-1"], None, "--duration must be > 0 s, got -1"),
        (["hold-beam", "--duration", "1e-6"], None, "at least one time_step"),
        (["hold", "--log-period", "0"], None, "--log-period must be > 0 s"),
        (["hold"], "duration: [1.0\n", "expected ',' or ']'"),
        (["hold"], "duration: -1\n", "duration must be finite and > 0 s, got -1.0"),
        (["hold"], "time_step: 0\n", "time_step must be finite and > 0 s, got 0.0"),
        (["hold"], "time_step: -0.001\n", "time_step must be finite and > 0 s"),
        (
            ["capacity-drop"],
            "integrator: bogus\n",
            "integrator: removed; use Drake's simulator_config",
        ),
        (
            ["hold"],
            "dynamic_allocation: {limits: !NoSuchLimits {}}\n",
            "allocation.limits: unknown tag !NoSuchLimits",
        ),
        (
            ["capacity-drop"],
            "dynamic_allocation: {limits: !ScriptedLimits {}}\n",
            "allocation.limits.initial_limits must have 12 entries",
        ),
        (["hold"], "unknown_key: 1\n", "unknown_key"),
        (["hold", "--beta", "0.2", "0.3", "0.5"], None, "--beta must have shape (2,)"),
        (["hold-beam", "--beta", "0.7", "0.5"], None, "--beta must sum to 1, got 1.2"),
        (["hold", "--beta", "0.5", "0.5", "--lam", "2", "-1"], None, "--lam must lie"),
        (["hold-beam", "--lam", "1", "0"], None, "--lam needs --beta"),
        (
            ["hold", "--beta", "0.6", "0.4"],
            "allocation: !MoorePenrose {}\n",
            "--beta: allocation !MoorePenrose takes no load shares",
        ),
        (
            ["hold-beam"],
            "allocation: !MinimumEffort {}\n",
            "hold-beam: the Sec. V cases set beta and lambda, and allocation"
            " !MinimumEffort takes none; use hold",
        ),
        (["hold-beam", "--speed", "3"], None, "unrecognized arguments: --speed"),
        (["dance"], None, "invalid choice: 'dance'"),
        (["carry-beam", "--scenario", "missing.yaml"], None, "no such file"),
        (
            ["hold"],
            "arms:\n- {name: arm1, grasp_frame: grasp1}\n"
            "- {name: arm2, grasp_frame: grasp1}\n",
            "arms[arm1].grasp_frame and arms[arm2].grasp_frame: grasp frames"
            " 'grasp1' and 'grasp1' are 0 cm apart",
        ),
        (
            ["hold"],
            THREE_ARMS + "beta: []\n",
            "arms[arm3].grasp_frame: the object has no frame 'grasp3'",
        ),
        (
            ["hold"],
            "object_model: package://coopdrake_models/no_such_beam.sdf\n",
            "object_model: package://coopdrake_models/no_such_beam.sdf does not",
        ),
        (
            ["hold"],
            THREE_ARMS.replace("grasp3", "grasp2").replace("[0.9, 0.0, 0.0]", "[0,0,0]")
            + "beta: [0.4, 0.3, 0.3]\n",
            "grasp frames 'grasp2' and 'grasp2' are 0 cm apart",
        ),
    ],
)
def test_bad_input_ends_in_one_line_and_exit_2(
    capsys, tmp_path, arguments, file_text, message
):
    if file_text is not None:
        path = beam_with(tmp_path, "bad.yaml", file_text)
        arguments = [*arguments, "--scenario", path]
    out = tmp_path / "out"
    code, _, stderr = coopdrake(*arguments, "--out", out)
    assert code == 2, stderr
    assert message in stderr
    assert stderr.strip().count("\n") == 0, stderr
    assert "Traceback" not in stderr
    assert not (out / "summary.json").exists()


def test_hold_beam_on_three_arms_without_beta_says_what_to_do(capsys, tmp_path):
    path = tmp_path / "three.yaml"
    path.write_text(THREE_ARMS)  # no beta: hold-beam would run the Sec. V cases
    code, _, stderr = coopdrake("hold-beam", "--scenario", path)
    assert code == 2
    assert "Sec. V cases are for two arms, the scenario has 3" in stderr


def test_an_unreachable_grasp_names_the_arm_the_joint_and_its_limit(capsys, tmp_path):
    text = "arms:\n" + BEAM.read_text().split("arms:\n")[1].split("object_model")[0]
    text = text.replace("[0.0, 0.4, 0.0]", "[0.0, 0.4, 0.9]")
    path = beam_with(tmp_path, "far.yaml", text)
    code, _, stderr = coopdrake("hold", "--scenario", path, "--out", tmp_path)
    assert code == 2
    assert "arms[arm2] cannot reach its grasp within its joint limits" in stderr
    assert "joint 2 (joint2) at its upper limit 1.763 rad" in stderr
    assert stderr.strip().count("\n") == 0


def test_help_describes_every_option_with_its_default():
    commands = make_parser()._subparsers._group_actions[0].choices
    assert set(commands) == {
        "hold",
        "carry",
        "hold-beam",
        "carry-beam",
        "capacity-drop",
        "sweep",
        "robustness",
        "squeeze-box",
        "compare",
        "stability",
        "robots",
        "control",
    }
    for command in commands.values():
        formatter = command._get_formatter()
        for action in command._actions:
            if action.dest == "help":
                continue
            assert action.help, (command.prog, action.dest)
            if action.option_strings:
                assert "default" in formatter._get_help_string(action), action.dest
        assert "(default: coopdrake-out" in command.format_help()


@pytest.fixture(scope="module")
def hold_run(tmp_path_factory):
    """hold-beam --beta 0.7 0.3 --duration 0.5, as a user runs it."""
    out = tmp_path_factory.mktemp("hold")
    result = coopdrake("hold-beam", "--beta", 0.7, 0.3, "--duration", 0.5, "--out", out)
    return out, result


def test_a_short_hold_averages_only_after_the_first_step(hold_run):
    out, result = hold_run
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    (case,) = summary["cases"]
    assert case["arms"][0]["measured"][2] == pytest.approx(22.591, abs=0.05)
    assert case["passed"] and summary["passed"] and not summary["interrupted"]
    assert set(case["checks"]) >= {"finite", "object_position_error_m"}
    for check in case["checks"].values():
        assert set(check) == {"value", "limit", "passed"} and check["passed"]
    assert "22.591" in result.stdout and "arm1" in result.stdout


def test_outputs_record_the_scenario_and_versions(hold_run):
    out, _ = hold_run
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["versions"]) == {"coopdrake", "drake", "numpy", "python"}
    (case,) = summary["cases"]
    scenario = load_case_scenario(data=case["scenario"])
    assert scenario.allocation == WeightedInverse(beta=[0.7, 0.3], lam=[])
    assert scenario.duration == 0.5
    name = case["name"]
    for suffix in (".png", ".npz", ".html"):
        assert (out / f"{name}{suffix}").stat().st_size > 1000
    for graph in ("diagram", "allocator", "control_diagram"):
        assert (out / f"{graph}.dot").exists() and (out / f"{graph}.svg").exists()
    control = (out / "control_diagram.dot").read_text()
    assert "arm1.impedance" in control and "log." not in control
    # The control diagram's boundary: its inputs, and the torques it gives.
    assert '"inputs":o2:e -> "arm1.wrist_wrench_in_O":i0:w;' in control
    assert '"arm2.impedance":o0:e -> "outputs":i1:w;' in control
    assert "meshcat" not in control.lower()
    with np.load(out / f"{name}.npz") as data:
        columns = json.loads(data["columns"].item())
        for key in data.files:
            if key != "columns":
                signal_name = key.replace("__", ".")
                assert (
                    len(columns[signal_name])
                    == data[key].reshape(len(data["time"]), -1).shape[1]
                ), key
        desired = data["object__desired_pose"]
    assert columns["object.state"][0] == "q_WO_w (quaternion)"
    assert columns["object.state"][4] == "p_WO_x (m, in W)"
    assert columns["object.state"][10] == "v_WO_x (m/s, in W)"
    np.testing.assert_allclose(desired[-1], [1, 0, 0, 0, 0.45, 0, 0.4])
    assert sorted(summary["files"]) == sorted(
        path.name for path in out.iterdir() if path.name != "summary.json"
    )


def test_the_replay_opens_on_a_three_quarter_view(hold_run):
    out, _ = hold_run
    page = (out / "beta_0.7-0.3_lam_0.7-0.3.html").read_text()
    commands = [
        base64.b64decode(data)
        for data in re.findall(r"data:application/octet-binary;base64,([^\"]+)", page)
    ]
    camera = [command for command in commands if b"/Cameras/default/rotated" in command]
    assert any(b"position" in command for command in camera)


def test_no_plots_writes_every_file_of_the_case_but_its_plots(hold_run, tmp_path):
    out, _ = hold_run
    plotted = json.loads((out / "summary.json").read_text())["files"]
    result = coopdrake(
        "hold-beam", "--beta", 0.7, 0.3, "--duration", 0.5, "--out", tmp_path,
        "--no-plots",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    files = json.loads((tmp_path / "summary.json").read_text())["files"]
    assert files == [name for name in plotted if not name.endswith(".png")]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*files, "summary.json"]
    )
    assert any(name.endswith(".png") for name in plotted)


def test_a_case_s_scenario_reruns_to_the_same_numbers(hold_run, tmp_path):
    out, _ = hold_run
    (case,) = json.loads((out / "summary.json").read_text())["cases"]
    path = tmp_path / "case.yaml"
    path.write_text(case["scenario"])
    rerun = coopdrake(
        "hold", "--scenario", path, "--out", tmp_path / "re", "--no-html", "--no-plots"
    )
    assert rerun.returncode == 0, rerun.stderr
    (again,) = json.loads((tmp_path / "re/summary.json").read_text())["cases"]
    assert again["arms"] == case["arms"]
    assert again["checks"] == case["checks"]
    assert not list((tmp_path / "re").glob("*.html"))


def test_hold_runs_the_scenario_file_s_beta_and_a_rerun_cleans_up(tmp_path):
    path = beam_with(tmp_path, "shares.yaml", "beta: [0.6, 0.4]\n")
    out = tmp_path / "out"
    (out).mkdir()
    (out / "summary.json").write_text(json.dumps({"files": ["old_case.npz"]}))
    (out / "old_case.npz").write_text("stale")
    (out / "mine.txt").write_text("not coopdrake's")
    result = coopdrake(
        "hold", "--scenario", path, "--duration", 0.3, "--out", out, "--no-html",
        "--no-plots",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((out / "summary.json").read_text())["cases"]
    assert case["beta"] == [0.6, 0.4]
    expected = allocate_wrench(
        [0.0, 0.0, 3.405 * 9.81, 0.0, 0.0, 0.0], [[0, -0.4, 0], [0, 0.4, 0]], [0.6, 0.4]
    )
    desired = np.concatenate([arm["desired"] for arm in case["arms"]])
    np.testing.assert_allclose(desired, expected, atol=1e-9)
    assert not (out / "old_case.npz").exists()
    assert (out / "mine.txt").exists()


def test_a_carry_too_fast_fails_its_tracking_and_torque_checks(tmp_path):
    path = beam_with(
        tmp_path,
        "fast.yaml",
        "carry: {displacement: [0.0, 0.0, 1.5], start: 0.2, duration: 1.0}\n",
    )
    result = coopdrake(
        "carry", "--scenario", path, "--duration", 1.5, "--out", tmp_path, "--no-html",
        "--no-plots",
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    failed = [line for line in result.stderr.splitlines() if "check failed" in line]
    assert any("case carry: object_position_error_m = " in line for line in failed)
    assert any("torque_clipped_fraction" in line for line in failed)
    assert all("(limit " in line for line in failed)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert not summary["passed"] and not summary["cases"][0]["passed"]


@pytest.mark.parametrize(
    "command, duration", [("carry-beam", 4.0), ("capacity-drop", 2.5)]
)
def test_the_sec_v_presets_pass_their_checks(tmp_path, command, duration):
    result = coopdrake(
        command, "--duration", duration, "--out", tmp_path, "--no-html", "--no-plots"
    )
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "summary.json").read_text())["cases"]
    if command == "capacity-drop":
        assert case["checks"]["allocated_limit_ratio"]["passed"]
        assert case["arms"][1]["measured"][2] == pytest.approx(7.40, abs=0.05)


def finished_cases(out: Path) -> int:
    try:
        return len(json.loads((out / "summary.json").read_text())["cases"])
    except (OSError, ValueError):
        return 0


def test_a_ctrl_c_lost_during_a_case_stops_the_run_after_it(tmp_path, monkeypatch):
    from coopdrake.experiments import runner

    def simulate_then_lose_a_ctrl_c(*arguments, **keywords):
        simulated = simulate_stack(*arguments, **keywords)
        lose_a_ctrl_c()
        return simulated

    simulate_stack = runner.simulate_stack
    monkeypatch.setattr(runner, "simulate_stack", simulate_then_lose_a_ctrl_c)
    result = coopdrake(
        "hold-beam", "--duration", 0.3, "--out", tmp_path, "--no-html", "--no-plots"
    )
    assert result.returncode == 130, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] and len(summary["cases"]) == 1


def test_ctrl_c_keeps_the_finished_cases_and_exits_130(tmp_path):
    process = subprocess.Popen(
        [
            COOPDRAKE,
            "hold-beam",
            "--duration",
            "1",
            "--out",
            tmp_path,
            "--no-html",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    deadline = time.monotonic() + 120
    while not finished_cases(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.1)
    os.kill(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] and not summary["passed"]
    assert 1 <= len(summary["cases"]) < 3
    assert "Traceback" not in stderr
    for name in summary["files"]:
        assert (tmp_path / name).exists(), name


def test_hold_beam_with_an_empty_beta_runs_the_zero_offset_case(capsys, tmp_path):
    path = beam_with(tmp_path, "zero.yaml", "beta: []\nduration: 0.3\n")
    code, out, err = coopdrake(
        "hold-beam", "--scenario", path, "--no-html", "--no-plots", "--out",
        tmp_path / "o",
    )  # fmt: skip
    assert code == 0, err
    (case,) = json.loads((tmp_path / "o/summary.json").read_text())["cases"]
    assert case["name"] == "zero_offset_beta" and case["beta"] == [0.5, 0.5]


def test_the_module_runs_as_a_program(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "coopdrake.experiments.cli", "--version"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0 and result.stdout.startswith("coopdrake ")


def test_a_beta_flag_keeps_the_file_s_dynamic_null_space_block(tmp_path):
    block = "allocation: !DynamicNullSpace {K: 50.0, epsilon: 0.05}\n"
    path = beam_with(tmp_path, "dynamic.yaml", block)
    result = coopdrake(  # the limits are checked 0.5 s on: a 0.8 s hold
        "hold", "--scenario", path, "--beta", 0.6, 0.4, "--duration", 0.8, "--out",
        tmp_path / "out", "--no-html", "--no-plots",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "out/summary.json").read_text())["cases"]
    allocation = load_case_scenario(data=case["scenario"]).allocation
    assert allocation == DynamicNullSpace(beta=[0.6, 0.4], K=50.0, epsilon=0.05)
    assert case["allocation"] == "DynamicNullSpace" and case["beta"] == [0.6, 0.4]
    assert "lyapunov_rise" in case["checks"]  # the dynamic allocator ran
    with np.load(tmp_path / "out/hold.npz") as log:
        assert "allocator__state" in log.files


@pytest.mark.parametrize(
    "command", ["hold", "carry", "hold-beam", "carry-beam", "capacity-drop", "control"]
)
def test_every_welded_command_s_beta_keeps_the_rest_of_the_block(tmp_path, command):
    path = beam_with(
        tmp_path, "block.yaml", "allocation: !LimitQP {max_rate: [9, 9, 9, 1, 1, 1]}\n"
    )
    flags = ["--lcm-url", "memq://"] if command == "control" else []
    arguments = make_parser().parse_args(
        [command, "--scenario", str(path), "--beta", "0.6", "0.4", "--lam", "1", "0",
         *flags]
    )  # fmt: skip
    planned = plan_command(arguments, "hold" if command == "control" else None)
    for _, scenario in planned:
        allocation = scenario.allocation
        assert (allocation.beta, allocation.lam) == ([0.6, 0.4], [1.0, 0.0])
        assert allocation.max_rate == [9.0, 9.0, 9.0, 1.0, 1.0, 1.0]
        expected = ScriptedLimits if command == "capacity-drop" else ConfigurationLimits
        assert type(allocation.limits) is expected


@pytest.mark.parametrize(
    "command, strategy, limits",
    [
        ("hold", WeightedInverse, None),
        ("carry-beam", WeightedInverse, None),
        ("capacity-drop", DynamicNullSpace, ScriptedLimits),
    ],
)
def test_an_unset_allocation_is_the_command_s_default_and_recorded(
    command, strategy, limits
):
    ((_, scenario),) = plan_command(make_parser().parse_args([command]))
    assert type(scenario.allocation) is strategy
    assert scenario.allocation.beta == [0.5, 0.5]  # Proposition 1, filled in
    if limits is not None:
        assert type(scenario.allocation.limits) is limits
        changes = scenario.allocation.limits.limit_changes
        assert (changes[0].arm, changes[0].axis, changes[0].value) == (2, "f_z", 12.0)
    text = load_case_scenario(data=scenario_to_yaml(scenario))
    assert text.allocation == scenario.allocation  # what summary.json records


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["robots", "--lcm-url", "memq://", "--beta", "0.5", "0.5"], "--beta"),
        (["robots", "--lcm-url", "memq://", "--no-plots"], "--no-plots"),
        (["control", "--lcm-url", "memq://", "--no-html"], "--no-html"),
        (["stability", "--resume"], "--resume"),
        (["squeeze-box", "--beta", "0.5", "0.5"], "--beta"),
        (["robustness", "--log-period", "0.01"], "--log-period"),
    ],
)
def test_a_command_refuses_a_flag_it_does_not_honour(arguments, message):
    code, _, stderr = coopdrake(*arguments)
    assert code == 2 and f"unrecognized arguments: {message}" in stderr


def test_a_solver_that_fails_mid_run_fails_the_case_in_one_line(tmp_path, monkeypatch):
    from coopdrake.systems import limit_qp_allocator

    solve = limit_qp_allocator.LimitQPProgram.solve
    calls = []

    def failing_after_200(self, *arguments):
        calls.append(None)
        if len(calls) > 200:
            raise RuntimeError("LimitQP: the soft program failed too (kNumerical)")
        return solve(self, *arguments)

    monkeypatch.setattr(limit_qp_allocator.LimitQPProgram, "solve", failing_after_200)
    path = beam_with(tmp_path, "qp.yaml", "allocation: !LimitQP {}\n")
    result = coopdrake(
        "hold", "--scenario", path, "--duration", "0.5", "--out", tmp_path / "out",
        "--no-html", "--no-plots",
    )  # fmt: skip
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    (case,) = json.loads((tmp_path / "out/summary.json").read_text())["cases"]
    assert not case["passed"]
    # The allocator updates once per 1 ms step from t = 0: call 201 is at 0.2 s.
    assert case["error"] == (
        "the simulation stopped at t = 0.2 s: LimitQP: the soft program failed"
        " too (kNumerical)"
    )
    assert f"coopdrake: check failed: case hold: {case['error']}" in (
        result.stderr.splitlines()
    )


def test_limit_qp_carries_the_heavy_reach_out_without_a_solver_failure(tmp_path):
    # Clarabel failed here (kSolverSpecificError at its 1e-12 tolerances),
    # in steps where h_ref is inside every limit and the least move is none.
    text = (BEAM.parent / "plate_reach_out_heavy.yaml").read_text()
    head, _, rest = text.partition("allocation: !DynamicNullSpace")
    tail = rest[rest.index("\ncarry:") :]
    path = tmp_path / "heavy_limit_qp.yaml"
    path.write_text(
        head + "allocation: !LimitQP {limits: !ConfigurationLimits {}}" + tail
    )
    result = coopdrake(
        "hold", "--scenario", path, "--out", tmp_path / "out",
        "--no-html", "--no-plots",
    )  # fmt: skip
    assert result.returncode in (0, 1), result.stderr
    (case,) = json.loads((tmp_path / "out/summary.json").read_text())["cases"]
    assert "error" not in case
    assert case["checks"]["torque_clipped_fraction"]["value"] == 0.0


def test_joint_torque_limits_shrink_each_arm_s_box_by_one_factor(tmp_path):
    logs = {}
    for limits in ("!ConfigurationLimits {}", "!JointTorqueLimits {margin: 0.1}"):
        path = beam_with(
            tmp_path,
            "limits.yaml",
            f"allocation: !DynamicNullSpace {{limits: {limits}}}\n",
        )
        out = tmp_path / limits.split()[0][1:]
        result = coopdrake(
            "hold", "--scenario", path, "--duration", "0.3", "--out", out,
            "--no-html", "--no-plots",
        )  # fmt: skip
        assert result.returncode in (0, 1), result.stderr
        with np.load(out / "hold.npz") as log:
            logs[limits] = log["wrench_limits"].reshape(-1, 2, 6)
    per_axis, scaled = logs.values()
    ratio = scaled / per_axis
    # One factor per arm and sample, below 1, the same on every axis (to the
    # 1e-8 by which the two runs' arm states differ).
    np.testing.assert_allclose(ratio, ratio[:, :, :1].repeat(6, axis=2), rtol=1e-6)
    assert 0.0 < ratio.min() and ratio.max() < 1.0


def test_a_joint_torque_margin_outside_0_1_is_named(tmp_path):
    path = beam_with(
        tmp_path,
        "bad.yaml",
        "allocation: !DynamicNullSpace {limits: !JointTorqueLimits {margin: 1.0}}\n",
    )
    result = coopdrake("hold", "--scenario", path, "--out", tmp_path / "out")
    assert result.returncode == 2
    assert "allocation.limits.margin must be in [0, 1)" in result.stderr
    assert result.stderr.strip().count("\n") == 0
