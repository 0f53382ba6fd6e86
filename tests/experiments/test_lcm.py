"""The stack over LCM in one process: messages, the lockstep loop on
memq://, the control process's safety and its bad input."""

import functools
import json
import re
import socket
import time

import numpy as np
import pytest

from coopdrake.diagrams.scenario import ArmConfig, WeightedInverse
from coopdrake.experiments.case_kinds import WELDED
from coopdrake.experiments.interrupts import NEVER
from coopdrake.experiments.lcm_bus import Bus
from coopdrake.experiments.lcm_commands import run_lockstep
from coopdrake.experiments.lcm_control import ControlLoop, command_until, wait_for_arms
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
)
from coopdrake.experiments.lcm_robots import RobotsLoop
from coopdrake.experiments.lcm_safety import (
    ForeignCommandError,
    SafetyLimits,
    StaleStatusError,
    StatusClockError,
    Tracking,
    TrackingError,
    UnsafeCommandError,
    quaternion_angle,
)
from coopdrake.experiments.runner import (
    CaseResult,
    record_run,
    simulate_case,
    summarize,
)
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
    bus = Bus("memq://")
    robots = RobotsLoop(scenario, bus)
    control = ControlLoop(scenario, bus, limits=SafetyLimits(status_timeout=0.05))
    robots.publish_status()
    bus.handle()
    assert control.cycle()
    return bus, robots, control


class GiveUp:
    """A stop request once the wall clock passes ``at`` (s)."""

    def __init__(self, at: float):
        self._at = at

    @property
    def requested(self):
        return "SIGINT" if time.perf_counter() > self._at else None


def test_a_status_older_than_the_limit_stops_commanding():
    lcm, robots, control = after_one_cycle()
    sent = control.commands_sent
    with pytest.raises(StaleStatusError, match="arm1: newest status") as stale:
        give_up = time.perf_counter() + 2.0
        command_until(control, 1.0, GiveUp(give_up))
    age = float(str(stale.value).split("newest status ")[1].split(" s old")[0])
    assert 0.05 <= age < 1.0  # checked every loop; a loaded machine may lag
    assert control.commands_sent == sent  # nothing sent once stale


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
    bus = Bus("memq://")
    robots = RobotsLoop(scenario, bus)
    robots.publish_status()
    for step in range(200):
        torques = [np.nan] * 7 if step % 2 else [1.0] * 6  # NaN, or too few
        bus.publish("IIWA_COMMAND_arm1", encode_command("iiwa", step, torques, [0] * 7))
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
    bus, robots, control = after_one_cycle()
    sent = control.commands_sent
    q, v = np.zeros(7), np.full(7, np.nan)  # a driver's broken velocity estimate
    for channel in ("IIWA_STATUS_arm1", "IIWA_STATUS_arm2"):
        bus.publish(channel, encode_status("iiwa", 1000, q, v, np.zeros(7)))
    bus.handle()
    with pytest.raises(UnsafeCommandError, match="arm1: status or F/T reading not"):
        control.cycle()
    assert control.commands_sent == sent


def test_a_command_that_comes_out_not_finite_is_not_sent(monkeypatch):
    bus, robots, control = after_one_cycle()
    sent = control.commands_sent
    monkeypatch.setattr(control, "_command_ports", [_NanPort()] * 2)
    robots.step()
    bus.handle()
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
    bus = Bus("memq://")
    robots = RobotsLoop(scenario, bus)  # the simulated arms: a plant, IK
    for name in ("build_cooperative_plant", "solve_grasp_configuration"):
        monkeypatch.setattr(cooperative_plant, name, refuse)
    control = ControlLoop(scenario, bus)
    assert control.stack.cooperative is None
    robots.publish_status()
    bus.handle()
    assert control.cycle()
    # The postures the controllers hold are the first statuses' q (the
    # robots' q0, the arms' grasp configurations), not the placeholders.
    context = control._simulator.get_context()
    for channel, controller in zip(
        control.channels, control.stack.control.controllers, strict=True
    ):
        _, q, _ = control.inbox.value[channel.status]
        own = controller.GetMyContextFromRoot(context)
        np.testing.assert_array_equal(own.get_numeric_parameter(0).value(), q)
        assert np.abs(q).max() > 0.1


def test_garbage_on_every_channel_is_counted_and_dropped():
    bus, robots, control = after_one_cycle()
    for channel in ("IIWA_STATUS_arm1", "FT_arm2", "IIWA_COMMAND_arm1"):
        for _ in range(3):
            bus.publish(channel, b"\x00not an lcm message")
    robots.step()
    bus.handle()
    control.check_messages()  # nothing raised
    assert control.cycle()
    rejected = control.rejected_messages()
    assert (rejected["IIWA_STATUS_arm1"], rejected["FT_arm2"]) == (3, 3)
    assert rejected["IIWA_COMMAND_arm1"] == 3 and rejected["IIWA_STATUS_arm2"] == 0
    assert robots.summary_fields()["rejected_messages"]["IIWA_COMMAND_arm1"] == 3


@pytest.mark.parametrize(
    "step_us, message",
    [
        (10**10, "arm1: status clock stepped by 10000 s (allowed: 0 to 0.051 s"),
        (-1000, "arm1: status clock stepped by -0.001 s"),
        (51_001, "stepped by 0.051001 s"),
    ],
)
def test_a_status_clock_that_jumps_or_goes_back_stops_commanding(step_us, message):
    bus, robots, control = after_one_cycle()  # arm1's last status: utime 0
    q, v = np.zeros(7), np.zeros(7)
    sent = control.commands_sent
    bus.publish("IIWA_STATUS_arm1", encode_status("iiwa", step_us, q, v, q))
    bus.handle()
    with pytest.raises(StatusClockError, match=re.escape(message)):
        control.check_messages()
    assert control.commands_sent == sent
    assert control.time == 0.0  # no AdvanceTo over the jump


def test_a_status_clock_step_at_its_limit_and_a_repeat_are_taken():
    bus, robots, control = after_one_cycle()
    status = control.inbox.value["IIWA_STATUS_arm1"]
    for utime in (0, 51_000):  # a repeat (not new), then period + timeout
        bus.publish(
            "IIWA_STATUS_arm1", encode_status("iiwa", utime, *status[1:], status[1])
        )
    bus.handle()
    control.check_messages()
    assert control.inbox.count["IIWA_STATUS_arm1"] == 2  # the first and 51 ms


def test_a_command_this_process_did_not_send_stops_it():
    bus, robots, control = after_one_cycle()
    robots.step()
    bus.handle()
    control.check_messages()  # its own commands, heard back
    bus.publish("IIWA_COMMAND_arm2", encode_command("iiwa", 5, [1.0] * 7, [0.0] * 7))
    bus.handle()
    with pytest.raises(ForeignCommandError, match="1 command.s. on IIWA_COMMAND_arm2"):
        control.check_messages()


def test_the_robots_refuse_torques_beyond_the_effort_limits_and_hold():
    scenario = hold(0.2)
    bus = Bus("memq://")
    robots = RobotsLoop(scenario, bus)
    plant = robots.stack.cooperative.arms[0].controller_plant
    limits = plant.GetEffortUpperLimits()
    robots.publish_status()
    for step in range(200):
        torques = limits * (1.0 + 1e-3) if step % 2 else [1e4] * 7
        bus.publish("IIWA_COMMAND_arm1", encode_command("iiwa", step, torques, [0] * 7))
        robots.step()
    fields = robots.summary_fields()
    assert fields["rejected_commands"] == {"arm1": 200, "arm2": 0}
    p_WO = robots.log()["object.state"][:, 4:7]
    assert np.abs(p_WO - p_WO[0]).max() < 1e-4


def test_the_tracking_stops_at_the_edges_of_their_limits():
    limits = SafetyLimits(max_position_error_m=0.05, max_rotation_error_rad=0.3)
    tracking = Tracking(limits, ["left", "right"])
    tracking.check_pose("left's tool", 0.05, 0.3)  # at the limits: goes on
    for position, rotation in ((0.0501, 0.0), (0.0, 0.3001), (np.nan, 0.0)):
        with pytest.raises(TrackingError, match="left's tool is"):
            tracking.check_pose("left's tool", position, rotation)
    for time_s in (0.0, 0.05, 0.1):  # clipped from 0 s: 0.1 s is allowed
        tracking.check_clipping(1, True, time_s)
    tracking.check_clipping(0, True, 0.1)  # the other arm's own clock
    with pytest.raises(TrackingError, match="right: clipped at its effort limits"):
        tracking.check_clipping(1, True, 0.1001)
    tracking.check_clipping(1, False, 0.2)
    tracking.check_clipping(1, True, 0.25)  # unclipped in between: from 0.25 s


def test_quaternion_angle_is_the_rotation_between_two_orientations():
    half = np.r_[np.cos(0.35), np.sin(0.35), 0.0, 0.0]  # 0.7 rad about x
    assert quaternion_angle(half, np.r_[1.0, 0, 0, 0]) == pytest.approx(0.7)
    assert quaternion_angle(half, -half) == pytest.approx(0.0, abs=1e-7)


def test_robots_that_cannot_reach_the_bus_exit_2_and_write_nothing(tmp_path):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # nothing listens there once closed
    for url, message in (
        (f"tcpq://127.0.0.1:{port}", f"no LCM hub answers at 127.0.0.1:{port}"),
        ("tcpq://no-such-host.invalid:7700", "cannot resolve 'no-such-host.invalid'"),
    ):
        code, _, err = coopdrake("robots", "--lcm-url", url, "--out", tmp_path / "o")
        assert code == 2 and message in err
        assert not (tmp_path / "o").exists()


def test_control_removes_nothing_of_an_earlier_run_until_it_commands(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"files": ["control.npz"]}\n')
    (out / "control.npz").write_bytes(b"an earlier run's log")
    code, out_text, err = coopdrake(
        "control", "--lcm-url", "memq://", "--startup-timeout", 0.2, "--out", out
    )
    assert code == 2 and "no status within 0.2 s" in err
    assert (out / "control.npz").read_bytes() == b"an earlier run's log"
    assert "waiting for 2 arms on memq://" in out_text


# The loop's conditions, each at the value where it turns (the issue of
# tests that can fail: a condition inverted or a constant changed fails one).


class ManualClock:
    """A wall clock that moves only when told (``now``, s)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def publish_status(bus, control, arm: int, utime: int, *, q=None, v=None, wrench=None):
    """Arm ``arm`` (0-based) of ``control`` reports: its last q, v and F/T
    reading unless given, at ``utime`` (us)."""
    c = control.channels[arm]
    _, q_last, v_last = control.inbox.value[c.status]
    q = q_last if q is None else q
    v = v_last if v is None else v
    bus.publish(c.status, encode_status(c.messages, utime, q, v, np.zeros(len(q))))
    wrench = control.inbox.value[c.wrench] if wrench is None else wrench
    bus.publish(c.wrench, encode_wrench(utime, wrench))


def lockstep_start(clock=time.perf_counter):
    """(bus, control) on memq:// after a first cycle on the robots' first
    statuses (both arms at utime 0)."""
    scenario = hold(1.0)
    bus = Bus("memq://")
    robots = RobotsLoop(scenario, bus)
    control = ControlLoop(scenario, bus, limits=SafetyLimits(0.05), clock=clock)
    robots.publish_status()
    bus.handle()
    assert control.cycle()
    return bus, control


def test_a_cycle_waits_for_a_new_status_from_every_arm():
    bus, control = lockstep_start()
    sent = control.commands_sent
    publish_status(bus, control, 1, 1000)  # arm2 only
    bus.handle()
    assert not control.cycle() and control.commands_sent == sent
    publish_status(bus, control, 0, 1000)
    bus.handle()
    assert control.cycle() and control.commands_sent == sent + 2


def test_the_control_clock_is_the_newest_arm_s_when_the_arms_differ():
    bus, control = lockstep_start()
    publish_status(bus, control, 1, 3000)  # arm2 ahead, arriving first
    publish_status(bus, control, 0, 1000)
    bus.handle()
    assert control.cycle()
    assert control.time == pytest.approx(0.003, abs=1e-12)
    # Each arm's clock is its own: arm1 at 2 ms (behind arm2) is in order.
    publish_status(bus, control, 0, 2000)
    publish_status(bus, control, 1, 4000)
    bus.handle()
    control.check_messages()
    assert control.cycle() and control.time == pytest.approx(0.004, abs=1e-12)


def test_statuses_out_of_order_stop_commanding_at_the_older_one():
    bus, control = lockstep_start()
    publish_status(bus, control, 1, 2000)
    publish_status(bus, control, 1, 1000)  # sent before, delivered after
    bus.handle()
    with pytest.raises(
        StatusClockError, match=r"arm2: status clock stepped by -0.001 s"
    ):
        control.check_messages()


@pytest.mark.parametrize(
    "field, index",
    [("q", 6), ("v", 0), ("wrench", 4)],  # one value of one message of arm2
)
def test_one_non_finite_value_of_one_arm_stops_that_cycle(field, index):
    bus, control = lockstep_start()
    sent = control.commands_sent
    c = control.channels[1]
    _, q, v = control.inbox.value[c.status]
    values = {
        "q": q.copy(),
        "v": v.copy(),
        "wrench": control.inbox.value[c.wrench].copy(),
    }
    values[field][index] = np.nan if field != "wrench" else np.inf
    publish_status(bus, control, 0, 1000)
    publish_status(bus, control, 1, 1000, **values)
    bus.handle()
    with pytest.raises(
        UnsafeCommandError, match=r"^arm2: status or F/T reading not finite"
    ):
        control.cycle()
    assert control.commands_sent == sent


def test_one_arm_late_while_the_other_is_fresh_is_stale_after_the_timeout():
    clock = ManualClock()
    bus, control = lockstep_start(clock)  # both arrived at 0 s
    clock.now = 0.04
    publish_status(bus, control, 0, 40_000)  # arm1 fresh, arm2 silent
    bus.handle()
    clock.now = 0.05
    assert control.stale_arms(0.05) == []  # arm2 exactly 0.05 s old
    clock.now = 0.05 + 1e-9
    assert [arm for arm, _ in control.stale_arms(0.05)] == ["arm2"]
    with pytest.raises(StaleStatusError, match=r"^arm2: newest status 0.050 s old"):
        command_until(control, 1.0, NEVER)


class ReportLater:
    """A stop request that never comes; each check moves ``clock`` on by
    10 ms and, once it passes ``at``, has ``report`` make arm2 report."""

    requested = None

    def __init__(self, report, clock, at: float):
        self.report, self.clock, self.at = report, clock, at
        self.reported = False

    def check(self):
        self.clock.now += 0.01
        if not self.reported and self.clock.now >= self.at:
            self.reported = True
            self.report(1)


def test_the_start_guard_counts_from_the_last_arm_to_report():
    bus, clock = Bus("memq://"), ManualClock()
    scenario = hold(1.0)
    control = ControlLoop(scenario, bus, clock=clock)
    robots_bus, captured = Bus("memq://"), {}  # the robots' first messages
    for c in control.channels:
        for channel in (c.status, c.wrench):
            robots_bus.subscribe(
                channel, functools.partial(captured.__setitem__, channel)
            )
    RobotsLoop(scenario, robots_bus).publish_status()
    robots_bus.handle()

    def report(arm: int):
        c = control.channels[arm]
        bus.publish(c.status, captured[c.status])
        bus.publish(c.wrench, captured[c.wrench])

    report(0)  # arm1 at once, arm2 0.2 s later
    wait_for_arms(
        control, timeout=5.0, guard=0.3, stop=ReportLater(report, clock, 0.2),
        clock=clock,
    )  # fmt: skip
    first = control.inbox.first
    assert first["IIWA_STATUS_arm2"] - first["IIWA_STATUS_arm1"] > 0.15
    assert 0.3 <= clock.now - first["IIWA_STATUS_arm2"] < 0.3 + 0.01 + 1e-9
    assert control.commands_sent == 0
    assert control.cycle() and control.commands_sent == 2  # a cycle could run


def test_the_default_start_guard_outlasts_kuka_driver_s_abort_window():
    from coopdrake.experiments.cli import make_parser

    arguments = make_parser().parse_args(["control", "--lcm-url", "memq://"])
    # kuka_driver aborts on a command within 0.25 s of its first status;
    # docs/hardware.md gives the guard as 0.5 s.
    assert arguments.start_guard == 0.5 > 0.25


def test_a_control_stopped_after_a_few_cycles_writes_its_log_plot_and_a_note(
    tmp_path,
):
    # On a loaded machine a safety stop can come after only a few cycles:
    # the summary then has no checks, and the plot must not need them.
    bus, control = lockstep_start()
    for utime in (1000, 2000):
        publish_status(bus, control, 0, utime)
        publish_status(bus, control, 1, utime)
        bus.handle()
        assert control.cycle()
    log = control.log()
    summary = summarize(WELDED, control.stack, log, name="control", wall_seconds=0.01)
    assert summary["checks"] == {} and not summary["passed"]
    assert summary["note"].startswith("no checks: the run ended after")
    record_run("control", control.stack, CaseResult("control", summary, log), tmp_path)
    assert (tmp_path / "control.png").stat().st_size > 1000
    assert (tmp_path / "control.npz").exists()
