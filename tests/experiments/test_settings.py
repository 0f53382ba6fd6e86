"""The application's settings beside the cell: one file holds both, the
cell's schema knows none of them, earlier files still load."""

import dataclasses

import pytest

from coopdrake.diagrams.scenario import Scenario, ScriptedLimits, load_scenario
from coopdrake.experiments.settings import (
    CaseScenario,
    ChecksConfig,
    DriverConfig,
    RobustnessConfig,
    driver_of,
    load_case_scenario,
)

BOTH_PARTS = """\
arms:
- {name: left, grasp_frame: grasp1, X_WA: {translation: [0.0, -0.4, 0.0]},
   q_nominal: [0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]}
- {name: right, model: package://coopdrake_models/arm7_light.sdf,
   grasp_frame: grasp2, X_WA: {translation: [0.0, 0.4, 0.0]},
   q_nominal: [0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0]}
duration: 2.0
checks: {position_error_m: 0.01}
robustness: {grasp_position_m: 0.004}
drivers: {right: {messages: panda, status_period: 0.002}}
"""


def test_one_file_holds_the_cell_and_the_settings():
    case = load_case_scenario(data=BOTH_PARTS)
    assert isinstance(case, Scenario) and case.duration == 2.0
    assert case.checks == ChecksConfig(position_error_m=0.01)
    assert case.robustness == RobustnessConfig(grasp_position_m=0.004)
    assert driver_of(case, "right") == DriverConfig("panda", status_period=0.002)
    assert driver_of(case, "left") == DriverConfig()
    with pytest.raises(ValueError, match="checks: unknown key"):
        load_scenario(data=BOTH_PARTS)  # the cell's schema has none of them
    cell = {field.name for field in dataclasses.fields(Scenario)}
    assert {"checks", "robustness", "monitored_limits", "drivers"}.isdisjoint(cell)


def test_an_arm_s_driver_entry_of_earlier_files_moves_to_drivers():
    earlier = BOTH_PARTS.replace(
        "drivers: {right: {messages: panda, status_period: 0.002}}\n", ""
    ).replace(
        "grasp_frame: grasp2,",
        "grasp_frame: grasp2, driver: {messages: panda, status_period: 0.002},",
    )
    assert "driver:" in earlier and "drivers" not in earlier
    assert load_case_scenario(data=earlier) == load_case_scenario(data=BOTH_PARTS)
    twice = BOTH_PARTS.replace(
        "grasp_frame: grasp2,", "grasp_frame: grasp2, driver: {messages: iiwa},"
    )
    with pytest.raises(ValueError, match="drivers.right: given twice"):
        load_case_scenario(data=twice)


@pytest.mark.parametrize(
    "text, message",
    [
        ("checks: {position_error_m: 0}\n", "checks.position_error_m must be finite"),
        ("checks: {lyapunov_rise: -1e-9}\n", "checks.lyapunov_rise must be finite"),
        ("checks: {speed: 1}\n", "checks.speed: unknown key"),
        ("robustness: {object_mass: .nan}\n", "robustness.object_mass must be"),
        ("drivers: {arm9: {}}\n", "drivers.arm9: no arm named 'arm9'"),
        (
            "drivers: {arm1: {messages: ur}}\n",
            "drivers.arm1.messages must be one of iiwa, panda",
        ),
        ("drivers: {arm2: {status_period: 0}}\n", "drivers.arm2.status_period"),
        (
            "monitored_limits: !ScriptedLimits {initial_limits: [1]}\n",
            "monitored_limits.initial_limits must have 12 entries",
        ),
    ],
)
def test_bad_settings_are_named_in_one_line(text, message):
    with pytest.raises(ValueError) as raised:
        load_case_scenario(data=text)
    assert message in str(raised.value) and "\n" not in str(raised.value)


def test_a_case_scenario_round_trips_with_its_settings():
    case = load_case_scenario(data=BOTH_PARTS)
    case.monitored_limits = ScriptedLimits(initial_limits=[5.0] * 12)
    from coopdrake.diagrams.scenario import scenario_to_yaml

    assert load_case_scenario(data=scenario_to_yaml(case)) == case
    assert CaseScenario() != case
