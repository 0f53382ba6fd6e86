import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from coopdrake.diagrams.cooperative_plant import build_cooperative_plant
from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import CarryConfig, Scenario, WeightedInverse
from coopdrake.experiments.runner import simulate_case
from coopdrake.experiments.settings import CaseScenario
from coopdrake.systems.internal_wrench_monitor import (
    force_torque_norms,
    internal_wrench,
)
from tests.cases import planned

SEC_V_DESIRED = {  # (beta, lam): f_z and t_x of arm 1 / arm 2, N and N·m
    ((0.5, 0.5), (0.5, 0.5)): ((16.702, 16.702), (0.0, 0.0)),
    ((0.7, 0.3), (0.7, 0.3)): ((22.591, 10.812), (3.298, 1.413)),
    ((0.7, 0.3), (1.0, 0.0)): ((23.382, 10.021), (5.344, 0.0)),
}


@pytest.mark.parametrize("weights", sorted(SEC_V_DESIRED))
def test_hold_beam_sec_v_cases(weights):
    (beta, lam), (f_z, t_x) = weights, SEC_V_DESIRED[weights]
    shares = WeightedInverse(beta=list(beta), lam=list(lam))
    scenario = planned(CaseScenario(allocation=shares, duration=1.5))
    _, result = simulate_case(scenario, name="hold")
    summary = result.summary
    desired = np.array([arm["desired"] for arm in summary["arms"]])
    measured = np.array([arm["measured"] for arm in summary["arms"]])
    np.testing.assert_allclose(desired[:, 2], f_z, atol=5e-4)
    np.testing.assert_allclose(desired[:, 3], t_x, atol=5e-4)
    assert np.abs(measured[:, :3] - desired[:, :3]).max() < 1.0
    assert np.abs(measured[:, 3:] - desired[:, 3:]).max() < 0.1
    assert summary["object_position_error_m"] < 2e-3
    assert summary["max_grasp_residual"] < 1e-9
    assert summary["passed"], summary["checks"]
    # No errors: no grasp-line tension; the internal wrench is that of the
    # allocation itself (zero for the zero-offset shares of case 1).
    internal = summary["internal_wrench"]
    assert abs(internal["grasp_line_tensions_N"][0]) <= 0.01
    allocated = force_torque_norms(
        internal_wrench(desired.ravel(), [[0, -0.4, 0], [0, 0.4, 0]])
    )
    if beta == (0.5, 0.5):
        assert internal["force_norm_N"] <= 0.01
        assert internal["torque_norm_Nm"] <= 0.005
    else:
        assert internal["force_norm_N"] == pytest.approx(allocated[0], rel=0.02)
        assert internal["torque_norm_Nm"] == pytest.approx(allocated[1], rel=0.02)


def test_the_stack_exports_namespaced_ports_and_named_subsystems():
    scenario = planned(every={"duration": 0.02, "log_period": 0.001})
    stack, _ = simulate_case(scenario, name="ports")
    names = {
        stack.diagram.get_output_port(i).get_name()
        for i in range(stack.diagram.num_output_ports())
    }
    assert {"arm1.measured_wrench", "arm2.desired_wrench", "object.state"} <= names
    assert stack.diagram.HasSubsystemNamed("control")
    for name in ("arm1.impedance", "arm2.impedance", "allocator", "trajectory"):
        assert stack.control.diagram.HasSubsystemNamed(name)


def test_carry_beam_tracks_within_a_centimeter():
    carry = CarryConfig(displacement=[0.0, 0.2, 0.2], start=0.2, duration=1.5)
    scenario = planned(CaseScenario(carry=carry, duration=3.0), "carry")
    _, result = simulate_case(scenario, name="carry")
    summary, log = result.summary, result.log
    assert summary["object_position_error_m"] < 0.01
    assert summary["passed"], summary["checks"]
    np.testing.assert_allclose(
        log["object.state"][-1, 4:7], [0.45, 0.2, 0.6], atol=2e-3
    )
    after = log["time"] >= 2.5  # after the motion and a settling second
    for arm in ("arm1", "arm2"):
        error = (
            log[f"{arm}.measured_wrench"][after] - log[f"{arm}.desired_wrench"][after]
        )
        assert np.abs(error[:, :3]).max() < 1.0
        assert np.abs(error[:, 3:]).max() < 0.1


def test_capacity_drop_shifts_load_to_arm_1_within_the_limits():
    scenario = planned(command="capacity-drop", every={"duration": 2.5})
    _, result = simulate_case(scenario, name="drop")
    summary = result.summary
    checks = summary["checks"]
    assert summary["passed"], checks
    assert 0.3 < checks["allocated_limit_ratio"]["value"] <= 1.05  # 1 + eps
    assert checks["measured_limit_ratio"]["value"] <= 1.05
    assert checks["lyapunov_rise"]["value"] <= 1e-9
    assert summary["max_grasp_residual"] < 1e-9
    arm1, arm2 = (arm["measured"] for arm in summary["arms"])
    assert arm2[2] == pytest.approx(7.40, abs=0.05)
    assert arm1[2] == pytest.approx(26.01, abs=0.05)
    assert arm1[3] == pytest.approx(3.72, abs=0.05)
    assert arm2[3] == pytest.approx(3.72, abs=0.05)


def test_explicit_euler_with_limits_it_cannot_resolve_is_refused():
    scenario = planned(
        command="capacity-drop",
        every={"allocation.limits.limit_changes.0.value": 0.01},  # N
    )
    with pytest.raises(ValueError, match="explicit_euler at 0.001 s is unstable"):
        simulate_case(scenario, name="stiff")


def test_object_mass_changes_the_plant_and_the_model_alike():
    scenario = planned(CaseScenario(object_mass=4.0, duration=0.6))
    stack, result = simulate_case(scenario, name="heavier")
    assert stack.cooperative.object_mass == pytest.approx(4.0)
    assert stack.cooperative.I_OO_O[0, 0] == pytest.approx(
        beam_model_inertia_xx() * 4.0 / 3.405, rel=1e-12
    )
    summary = result.summary
    total = sum(arm["measured"][2] for arm in summary["arms"])
    assert total == pytest.approx(4.0 * 9.81, abs=0.01)  # the plant's weight
    assert summary["passed"], summary["checks"]


def beam_model_inertia_xx() -> float:

    scenario = resolve_scenario(Scenario())
    return build_cooperative_plant(DiagramBuilder(), scenario).I_OO_O[0, 0]
