"""Three heterogeneous arms hold and carry a plate; dynamic allocation from
each arm's configuration-dependent payload limits in the loop."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from coopdrake.diagrams.scenario import ConfigurationLimits, DynamicNullSpace
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import load_case_scenario
from coopdrake.systems.payload_limits import payload_capacity
from tests.cases import planned
from tests.commands import coopdrake
from tests.oracles import capacity_by_inverse_dynamics

SCENARIOS = Path(__file__).resolve().parents[2] / "examples/scenarios"
PLATE = SCENARIOS / "plate_three_arms.yaml"
REACH_OUT = SCENARIOS / "plate_reach_out.yaml"


def test_the_plate_hold_meets_its_acceptance(tmp_path):
    result = coopdrake(
        "hold", "--scenario", PLATE, "--duration", 1.5, "--out", tmp_path, "--no-html",
        "--no-plots",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "summary.json").read_text())["cases"]
    assert case["beta"] == pytest.approx([1 / 3] * 3, abs=1e-9)  # zero offset
    for arm in case["arms"]:
        error = np.abs(np.subtract(arm["measured"], arm["desired"]))
        assert error[:3].max() <= 0.5 and error[3:].max() <= 0.05
        assert arm["desired"][2] == pytest.approx(4.0 * 9.81 / 3, rel=1e-9)
    assert case["max_grasp_residual"] <= 1e-9
    assert case["object_position_error_m"] <= 1e-3
    assert case["internal_wrench"]["force_norm_N"] <= 0.05
    assert len(case["internal_wrench"]["grasp_line_tensions_N"]) == 3
    # The grasp frames face three ways: R_OT is not the identity.
    scenario = load_case_scenario(data=case["scenario"])
    assert {arm.model.rsplit("/", 1)[1] for arm in scenario.arms} == {
        "arm7.sdf",
        "arm7_light.sdf",
    }


def with_configuration_limits(scenario, duration=1.5):
    config = DynamicNullSpace(K=100.0, epsilon=0.05, limits=ConfigurationLimits())
    return planned(dataclasses.replace(scenario, duration=duration, allocation=config))


@pytest.fixture(scope="module")
def configuration_limited():
    plate = load_case_scenario(PLATE)
    return simulate_case(with_configuration_limits(plate), name="c")


def test_the_logged_limits_are_each_arm_s_capacity_in_the_object_frame(
    configuration_limited,
):
    stack, result = configuration_limited
    log = result.log
    for index, arm in enumerate(stack.cooperative.arms):
        plant = stack.believed.controller_arms[index].plant
        context = plant.CreateDefaultContext()
        tool = plant.GetFrameByName("tool")
        world = plant.world_frame()
        R_OT = stack.believed.X_OGs[index].rotation().matrix()
        assert np.abs(R_OT - np.eye(3)).max() > 0.5  # turned about z
        for sample in (0, len(log["time"]) // 2, -1):
            plant.SetPositionsAndVelocities(context, log[f"{arm.name}.state"][sample])
            J = plant.CalcJacobianSpatialVelocity(
                context, JacobianWrtVariable.kV, tool, np.zeros(3), world, world
            )
            R_OW = R_OT @ tool.CalcRotationMatrixInWorld(context).matrix().T
            J_O = np.vstack((R_OW @ J[3:], R_OW @ J[:3]))
            q = log[f"{arm.name}.state"][sample][: plant.num_positions()]
            expected = capacity_by_inverse_dynamics(
                plant, tool, q, RotationMatrix(R_OT)
            )
            logged = log["wrench_limits"][sample, 6 * index : 6 * index + 6]
            np.testing.assert_allclose(logged, np.minimum(expected, 1e4), rtol=1e-9)
            # Less f_z than the whole effort would carry: the arm's weight
            # takes its part of the joints that lift.
            whole = payload_capacity(J_O, plant.GetEffortUpperLimits())
            assert logged[2] < whole[2] - 1.0


def test_the_allocator_moves_load_off_the_weaker_arm(configuration_limited):
    stack, result = configuration_limited
    summary = result.summary
    assert summary["passed"], summary["checks"]
    f_z = [arm["desired"][2] for arm in summary["arms"]]
    limits = result.log["wrench_limits"][-1].reshape(3, 6)[:, 2]
    weakest = int(np.argmin(limits))
    assert stack.cooperative.arms[weakest].name == "arm3"  # the light arm
    assert f_z[weakest] < 4.0 * 9.81 / 3 - 2.0  # well below its static third
    assert sum(f_z) == pytest.approx(4.0 * 9.81, rel=1e-9)


def test_swapping_two_arms_models_changes_the_allocation(configuration_limited):
    _, result = configuration_limited
    scenario = load_case_scenario(PLATE)
    first, last = scenario.arms[0], scenario.arms[2]
    first.model, last.model = last.model, first.model
    first.q_nominal, last.q_nominal = last.q_nominal, first.q_nominal
    _, swapped = simulate_case(with_configuration_limits(scenario), name="s")
    before = [arm["desired"][2] for arm in result.summary["arms"]]
    after = [arm["desired"][2] for arm in swapped.summary["arms"]]
    assert after[0] < before[0] - 2.0 and after[2] > before[2] + 2.0
    assert after[0] == pytest.approx(before[2], abs=0.1)  # the light arm's share


@pytest.fixture(scope="module")
def reach_out(tmp_path_factory):
    """``coopdrake carry`` of plate_reach_out.yaml: arm3 (shoulder derated)
    stretches as the plate moves 0.4 m away from it over 1-5 s."""
    out = tmp_path_factory.mktemp("reach_out")
    result = coopdrake("carry", "--scenario", REACH_OUT, "--out", out, "--no-html")
    return result, out


def test_the_reach_out_carry_passes_its_checks(reach_out):
    result, out = reach_out
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((out / "summary.json").read_text())["cases"]
    checks = case["checks"]
    assert checks["allocated_limit_ratio"]["passed"]  # (1 + eps) hbar, settled
    assert checks["lyapunov_rise"]["value"] == 0.0
    assert checks["arm3.f_z_share_rise_while_weakening"]["value"] == 0.0
    assert case["max_grasp_residual"] <= 1e-9
    assert (out / "carry_shares.png").stat().st_size > 10_000


def test_arm3_loses_half_its_f_z_capacity_and_sheds_load(reach_out):
    _, out = reach_out
    log = np.load(out / "carry.npz")
    times = log["time"]
    start = np.searchsorted(times, 1.0 - 1e-9)  # the carry starts at 1 s
    limits = log["wrench_limits"][:, 2::6]
    ratio = limits[-1] / limits[start]
    assert ratio[2] <= 0.5  # arm3: shoulder-bound, 342 -> 90 N after gravity
    assert np.abs(ratio[:2] - 1.0).max() <= 0.02  # arm1, arm2 keep theirs
    f_z = log["arm_wrenches"][:, 2::6]
    shares = f_z / f_z.sum(axis=1, keepdims=True)
    assert shares[-1, 2] <= shares[start, 2] - 0.1  # 0.40 -> 0.26
    # Settled before the carry: the allocation at 1 s is the allocator's
    # equilibrium for the start limits, not the zero-offset third.
    assert abs(shares[start, 2] - shares[start - 10, 2]) <= 2e-3
    assert abs(shares[start, 2] - 1 / 3) >= 0.05


def png_size(path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's header."""
    header = Path(path).read_bytes()[16:24]
    return int.from_bytes(header[:4], "big"), int.from_bytes(header[4:], "big")


def test_the_plate_carry_runs_with_one_plot_column_per_arm(tmp_path):
    # The default 5 s: the wrench checks average 1 s once settled (a 4 s run
    # still settles in its last second: arm1's t_x is 0.09 N·m off, exit 1).
    result = coopdrake("carry", "--scenario", PLATE, "--out", tmp_path, "--no-html")
    assert result.returncode == 0, result.stderr
    (case,) = json.loads((tmp_path / "summary.json").read_text())["cases"]
    assert case["object_position_error_m"] <= 5e-3
    assert case["max_grasp_residual"] <= 1e-9
    scenario = load_case_scenario(data=case["scenario"])
    assert scenario.carry is not None and np.any(scenario.carry.displacement)
    # plot_case draws 5 inches per arm column at 110 dpi.
    width, _ = png_size(tmp_path / "carry.png")
    assert width == pytest.approx(3 * 5 * 110, abs=5)
