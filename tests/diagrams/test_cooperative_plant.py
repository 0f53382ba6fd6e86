import re

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    ExternallyAppliedSpatialForce,
    MultibodyPlant,
)
from pydrake.multibody.tree import JacobianWrtVariable, JointIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams.cooperative_plant import (
    build_cooperative_plant,
    make_controller_plant,
)
from coopdrake.diagrams.joint_hold import build_joint_hold_diagram
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import Scenario, WeightedInverse, load_scenario
from coopdrake.models import configure_parser, model_url
from coopdrake.systems.grasp import grasp_matrix
from coopdrake.systems.object_inverse_dynamics import STANDARD_GRAVITY_W
from coopdrake.systems.payload_limits import PayloadLimits, payload_capacity
from coopdrake.systems.wrench_convention import spatial_force_from_wrench
from tests.oracles import capacity_by_inverse_dynamics

GRAVITY = -STANDARD_GRAVITY_W[2]  # m/s^2


@pytest.fixture(scope="module")
def hold_after_one_second():
    hold = build_joint_hold_diagram(resolve_scenario(Scenario()))
    simulator = Simulator(hold.diagram)
    drift = 0.0
    plant = hold.cooperative.plant
    for time in np.arange(0.0, 1.0 + 1e-9, 0.05):
        simulator.AdvanceTo(time)
        pose = plant.EvalBodyPoseInWorld(
            plant.GetMyContextFromRoot(simulator.get_context()),
            hold.cooperative.object_body,
        )
        offset = pose.translation() - hold.cooperative.X_WO.translation()
        drift = max(drift, np.linalg.norm(offset))
    return hold, simulator, drift


@pytest.mark.parametrize("filename", ["arm7.sdf", "arm7_light.sdf", "arm7_derated.sdf"])
def test_arm_models_load_offline_with_finite_limits(filename):
    plant = MultibodyPlant(0.0)
    (instance,) = configure_parser(Parser(plant)).AddModels(url=model_url(filename))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("link0"))
    plant.Finalize()
    revolute = [
        plant.get_joint(JointIndex(i))
        for i in range(plant.num_joints())
        if plant.get_joint(JointIndex(i)).type_name() == "revolute"
    ]
    assert len(revolute) == 7 and plant.num_actuators() == 7
    for limits in (
        plant.GetPositionLowerLimits(),
        plant.GetPositionUpperLimits(),
        plant.GetVelocityUpperLimits(),
        plant.GetEffortUpperLimits(),
    ):
        assert np.isfinite(limits).all()
    assert plant.HasFrameNamed("tool") and plant.HasJointNamed("ft_sensor")


def test_effort_limits_are_the_published_ones():
    arm = make_controller_plant(Scenario(), 0).plant
    light = make_controller_plant(Scenario(), 1).plant
    np.testing.assert_array_equal(
        arm.GetEffortUpperLimits(), [320, 320, 176, 176, 110, 40, 40]
    )
    np.testing.assert_array_equal(light.GetEffortUpperLimits(), [87] * 4 + [12] * 3)


def welded_arm(filename):
    plant = MultibodyPlant(0.0)
    configure_parser(Parser(plant)).AddModels(url=model_url(filename))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("link0"))
    plant.Finalize()
    return plant


def test_arm7_derated_is_arm7_with_a_140_Nm_shoulder():
    arm, derated = welded_arm("arm7.sdf"), welded_arm("arm7_derated.sdf")
    np.testing.assert_array_equal(
        derated.GetEffortUpperLimits(), [320, 140, 176, 176, 110, 40, 40]
    )
    q = np.array([0.3, 0.7, -0.4, -1.2, 0.5, 0.9, -0.2])
    v = np.linspace(-0.5, 0.5, 7)
    results = []
    for plant in (arm, derated):
        context = plant.CreateDefaultContext()
        plant.SetPositionsAndVelocities(context, np.r_[q, v])
        tool = plant.GetFrameByName("tool")
        results.append(
            (
                tool.CalcPoseInWorld(context).GetAsMatrix4(),
                plant.CalcMassMatrix(context),
                plant.CalcBiasTerm(context),
                plant.CalcGravityGeneralizedForces(context),
            )
        )
    for mine, theirs in zip(*results, strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_beam_model_mass_and_grasps():
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, resolve_scenario(Scenario()))
    assert cooperative.object_mass == pytest.approx(3.405)
    np.testing.assert_allclose(cooperative.p_OGs_O, [[0, -0.4, 0], [0, 0.4, 0]])
    assert cooperative.I_OO_O[1, 1] < cooperative.I_OO_O[0, 0]  # long axis y


def test_initial_configuration_meets_both_grasps_within_joint_limits():
    builder = DiagramBuilder()
    cooperative = build_cooperative_plant(builder, resolve_scenario(Scenario()))
    plant = cooperative.plant
    context = plant.CreateDefaultContext()
    X_WO = plant.EvalBodyPoseInWorld(context, cooperative.object_body)
    assert X_WO.IsExactlyEqualTo(cooperative.X_WO)
    for index, arm in enumerate(cooperative.arms):
        assert arm.grasp_error_m < 1e-6 and arm.grasp_error_rad < 1e-6
        grasp = plant.GetFrameByName(Scenario().arms[index].grasp_frame)
        X_GT = grasp.CalcPose(context, arm.tool_frame)
        assert np.linalg.norm(X_GT.translation()) < 1e-6
        assert X_GT.rotation().ToAngleAxis().angle() < 1e-6
        q = plant.GetPositions(context, arm.model_instance)
        lower = arm.controller_plant.GetPositionLowerLimits()
        upper = arm.controller_plant.GetPositionUpperLimits()
        assert np.all(q >= lower) and np.all(q <= upper)


def test_one_second_hold_drifts_under_a_millimeter(hold_after_one_second):
    _, _, drift = hold_after_one_second
    assert drift < 1e-3


def test_hold_measures_half_the_weight_per_arm(hold_after_one_second):
    hold, simulator, _ = hold_after_one_second
    context = simulator.get_context()
    half_weight = 3.405 * GRAVITY / 2  # 16.70 N
    for arm in hold.cooperative.arms:
        wrench = hold.diagram.GetOutputPort(f"{arm.name}.measured_wrench").Eval(context)
        assert wrench[2] == pytest.approx(half_weight, rel=0.02)
        assert np.abs(wrench[[0, 1, 3, 4, 5]]).max() < 0.05


def test_an_external_wrench_on_the_beam_reads_back_at_the_sensors():
    hold = build_joint_hold_diagram(resolve_scenario(Scenario()))
    cooperative = hold.cooperative
    context = hold.diagram.CreateDefaultContext()
    F_ext_W = np.array([1.0, -2.0, 3.0, 0.4, -0.3, 0.2])  # (f; t) at O, N and N·m
    push = ExternallyAppliedSpatialForce()
    push.body_index = cooperative.object_body.index()
    push.p_BoBq_B = np.zeros(3)
    push.F_Bq_W = spatial_force_from_wrench(F_ext_W)
    hold.diagram.GetInputPort("applied_spatial_force").FixValue(context, [push])
    simulator = Simulator(hold.diagram, context)
    simulator.AdvanceTo(3.0)  # the PD-held arms settle under the push
    plant_context = cooperative.plant.GetMyContextFromRoot(context)
    R_WO = (
        cooperative.plant.EvalBodyPoseInWorld(plant_context, cooperative.object_body)
        .rotation()
        .matrix()
    )
    measured = np.concatenate(
        [
            hold.diagram.GetOutputPort(f"{arm.name}.measured_wrench").Eval(context)
            for arm in cooperative.arms
        ]
    )
    weight_O = R_WO.T @ np.array([0.0, 0.0, -3.405 * GRAVITY])
    # At rest the arms cancel weight and push: G h = -(weight + F_ext), in O.
    expected = -np.concatenate((weight_O + R_WO.T @ F_ext_W[:3], R_WO.T @ F_ext_W[3:]))
    np.testing.assert_allclose(
        grasp_matrix(cooperative.p_OGs_O) @ measured, expected, atol=2e-3
    )


def test_two_contexts_of_one_diagram_evaluate_independently():
    hold = build_joint_hold_diagram(resolve_scenario(Scenario()))
    first = hold.diagram.CreateDefaultContext()
    second = hold.diagram.CreateDefaultContext()
    Simulator(hold.diagram, second).AdvanceTo(0.05)
    port = hold.diagram.GetOutputPort("arm1.measured_wrench")
    before = port.Eval(first).copy()
    port.Eval(second)
    np.testing.assert_array_equal(port.Eval(first), before)
    plant = hold.cooperative.plant
    plant.SetPositions(
        plant.GetMyMutableContextFromRoot(second),
        hold.cooperative.arms[0].model_instance,
        hold.cooperative.arms[0].q0 + 0.01,
    )
    assert not np.allclose(
        hold.diagram.GetOutputPort("arm1.state").Eval(first),
        hold.diagram.GetOutputPort("arm1.state").Eval(second),
    )


def test_payload_limits_of_the_arm_model_match_its_plant_jacobian():
    scenario = Scenario()
    controller = make_controller_plant(scenario, 1)
    plant, tool = controller.plant, controller.tool_frame
    q = np.array(scenario.arms[1].q_nominal)
    dut = PayloadLimits(plant, tool)
    context = dut.CreateDefaultContext()
    dut.get_input_port_arm_state().FixValue(context, np.r_[q, np.zeros(7)])
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    J = plant.CalcJacobianSpatialVelocity(
        plant_context,
        JacobianWrtVariable.kV,
        tool,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    R_TW = tool.CalcRotationMatrixInWorld(plant_context).matrix().T
    J_T = np.vstack((R_TW @ J[3:], R_TW @ J[:3]))
    limits = dut.get_output_port_wrench_limits().Eval(context)
    # The effort the arm's own weight leaves, by Drake's inverse dynamics.
    np.testing.assert_allclose(
        limits, capacity_by_inverse_dynamics(plant, tool, q, RotationMatrix()),
        rtol=1e-9,
    )  # fmt: skip
    tau_g = plant.CalcGravityGeneralizedForces(plant_context)
    assert np.all(limits[:3] < payload_capacity(J_T, [87] * 4 + [12] * 3)[:3] - 4.0)
    np.testing.assert_allclose(
        limits, payload_capacity(J_T, [87] * 4 + [12] * 3, tau_g), rtol=1e-12
    )
    # The light arm's 12 N·m wrist bounds its torque capacity.
    assert limits[3:].max() <= 12.0 / np.abs(J_T[3:]).max(axis=1).min() + 1e-9


def test_an_unreachable_grasp_names_the_arm_the_miss_and_the_pinned_joint():
    scenario = Scenario()
    scenario.arms[1].X_WA.translation = [0.0, 0.4, 0.9]  # grasp 0.5 m below base
    with pytest.raises(ValueError) as raised:
        build_cooperative_plant(DiagramBuilder(), resolve_scenario(scenario))
    message = str(raised.value)
    assert message.startswith(
        "arms[arm2] cannot reach its grasp within its joint limits"
    )
    assert "(SNOPT: SolutionResult.kInfeasibleConstraints)" in message
    assert re.search(r"misses it by 0\.1\d+ m", message), message
    assert "joint 2 (joint2) at its upper limit 1.763 rad" in message


def test_a_grasp_met_only_by_the_polish_stays_within_joint_limits():
    # SNOPT stops without certifying this one; the projected Newton steps
    # meet the grasp exactly without leaving the joint limits.
    scenario = Scenario()
    scenario.arms[1].X_WA.translation = [0.3, 0.2, 0.0]
    cooperative = build_cooperative_plant(DiagramBuilder(), resolve_scenario(scenario))
    arm = cooperative.arms[1]
    plant = arm.controller_plant
    assert np.all(arm.q0 >= plant.GetPositionLowerLimits())
    assert np.all(arm.q0 <= plant.GetPositionUpperLimits())
    assert arm.grasp_error_m < 1e-9 and arm.grasp_error_rad < 1e-9


def test_a_model_that_does_not_resolve_is_named():
    scenario = Scenario()
    scenario.arms[0].model = "package://coopdrake_models/no_such_arm.sdf"
    with pytest.raises(
        ValueError, match=r"arms\[arm1\].model: package://coopdrake_models/no"
    ):
        build_cooperative_plant(DiagramBuilder(), resolve_scenario(scenario))


def test_scenario_yaml_errors_name_the_file(tmp_path):
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("duration: 1.0\nspeed: 3\n")
    with pytest.raises(ValueError, match=r"unknown.yaml.*speed"):
        load_scenario(unknown)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("duration: soon\n")
    with pytest.raises(ValueError, match="wrong.yaml"):
        load_scenario(wrong)
    with pytest.raises(ValueError, match="missing.yaml: no such file"):
        load_scenario(tmp_path / "missing.yaml")


def test_a_yaml_scenario_changes_only_what_it_names():
    scenario = load_scenario(data="beta: [0.7, 0.3]\nlam: [1.0, 0.0]\n")
    assert scenario.allocation == WeightedInverse(beta=[0.7, 0.3], lam=[1.0, 0.0])
    assert scenario.duration == Scenario().duration


def test_grasps_follow_the_object_pose():
    scenario = Scenario()
    scenario.X_WO.translation = [0.5, 0.05, 0.45]
    cooperative = build_cooperative_plant(DiagramBuilder(), resolve_scenario(scenario))
    context = cooperative.plant.CreateDefaultContext()
    X_WG = cooperative.plant.GetFrameByName("grasp1").CalcPoseInWorld(context)
    X_WT = cooperative.arms[0].tool_frame.CalcPoseInWorld(context)
    assert X_WG.IsNearlyEqualTo(X_WT, 1e-9)
    assert X_WG.IsNearlyEqualTo(RigidTransform([0.5, -0.35, 0.45]), 1e-12)


def test_the_shipped_sec_v_scenario_is_the_default():
    from pathlib import Path

    from pydrake.common.yaml import yaml_dump_typed

    path = Path(__file__).resolve().parents[2] / "examples/scenarios/sec_v_beam.yaml"
    default = Scenario(allocation=WeightedInverse())
    assert yaml_dump_typed(load_scenario(path)) == yaml_dump_typed(default)
