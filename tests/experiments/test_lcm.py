"""The stack over LCM in one process: messages, the lockstep loop on
memq://, the control process's safety and its bad input."""

import json
import time

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from coopdrake.diagrams.scenario import ArmConfig, WeightedInverse
from coopdrake.experiments.lcm_commands import run_lockstep
from coopdrake.experiments.lcm_control import (
    ControlLoop,
    StaleStatusError,
    UnsafeCommandError,
    command_until,
    wait_for_arms,
)
from coopdrake.experiments.lcm_messages import (
    PANDA_TORQUE_MODE,
    arm_channels,
    check_lcm_url,
    decode_command,
    decode_status,
    decode_wrench,
    encode_command,
    encode_status,
    encode_wrench,
    handle_messages,
)
from coopdrake.experiments.lcm_robots import RobotsLoop
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import CaseScenario, DriverConfig
from tests.cases import planned
from tests.commands import coopdrake

#: hold-beam's case 2 (beta = lambda = (0.7, 0.3)).
CASE_2 = CaseScenario(
    allocation=WeightedInverse(beta=[0.7, 0.3], lam=[0.7, 0.3]), duration=2.0
)


def hold(duration: float) -> CaseScenario:
    """The Sec. V hold of ``duration`` s, planned (resolved)."""
    return planned(every={"duration": duration})


@pytest.mark.parametrize("messages", ["iiwa", "panda"])
def test_status_and_command_messages_round_trip(messages):
    q, v, tau = np.arange(7) * 0.1, np.arange(7) * -0.2, np.arange(7) * 1.5
    utime, q_read, v_read = decode_status(
        messages, encode_status(messages, 42, q, v, tau)
    )
    assert utime == 42
    np.testing.assert_array_equal(q_read, q)
    np.testing.assert_array_equal(v_read, v)
    utime, torque = decode_command(messages, encode_command(messages, 7, tau, q))
    assert utime == 7
    np.testing.assert_array_equal(torque, tau)
    wrench = np.array([1.0, -2.0, 3.5, 0.1, -0.2, 0.3])
    np.testing.assert_array_equal(decode_wrench(encode_wrench(5, wrench)), wrench)


def test_the_commands_are_torque_mode_commands():
    from drake import lcmt_iiwa_command, lcmt_panda_command

    q = [0.5] * 7
    iiwa = lcmt_iiwa_command.decode(encode_command("iiwa", 1, [2.0] * 7, q))
    # kuka_driver reads 7 positions beside the torques in FRI's torque mode.
    assert iiwa.num_joints == 7 and list(iiwa.joint_position) == q
    assert iiwa.num_torques == 7 and list(iiwa.joint_torque) == [2.0] * 7
    panda = lcmt_panda_command.decode(encode_command("panda", 1, [2.0] * 7, q))
    assert panda.control_mode_expected == PANDA_TORQUE_MODE
    assert panda.num_joint_position == 0 and panda.num_joint_torque == 7


def test_every_arm_gets_its_default_channels_or_its_driver_entry():
    arms = [ArmConfig(name="left"), ArmConfig(name="right"), ArmConfig(name="third")]
    drivers = {
        "right": DriverConfig(messages="panda"),
        "third": DriverConfig(command_channel="CMD_3"),
    }
    channels = arm_channels(CaseScenario(arms=arms, drivers=drivers))
    assert [(c.status, c.command, c.wrench) for c in channels] == [
        ("IIWA_STATUS_left", "IIWA_COMMAND_left", "FT_left"),
        ("PANDA_STATUS_right", "PANDA_COMMAND_right", "FT_right"),
        ("IIWA_STATUS_third", "CMD_3", "FT_third"),
    ]


@pytest.mark.parametrize("url", ["memq://", "tcpq://127.0.0.1:7711", "tcpq://hub:1"])
def test_lcm_urls_that_name_a_bus_are_taken(url):
    assert check_lcm_url(url) == url


@pytest.fixture(scope="module")
def lockstep():
    scenario = planned(CASE_2)
    control, robots = run_lockstep(scenario)
    _, wired = simulate_case(scenario, name="wired")
    return control, robots, wired.log


def test_over_memq_the_wrenches_equal_the_directly_wired_stacks(lockstep):
    control, robots, wired = lockstep
    lcm_log = control.log()
    samples = len(lcm_log["time"])
    np.testing.assert_array_equal(lcm_log["time"], wired["time"][:samples])
    for arm in ("arm1", "arm2"):
        difference = np.abs(
            lcm_log[f"{arm}.measured_wrench"]
            - wired[f"{arm}.measured_wrench"][:samples]
        )
        assert difference[:, :3].max() < 0.05  # N
        assert difference[:, 3:].max() < 0.005  # N·m
    p_WO = robots.log()["object.state"][:, 4:7]
    assert np.abs(p_WO - wired["object.state"][:samples, 4:7]).max() < 5e-4  # m
    # No step of delay: every plant step was driven by that step's command.
    assert robots.summary_fields()["commanded_fraction"] == {"arm1": 1.0, "arm2": 1.0}


def test_the_object_state_from_the_kinematics_is_the_plants(lockstep):
    control, _, wired = lockstep
    estimated = control.log()["object.state"]
    true = wired["object.state"][: len(estimated)]
    assert np.abs(estimated[:, 4:7] - true[:, 4:7]).max() < 1e-5  # m
    assert np.abs(estimated[:, 10:] - true[:, 10:]).max() < 1e-3  # m/s


def test_the_control_process_summary_passes_the_hold_checks(tmp_path, lockstep):
    from coopdrake.experiments.case_kinds import WELDED
    from coopdrake.experiments.runner import summarize

    control, _, _ = lockstep
    summary = summarize(WELDED, control.stack, control.log(), name="c", wall_seconds=1)
    assert summary["passed"], summary["checks"]
    assert summary["object_position_error_m"] < 1e-3


def test_a_dry_run_sends_nothing_and_the_robots_hold_the_object():
    control, robots = run_lockstep(hold(0.5), dry_run=True)
    assert control.commands_sent == 0 and len(control.cycle_times.seconds) == 500
    assert robots.summary_fields()["commanded_fraction"] == {"arm1": 0.0, "arm2": 0.0}
    p_WO = robots.log()["object.state"][:, 4:7]
    assert np.abs(p_WO - p_WO[0]).max() < 1e-4  # m


def test_when_commands_stop_the_robots_hold_where_they_were():
    control, robots = run_lockstep(hold(0.3))
    p_stop = robots.log()["object.state"][-1, 4:7]
    for _ in range(300):  # 0.3 s without commands
        robots.step()
    p_WO = robots.log()["object.state"][:, 4:7]
    assert robots.summary_fields()["commanded_fraction"]["arm1"] < 0.55
    assert np.abs(p_WO[-1] - p_stop).max() < 1e-3  # m


def after_one_cycle():
    """(bus, robots, control) on memq:// after the controller's first cycle."""
    scenario = hold(1.0)
    lcm = DrakeLcm("memq://")
    robots = RobotsLoop(scenario, lcm)
    control = ControlLoop(scenario, lcm)
    robots.publish_status()
    handle_messages(lcm)
    assert control.cycle()
    return lcm, robots, control


def test_a_status_older_than_the_limit_stops_commanding():
    lcm, robots, control = after_one_cycle()
    sent = control.commands_sent
    with pytest.raises(StaleStatusError, match="arm1: newest status") as stale:
        give_up = time.perf_counter() + 2.0
        command_until(control, lcm, 1.0, 0.05, lambda: time.perf_counter() > give_up)
    age = float(str(stale.value).split("newest status ")[1].split(" s old")[0])
    assert 0.05 <= age < 1.0  # checked every loop; a loaded machine may lag
    assert control.commands_sent == sent  # nothing sent once stale


def test_the_first_command_waits_for_the_start_guard():
    scenario = hold(1.0)
    lcm = DrakeLcm("memq://")
    now = [0.0]

    def clock():  # 10 ms per reading
        now[0] += 0.01
        return now[0]

    robots = RobotsLoop(scenario, lcm)
    control = ControlLoop(scenario, lcm, clock=clock)
    robots.publish_status()
    wait_for_arms(control, lcm, timeout=5.0, guard=0.3, clock=clock)
    assert 0.3 <= now[0] - min(control.inbox.first.values()) < 0.4
    assert control.commands_sent == 0


def test_control_without_robots_exits_2_naming_the_silent_arms(capsys, tmp_path):
    code, out, err = coopdrake(
        "control", "--lcm-url", "memq://", "--startup-timeout", 0.2,
        "--out", tmp_path,
    )  # fmt: skip
    assert code == 2 and "commanding" not in out
    (line,) = err.splitlines()
    assert "no status within 0.2 s from arm1 (on IIWA_STATUS_arm1" in line
    assert "arm2 (on IIWA_STATUS_arm2 and FT_arm2)" in line


@pytest.mark.parametrize(
    "scenario_text, arguments, message",
    [
        (
            "arms:\n- {name: a, driver: {messages: ur5}}\n- {name: b}\n",
            [],
            "drivers.a.messages must be one of iiwa, panda",
        ),
        (
            "",
            ["--lcm-url", "tcpq://127.0.0.1"],
            "--lcm-url 'tcpq://127.0.0.1': expected memq://, tcpq://HOST:PORT",
        ),
        (
            "",
            ["--lcm-url", "tcpq://127.0.0.1:99999"],
            "the port must be 1 to 65535",
        ),
        (
            "arms:\n- {name: a, driver: {wrench_channel: FT}}\n"
            "- {name: b, driver: {wrench_channel: FT}}\n",
            [],
            "channel 'FT' is used by a and b: each arm needs its own channels",
        ),
    ],
)
@pytest.mark.parametrize("command", ["control", "robots"])
def test_bad_lcm_input_exits_2_with_one_line(
    capsys, tmp_path, command, scenario_text, arguments, message
):
    path = tmp_path / "scenario.yaml"
    path.write_text(scenario_text or "{}\n")
    arguments = arguments or ["--lcm-url", "memq://"]
    code, out, err = coopdrake(
        command, "--scenario", path, *arguments, "--out", tmp_path / "out"
    )
    assert code == 2 and out == ""
    (line,) = err.splitlines()
    assert message in line
    assert not (tmp_path / "out").exists()


def test_robots_alone_write_the_simulated_format(capsys, tmp_path):
    code, out, err = coopdrake(
        "robots", "--lcm-url", "memq://", "--duration", 0.2, "--no-html",
        "--out", tmp_path,
    )  # fmt: skip
    assert code == 0, err
    assert "simulating 2 arms" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    (case,) = summary["cases"]
    assert case["passed"] and case["commanded_fraction"] == {"arm1": 0.0, "arm2": 0.0}
    assert case["object_displacement_m"] < 1e-4
    with np.load(tmp_path / "robots.npz") as data:
        columns = json.loads(data["columns"].item())
        assert columns["arm1.wrist_wrench"][0] == "f_x (N, at T, in T)"
        assert data["object__state"].shape == (len(data["time"]), 13)
        assert len(data["time"]) >= 20


def test_the_robots_refuse_a_command_that_is_not_finite_and_hold():
    scenario = hold(0.2)
    lcm = DrakeLcm("memq://")
    robots = RobotsLoop(scenario, lcm)
    robots.publish_status()
    for step in range(200):
        torques = [np.nan] * 7 if step % 2 else [1.0] * 6  # NaN, or too few
        lcm.Publish("IIWA_COMMAND_arm1", encode_command("iiwa", step, torques, [0] * 7))
        robots.step()
    fields = robots.summary_fields()
    assert fields["rejected_commands"] == {"arm1": 200, "arm2": 0}
    assert fields["commanded_fraction"]["arm1"] == 0.0
    p_WO = robots.log()["object.state"][:, 4:7]
    assert np.isfinite(p_WO).all() and np.abs(p_WO - p_WO[0]).max() < 1e-4


def test_robots_whose_log_is_not_finite_exit_1(capsys, tmp_path, monkeypatch):
    log = RobotsLoop.log

    def with_a_nan(loop):
        samples = log(loop)
        samples["object.state"] = samples["object.state"].copy()
        samples["object.state"][-1, 4] = np.nan
        return samples

    monkeypatch.setattr(RobotsLoop, "log", with_a_nan)
    code, _, err = coopdrake(
        "robots", "--lcm-url", "memq://", "--duration", 0.2, "--no-html",
        "--out", tmp_path,
    )  # fmt: skip
    assert code == 1
    assert "check failed: case robots: finite = 1 (limit 0)" in err
    assert not json.loads((tmp_path / "summary.json").read_text())["passed"]


def test_a_status_that_makes_a_command_not_finite_stops_commanding():
    lcm, robots, control = after_one_cycle()
    sent = control.commands_sent
    q, v = np.zeros(7), np.full(7, np.nan)  # a driver's broken velocity estimate
    for channel in ("IIWA_STATUS_arm1", "IIWA_STATUS_arm2"):
        lcm.Publish(channel, encode_status("iiwa", 1000, q, v, np.zeros(7)))
    handle_messages(lcm)
    with pytest.raises(UnsafeCommandError, match="arm1: status or F/T reading not"):
        control.cycle()
    assert control.commands_sent == sent


def test_a_command_that_comes_out_not_finite_is_not_sent(monkeypatch):
    lcm, robots, control = after_one_cycle()
    sent = control.commands_sent
    monkeypatch.setattr(control, "_command_ports", [_NanPort()] * 2)
    robots.step()
    handle_messages(lcm)
    with pytest.raises(UnsafeCommandError, match="arm1: command not finite"):
        control.cycle()
    assert control.commands_sent == sent


class _NanPort:
    def Eval(self, context):
        return np.full(7, np.nan)


def test_the_control_side_builds_no_plant_and_solves_no_ik(monkeypatch):
    from coopdrake.diagrams import cooperative_plant

    def refuse(*arguments, **keywords):
        raise AssertionError("the control process built a plant or solved an IK")

    scenario = hold(1.0)
    lcm = DrakeLcm("memq://")
    robots = RobotsLoop(scenario, lcm)  # the simulated arms: a plant, IK
    for name in ("build_cooperative_plant", "solve_grasp_configuration"):
        monkeypatch.setattr(cooperative_plant, name, refuse)
    control = ControlLoop(scenario, lcm)
    assert control.stack.cooperative is None
    robots.publish_status()
    handle_messages(lcm)
    assert control.cycle()
    # The postures the controllers hold are the first statuses' q (the
    # robots' q0, the arms' grasp configurations), not the placeholders.
    context = control._simulator.get_context()
    for channel, controller in zip(
        control.channels, control.stack.control.controllers, strict=True
    ):
        _, q, _ = decode_status("iiwa", control.inbox.data[channel.status])
        own = controller.GetMyContextFromRoot(context)
        np.testing.assert_array_equal(own.get_numeric_parameter(0).value(), q)
        assert np.abs(q).max() > 0.1
