"""Scenario loading: validation with one-line messages, round trips."""

import dataclasses
import re

import pytest
from pydrake.systems.analysis import SimulatorConfig

from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import (
    ArmConfig,
    ConfigurationLimits,
    Scenario,
    ScriptedLimits,
    load_scenario,
    scenario_to_yaml,
    with_overrides,
)
from coopdrake.experiments.commands import capacity_drop_scenario, carry_scenario
from coopdrake.systems.static_allocation import zero_offset_weights


@pytest.mark.parametrize(
    "text, message",
    [
        ("duration: [1.0\n", "scenario data: expected ',' or ']'"),
        ("duration: -1\n", "duration must be finite and > 0 s, got -1.0"),
        ("duration: .inf\n", "duration must be finite and > 0 s, got inf"),
        ("duration: 0.0005\n", "must be at least one time_step"),
        ("time_step: 0\n", "time_step must be finite and > 0 s, got 0.0"),
        ("time_step: -0.001\n", "time_step must be finite and > 0 s, got -0.001"),
        (
            "simulator_config: {max_step_size: 0}\n",
            "simulator_config.max_step_size must be finite and > 0 s",
        ),
        (
            "simulator_config: {integration_scheme: bogus}\n",
            "simulator_config.integration_scheme must be one of",
        ),
        ("simulator_config: {speed: 1}\n", "simulator_config.speed: unknown key"),
        ("integrator_step: 0.001\n", "integrator_step: removed; use Drake's"),
        ("integrator: radau3\n", "integrator: removed; use Drake's simulator_config"),
        (
            "dynamic_allocation: {limits: !NoSuchLimits {}}\n",
            "dynamic_allocation.limits: unknown tag !NoSuchLimits (one of"
            " !ConfigurationLimits, !ScriptedLimits)",
        ),
        (
            "dynamic_allocation: {limits: !ScriptedLimits {initial: [1]}}\n",
            "dynamic_allocation.limits.initial: unknown key",
        ),
        (
            "dynamic_allocation: {limits: sometimes}\n",
            "dynamic_allocation.limits must be one of configuration, scripted",
        ),
        (
            "dynamic_allocation: {limits: configuration, initial_limits: [1]}\n",
            "initial_limits and limit_changes belong to limits: !ScriptedLimits",
        ),
        ("carry: {distance: 1}\n", "carry.distance: unknown key"),
        ("arms: [{name: a, reach: 1}]\n", "arms[0].reach: unknown key"),
        ("log_period: 0\n", "log_period must be finite and > 0 s"),
        ("beta: [0.2, 0.3, 0.5]\n", "beta must have one entry per arm (2) or none"),
        ("lam: [1.0]\n", "lam must have one entry per arm (2) or none"),
        ("object_mass: -2.0\n", "object_mass must be finite and > 0 kg"),
        ("checks: {position_error_m: 0}\n", "checks.position_error_m must be"),
        ("speed: 3\n", "speed"),
    ],
)
def test_bad_scenarios_are_named_in_one_line(text, message):
    with pytest.raises(ValueError) as raised:
        load_scenario(data=text)
    assert message in str(raised.value)
    assert "\n" not in str(raised.value)


def test_a_syntax_error_names_the_file_and_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("beta: [0.5, 0.5]\narms:\n  - name: [\n")
    with pytest.raises(ValueError, match=r"broken.yaml: .* at line \d+, column \d+"):
        load_scenario(path)


def test_scenarios_round_trip_through_their_yaml_text():
    for scenario in (
        Scenario(),
        capacity_drop_scenario(Scenario(beta=[0.7, 0.3], lam=[1.0, 0.0])),
        carry_scenario(Scenario(object_mass=4.0, duration=2.0)),
    ):
        text = scenario_to_yaml(scenario)
        assert load_scenario(data=text) == scenario
    assert Scenario(duration=2.0) != Scenario()
    assert Scenario(beta=[0.6, 0.4]) != Scenario()


def test_model_paths_resolve_relative_to_the_file(tmp_path):
    models = tmp_path / "my_models"
    models.mkdir()
    beam = Scenario().object_model.replace("package://coopdrake_models/", "")
    from coopdrake.models import PACKAGE_XML

    (models / "beam.sdf").write_text((PACKAGE_XML.parent / beam).read_text())
    (tmp_path / "s.yaml").write_text("object_model: my_models/beam.sdf\n")
    scenario = load_scenario(tmp_path / "s.yaml")
    assert scenario.object_model == (models / "beam.sdf").as_uri()
    resolve_scenario(scenario)  # the model parses from there


def test_an_empty_beta_resolves_to_the_zero_offset_weights():
    resolved = resolve_scenario(Scenario(beta=[]))
    assert resolved.beta == pytest.approx([0.5, 0.5], abs=1e-12)
    shifted = Scenario(beta=[])
    shifted.arms[1].grasp_frame = "grasp1"
    with pytest.raises(ValueError, match="grasp frames 'grasp1' and 'grasp1' are 0 cm"):
        resolve_scenario(shifted)
    assert zero_offset_weights([[0, -0.4, 0], [0, 0.4, 0]]).tolist() == resolved.beta


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda s: setattr(s.arms[1], "grasp_frame", "grasp1"), "are 0 cm apart"),
        (
            lambda s: (
                s.arms.append(ArmConfig(name="arm3", grasp_frame="grasp3")),
                setattr(s, "beta", []),
            ),
            "arm3.grasp_frame: the object has no frame 'grasp3'",
        ),
        (
            lambda s: setattr(s, "object_model", "package://coopdrake_models/no.sdf"),
            "object_model: package://coopdrake_models/no.sdf does not resolve",
        ),
        (lambda s: setattr(s, "beta", [0.7, 0.5]), "beta must sum to 1, got 1.2"),
    ],
)
def test_resolving_checks_the_object_model_and_weights(change, message):
    scenario = Scenario()
    change(scenario)
    with pytest.raises(ValueError, match=message):
        resolve_scenario(scenario)


def test_resolving_keeps_everything_else():
    scenario = dataclasses.replace(Scenario(beta=[0.6, 0.4]), duration=1.0)
    assert resolve_scenario(scenario) == scenario


def test_files_of_the_earlier_schema_load_with_their_shorthands():
    legacy = load_scenario(
        data="dynamic_allocation:\n"
        "  limits: scripted\n"
        "  initial_limits: [50, 50, 50, 10, 10, 10, 50, 50, 40, 10, 10, 10]\n"
        "  limit_changes: [{start: 1.0, arm: 2, axis: f_z, value: 12.0}]\n"
    )
    assert legacy == capacity_drop_scenario(Scenario())
    limits = legacy.dynamic_allocation.limits
    assert isinstance(limits, ScriptedLimits) and limits.changes_end == 1.0
    assert isinstance(
        load_scenario(
            data="dynamic_allocation: {limits: configuration}\n"
        ).dynamic_allocation.limits,
        ConfigurationLimits,
    )


def test_the_default_simulator_config_is_fixed_step_explicit_euler():
    config = Scenario().simulator_config
    assert (config.integration_scheme, config.max_step_size) == ("explicit_euler", 1e-3)
    assert not config.use_error_control
    assert not getattr(config, "publish_every_time_step", False)  # gone in newer Drake
    # Drake's own default would change results: RK3 with error control.
    assert SimulatorConfig().integration_scheme == "runge_kutta3"


@pytest.mark.parametrize(
    "limits, message",
    [
        ("!ScriptedLimits {}", "limits.initial_limits must have 12 entries"),
        (
            "!ScriptedLimits {initial_limits: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],"
            " limit_changes: [{arm: 3}]}",
            "limits.limit_changes[0]: arm must be 1..2",
        ),
        (
            "!ScriptedLimits {initial_limits: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0]}",
            "limits.initial_limits must be finite and > 0",
        ),
    ],
)
def test_a_missing_or_bad_tagged_field_is_named(limits, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        load_scenario(data=f"dynamic_allocation: {{limits: {limits}}}\n")


def test_overrides_layer_onto_the_scenario():
    base = load_scenario(data="checks: {position_error_m: 0.01}\ncarry: {start: 2.0}\n")
    layered = with_overrides(base, {"checks.force_error_N": 0.3, "carry.duration": 1.0})
    assert layered.checks.position_error_m == 0.01  # kept from the base
    assert layered.checks.force_error_N == 0.3
    assert (layered.carry.start, layered.carry.duration) == (2.0, 1.0)
    assert base.carry.duration == 3.0  # the base is not changed
    dynamic = with_overrides(
        capacity_drop_scenario(Scenario()),
        {"dynamic_allocation.limits.limit_changes.0.value": 20.0},
    )
    assert dynamic.dynamic_allocation.limits.limit_changes[0].value == 20.0
    assert dynamic.dynamic_allocation.limits.initial_limits[8] == 40.0
    with pytest.raises(ValueError, match="arms.5.q_nominal: no list entry 5"):
        with_overrides(base, {"arms.5.q_nominal": [0.0] * 7})
    with pytest.raises(ValueError, match="duration must be finite and > 0 s"):
        with_overrides(base, {"duration": -1.0})
