"""Scenario loading: validation with one-line messages, round trips."""

import dataclasses

import pytest

from coopdrake.diagrams.cooperative_stack import resolve_scenario
from coopdrake.diagrams.scenario import (
    ArmConfig,
    Scenario,
    load_scenario,
    scenario_to_yaml,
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
        ("integrator_step: 0\n", "integrator_step must be finite and > 0 s"),
        ("log_period: 0\n", "log_period must be finite and > 0 s"),
        ("integrator: bogus\n", "integrator must be one of"),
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
