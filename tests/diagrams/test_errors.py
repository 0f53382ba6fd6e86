"""Errors in the loop: physics predictions for calibration errors, sensor
bias and noise, and the robustness command."""

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams.cooperative_plant import (
    build_cooperative_plant,
    make_controller_arms,
)
from coopdrake.diagrams.cooperative_stack import build_cooperative_stack
from coopdrake.diagrams.errors import believed_model, rotation_from_vector
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import (
    ArmErrorsConfig,
    ErrorsConfig,
    WeightedInverse,
    load_scenario,
)
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import CaseScenario
from coopdrake.systems.static_allocation import allocate_wrench
from tests.cases import planned
from tests.commands import coopdrake

ROOT = Path(__file__).resolve().parents[2]
K = 1500.0  # N/m, each arm's translational impedance along every axis
K_ROTATION = 60.0  # N·m/rad
GRASP_HALF_SPAN = 0.4  # m


def hold(errors: ErrorsConfig | None = None, beta=None, **changes):
    """A Sec. V hold (1.5 s unless ``changes`` say otherwise) under
    ``errors``, with the weighted inverse's ``beta`` (None: zero offset)."""
    scenario = CaseScenario(
        **{"duration": 1.5, "allocation": WeightedInverse(beta=beta), **changes}
    )
    if errors is not None:
        scenario.errors = errors
    return simulate_case(planned(scenario), name="hold")


def arm1(**errors) -> ErrorsConfig:
    return ErrorsConfig(arms=[ArmErrorsConfig(**errors), ArmErrorsConfig()])


@pytest.fixture(scope="module")
def ideal():
    return hold()


@pytest.mark.parametrize("delta", [0.002, 0.005, -0.002, -0.005])
def test_a_believed_grasp_point_off_by_delta_gives_the_series_stiffness_tension(
    delta,
):
    # Positive delta: arm 1's believed grasp moves outward (away from arm 2).
    _, result = hold(arm1(grasp_position=[0.0, -delta, 0.0]))
    (tension,) = result.summary["internal_wrench"]["grasp_line_tensions_N"]
    predicted = K * K / (K + K) * delta
    assert tension == pytest.approx(predicted, rel=0.15)
    assert np.sign(tension) == np.sign(delta)


def test_a_base_offset_tilts_the_beam_as_the_springs_predict(ideal):
    # Arm 1 believes its base 2 mm higher, so it holds its end 2 mm low.
    # Springs at +-0.4 m with rotational ones: z_O = -delta / 2 and roll
    # theta = 0.4 K delta / (0.32 K + 2 K_rotation).
    delta = 0.002
    _, result = hold(arm1(base_position=[0.0, 0.0, delta]))
    state = result.log["object.state"][-1]
    roll = RollPitchYaw(Quaternion(state[:4] / np.linalg.norm(state[:4]))).roll_angle()
    predicted = (
        GRASP_HALF_SPAN
        * K
        * delta
        / ((2 * GRASP_HALF_SPAN) ** 2 / 2 * K + 2 * K_ROTATION)
    )
    assert roll == pytest.approx(predicted, rel=0.15)
    drop = ideal[1].log["object.state"][-1, 6] - state[6]
    assert drop == pytest.approx(delta / 2, rel=0.15)


def test_a_grasp_rotation_error_twists_the_beam(ideal):
    _, result = hold(arm1(grasp_rotation=[0.0, 0.02, 0.0]))
    twist = result.summary["internal_wrench"]["torque_norm_Nm"]
    baseline = ideal[1].summary["internal_wrench"]["torque_norm_Nm"]
    # Two 60 N·m/rad springs in series about y: 30 N·m/rad * 0.02 rad on
    # each arm, opposite: |t_int| = sqrt(2) * 0.6 N·m.
    assert twist - baseline == pytest.approx(np.sqrt(2) * 0.6, rel=0.15)


def test_object_model_errors_change_what_is_allocated_not_the_weight(ideal):
    _, heavier = hold(ErrorsConfig(object_mass=0.1))
    desired = sum(arm["desired"][2] for arm in heavier.summary["arms"])
    measured = sum(arm["measured"][2] for arm in heavier.summary["arms"])
    assert desired == pytest.approx(1.1 * 3.405 * 9.81, rel=1e-9)
    assert measured == pytest.approx(3.405 * 9.81, abs=0.02)  # the true weight
    stack, shifted = hold(ErrorsConfig(object_com=[0.0, 0.05, 0.0]), beta=[0.7, 0.3])
    believed = np.array([[0.0, -0.45, 0.0], [0.0, 0.35, 0.0]])
    np.testing.assert_allclose(stack.believed.p_OGs_O, believed)
    desired = np.concatenate([arm["desired"] for arm in shifted.summary["arms"]])
    np.testing.assert_allclose(
        desired,
        allocate_wrench([0, 0, 3.405 * 9.81, 0, 0, 0], believed, [0.7, 0.3]),
        atol=1e-9,
    )
    assert shifted.summary["checks"]["grasp_residual"]["passed"]


def test_a_sensor_bias_moves_the_reading_and_not_the_physics(ideal):
    _, biased = hold(arm1(sensor_bias=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    shift = (
        biased.summary["arms"][0]["measured"][2]
        - (ideal[1].summary["arms"][0]["measured"][2])
    )
    assert shift == pytest.approx(1.0, abs=0.01)
    np.testing.assert_array_equal(
        biased.log["object.state"], ideal[1].log["object.state"]
    )
    np.testing.assert_array_equal(
        biased.log["arm1.true_wrench"], ideal[1].log["arm1.measured_wrench"]
    )


def noisy(seed: int):
    noise = [0.2, 0.2, 0.2, 0.02, 0.02, 0.02]
    errors = ErrorsConfig(
        seed=seed,
        arms=[
            ArmErrorsConfig(sensor_noise=noise, sensor_cutoff_hz=50.0),
            ArmErrorsConfig(sensor_noise=noise),
        ],
    )
    return hold(errors, duration=0.5)[1]


def test_noise_is_repeatable_by_seed_and_filtered():
    first, again, other = noisy(0), noisy(0), noisy(1)
    for key in ("arm1.measured_wrench", "arm2.measured_wrench"):
        np.testing.assert_array_equal(first.log[key], again.log[key])
        assert not np.array_equal(first.log[key], other.log[key])
    after = first.log["time"] >= 0.1
    residual = {
        name: (first.log[f"{name}.measured_wrench"] - first.log[f"{name}.true_wrench"])[
            after, 2
        ].std()
        for name in ("arm1", "arm2")
    }
    assert residual["arm2"] == pytest.approx(0.2, rel=0.25)  # white, 0.2 N
    # A 50 Hz first-order filter sampled at 1 kHz passes about
    # sqrt(alpha / (2 - alpha)) = 0.40 of white noise.
    assert residual["arm1"] == pytest.approx(0.2 * 0.40, rel=0.3)


def test_without_errors_the_internal_wrench_is_the_allocation_s_own(ideal):
    internal = ideal[1].summary["internal_wrench"]
    assert abs(internal["grasp_line_tensions_N"][0]) <= 0.01
    assert internal["force_norm_N"] <= 0.01 and internal["torque_norm_Nm"] <= 0.005
    assert set(internal) == {
        "grasp_line_tensions_N",
        "force_norm_N",
        "torque_norm_Nm",
        "max_force_norm_N",
        "max_torque_norm_Nm",
    }


def test_robustness_runs_the_sec_v_cases_with_drawn_errors(tmp_path):
    result = coopdrake(
        "robustness",
        "--trials",
        1,
        "--duration",
        1.2,
        "--workers",
        1,
        "--out",
        tmp_path,
    )
    assert result.returncode in (0, 1), result.stderr
    assert "| case | quantity | median | 5 % | 95 % |" in result.stdout
    table = json.loads((tmp_path / "robustness.json").read_text())
    assert len(table) == 3
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    records = [json.loads(p.read_text()) for p in (tmp_path / "cases").glob("*.json")]
    assert len(records) == 3
    for record in records:
        errors = json.dumps(record["summary"]["scenario"])
        assert "sensor_cutoff_hz: 50.0" in errors
        assert record["error"] == ""
    seeds = {record["seed"] for record in records}
    assert len(seeds) == 3
    # Its finished cases, reported again without plots.
    again = tmp_path / "again"
    shutil.copytree(tmp_path / "cases", again / "cases")
    arguments = ["--trials", 1, "--duration", 1.2, "--workers", 1, "--resume"]
    result = coopdrake("robustness", *arguments, "--no-plots", "--out", again)
    assert result.returncode in (0, 1), result.stderr
    assert (again / "robustness.md").read_text() == (
        tmp_path / "robustness.md"
    ).read_text()
    assert not (again / "robustness.png").exists() and not (again / "plots").exists()


PLATE = ROOT / "examples/scenarios/plate_three_arms.yaml"


@pytest.fixture(scope="module")
def plate_plant():
    """The three-arm plate: grasp frames and bases turned about z (R != I)."""
    scenario = resolve_scenario(load_scenario(PLATE))
    return scenario, build_cooperative_plant(DiagramBuilder(), scenario)


def test_rotation_errors_turn_the_frames_in_their_parent_frame(plate_plant):
    scenario, cooperative = plate_plant
    r_grasp, r_base = np.array([0.02, -0.01, 0.0]), np.array([0.0, 0.015, 0.01])
    errors = [ArmErrorsConfig(), ArmErrorsConfig(), ArmErrorsConfig()]
    errors[2] = ArmErrorsConfig(grasp_rotation=r_grasp, base_rotation=r_base)
    scenario = dataclasses.replace(scenario, errors=ErrorsConfig(arms=errors))
    believed = believed_model(
        scenario, make_controller_arms(scenario), cooperative.object_model()
    )
    R_OG = cooperative.X_OGs[2].rotation().matrix()
    exp_r = rotation_from_vector(r_grasp).matrix()
    assert not np.allclose(exp_r @ R_OG, R_OG @ exp_r, atol=1e-4)  # R != I
    np.testing.assert_allclose(
        believed.X_OGs[2].rotation().matrix(), exp_r @ R_OG, atol=1e-15
    )
    # The believed base: exp(r) R_WA in W, seen through the controller plant.
    plant = believed.controller_arms[2].plant
    X_WA_true = scenario.arms[2].X_WA.GetDeterministicValue()
    base = plant.GetFrameByName("link0")
    X_WA = base.CalcPoseInWorld(plant.CreateDefaultContext())
    np.testing.assert_allclose(
        X_WA.rotation().matrix(),
        rotation_from_vector(r_base).matrix() @ X_WA_true.rotation().matrix(),
        atol=1e-15,
    )


def test_a_mass_error_scales_the_believed_mass_and_inertia_alike(plate_plant):
    scenario, cooperative = plate_plant
    scenario = dataclasses.replace(scenario, errors=ErrorsConfig(object_mass=0.1))
    believed = believed_model(
        scenario, make_controller_arms(scenario), cooperative.object_model()
    )
    assert believed.object_mass == pytest.approx(1.1 * cooperative.object_mass)
    np.testing.assert_allclose(believed.I_OO_O, 1.1 * cooperative.I_OO_O, rtol=1e-15)


def test_a_tool_frame_bias_reaches_the_object_frame_through_r_ot():
    # The plate's arm3 tool is turned about z in O: a bias along tool x is
    # seen along R_OT x in O (R_TO would turn it the other way).
    scenario = load_scenario(PLATE)
    bias_T = [1.0, 0.0, 0.0, 0.0, 0.2, 0.0]
    errors = [ArmErrorsConfig(), ArmErrorsConfig(), ArmErrorsConfig(sensor_bias=bias_T)]
    scenario = dataclasses.replace(scenario, errors=ErrorsConfig(arms=errors))
    stack = build_cooperative_stack(resolve_scenario(scenario))
    context = stack.create_context()
    measured = stack.diagram.GetOutputPort("arm3.measured_wrench").Eval(context)
    true = stack.diagram.GetOutputPort("arm3.true_wrench").Eval(context)
    R_OT = stack.cooperative.X_OGs[2].rotation().matrix()
    assert not np.allclose(R_OT, R_OT.T)
    expected = np.r_[R_OT @ bias_T[:3], R_OT @ bias_T[3:]]
    np.testing.assert_allclose(measured - true, expected, atol=1e-12)
