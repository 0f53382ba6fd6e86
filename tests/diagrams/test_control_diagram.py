"""The control diagram's boundary: per-arm ports, frames of the wrist
reading, and the simulated stack wired through it."""

from pathlib import Path

import numpy as np

from coopdrake.diagrams.cooperative_stack import build_cooperative_stack
from coopdrake.diagrams.errors import rotation_from_vector
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import ArmErrorsConfig, ErrorsConfig
from coopdrake.experiments.settings import load_case_scenario
from tests.cases import planned

ROOT = Path(__file__).resolve().parents[2]
#: Three arms whose grasp frames are turned about z (60, 210, 330 deg).
REACH_OUT = ROOT / "examples/scenarios/plate_reach_out.yaml"
TURN = [0.1, -0.2, 0.3]  # rad, a believed grasp rotation error of arm 1


def blocks(R) -> np.ndarray:
    return np.kron(np.eye(2), R)


def reach_out_stack(errors: ErrorsConfig | None = None):
    scenario = load_case_scenario(REACH_OUT)
    if errors is not None:
        scenario.errors = errors
    return build_cooperative_stack(resolve_scenario(scenario))


def test_the_control_diagram_has_per_arm_state_and_wrist_inputs_and_torque_outputs():
    stack = reach_out_stack()
    control = stack.control.diagram
    for arm in stack.cooperative.arms:
        n = arm.num_joints
        assert control.GetInputPort(f"{arm.name}.arm_state").size() == 2 * n
        assert control.GetInputPort(f"{arm.name}.wrist_wrench").size() == 6
        assert control.GetOutputPort(f"{arm.name}.joint_torques").size() == n
    assert control.num_input_ports() == 2 * len(stack.cooperative.arms)
    # Nothing in the control diagram reads the plant: it is not inside.
    assert not control.HasSubsystemNamed("plant")


def test_the_wrist_reading_goes_to_T_with_the_true_grasp_and_back_with_the_belief():
    stack = reach_out_stack(
        ErrorsConfig(
            arms=[ArmErrorsConfig(grasp_rotation=TURN), *[ArmErrorsConfig()] * 2]
        )
    )
    h_T = np.array([1.0, -2.0, 3.0, 0.4, -0.5, 0.6])
    for index, arm in enumerate(stack.cooperative.arms):
        R_OT = stack.cooperative.X_OGs[index].rotation().matrix()
        assert not np.allclose(R_OT, np.eye(3))
        to_T = stack.diagram.GetSubsystemByName(f"{arm.name}.wrist_frame")
        np.testing.assert_allclose(to_T.D(), blocks(R_OT.T), atol=1e-15)
        in_O = stack.control.diagram.GetSubsystemByName(f"{arm.name}.wrist_wrench_in_O")
        believed = R_OT
        if index == 0:
            believed = rotation_from_vector(TURN).matrix() @ R_OT
        np.testing.assert_allclose(in_O.D() @ h_T, blocks(believed) @ h_T, atol=1e-14)


def test_without_errors_the_control_reads_the_wrench_the_plant_measures():
    from coopdrake.experiments.runner import simulate_case

    scenario = load_case_scenario(REACH_OUT)
    scenario.duration = 0.05
    scenario.log_period = 0.005
    scenario.errors = ErrorsConfig(
        arms=[ArmErrorsConfig(sensor_bias=[0.0] * 6, sensor_cutoff_hz=1e6)] * 3
    )
    stack, result = simulate_case(planned(scenario, "carry"), name="io")
    for arm in stack.cooperative.arms:
        measured, true = (
            result.log[f"{arm.name}.measured_wrench"],
            result.log[f"{arm.name}.true_wrench"],
        )
        np.testing.assert_allclose(measured[2:], true[2:], rtol=1e-6, atol=1e-9)
