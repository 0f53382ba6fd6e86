"""Scenario loading: validation with one-line messages, round trips."""

import dataclasses
import re
from pathlib import Path

import pytest
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from coopdrake.diagrams.resolve import resolve_scenario
from coopdrake.diagrams.scenario import (
    ArmConfig,
    ConfigurationLimits,
    ContactConfig,
    DynamicNullSpace,
    LimitQP,
    MoorePenrose,
    Scenario,
    ScriptedLimits,
    WeightedInverse,
    load_scenario,
    require_resolved,
    scenario_to_yaml,
    with_overrides,
)
from coopdrake.experiments.commands import (
    capacity_drop_limits,
    capacity_drop_scenario,
    carry_scenario,
)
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
            "allocation.limits: unknown tag !NoSuchLimits (one of"
            " !ConfigurationLimits, !ScriptedLimits, !JointTorqueLimits)",
        ),
        (
            "allocation: !DynamicNullSpace {limits: !ScriptedLimits {initial: [1]}}\n",
            "allocation.limits.initial: unknown key",
        ),
        (
            "dynamic_allocation: {limits: sometimes}\n",
            "allocation.limits must be one of configuration, scripted",
        ),
        ("allocation: !DynamicNullSpace {K: 0}\n", "allocation.K must be finite"),
        (
            "allocation: !DynamicNullSpace {epsilon: 1.0}\n",
            "allocation.epsilon must lie in (0, 1), got 1.0",
        ),
        (
            "allocation: !WeightedInverse {}\nbeta: [0.5, 0.5]\n",
            "allocation: set either an allocation block or the top-level beta",
        ),
        (
            "allocation: !MoorePenrose {}\ncontact: {}\n",
            "allocation: point contacts (contact:) take their forces",
        ),
        (
            "time_step: 0.002\nplant_config: {time_step: 0.001}\n",
            "plant_config.time_step (0.001 s) must be left out or equal time_step",
        ),
        (
            "plant_config: {discrete_contact_approximation: tamsi}\n",
            "welded grasps are SAP weld constraints; tamsi has none",
        ),
        (
            "plant_config: {contact_model: soft}\n",
            "plant_config.contact_model must be one of",
        ),
        (
            "dynamic_allocation: {limits: configuration, initial_limits: [1]}\n",
            "initial_limits and limit_changes belong to limits: !ScriptedLimits",
        ),
        ("carry: {distance: 1}\n", "carry.distance: unknown key"),
        ("arms: [{name: a, reach: 1}]\n", "arms[a].reach: unknown key"),
        ("log_period: 0\n", "log_period must be finite and > 0 s"),
        (
            "beta: [0.2, 0.3, 0.5]\n",
            "allocation.beta must have one entry per arm (2) or none, got 3",
        ),
        ("lam: [1.0]\n", "allocation.lam must have one entry per arm (2) or none"),
        ("object_mass: -2.0\n", "object_mass must be finite and > 0 kg"),
        ("checks: {position_error_m: 0}\n", "checks: unknown key"),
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
    shares = DynamicNullSpace(beta=[0.7, 0.3], lam=[1.0, 0.0])
    for scenario in (
        Scenario(),
        Scenario(allocation=LimitQP(limits=capacity_drop_limits(2))),
        carry_scenario(Scenario(object_mass=4.0, duration=2.0)),
        resolve_scenario(Scenario(allocation=shares)),
    ):
        text = scenario_to_yaml(scenario)
        assert load_scenario(data=text) == scenario
    assert Scenario(duration=2.0) != Scenario()
    assert Scenario(allocation=WeightedInverse(beta=[0.6, 0.4])) != Scenario()


def test_the_allocation_block_is_the_only_representation():
    fields = {field.name for field in dataclasses.fields(Scenario)}
    assert {"beta", "lam", "dynamic_allocation"}.isdisjoint(fields)
    assert "allocation" in fields


@pytest.mark.parametrize(
    "text, expected",
    [
        ("beta: [0.6, 0.4]\n", WeightedInverse(beta=[0.6, 0.4])),
        ("beta: []\nlam: [1.0, 0.0]\n", WeightedInverse(beta=[], lam=[1.0, 0.0])),
        (
            "beta: [0.6, 0.4]\ndynamic_allocation: {K: 50.0, limits: configuration}\n",
            DynamicNullSpace(beta=[0.6, 0.4], K=50.0, limits=ConfigurationLimits()),
        ),
        ("dynamic_allocation: {epsilon: 0.1}\n", DynamicNullSpace(epsilon=0.1)),
        (
            "lam: [0.3, 0.7]\ndynamic_allocation: null\n",
            WeightedInverse(lam=[0.3, 0.7]),
        ),
    ],
)
def test_the_keys_of_earlier_files_are_read_into_the_allocation_block(text, expected):
    assert load_scenario(data=text).allocation == expected


def test_an_empty_beta_resolves_to_the_zero_offset_weights():
    resolved = resolve_scenario(Scenario(allocation=WeightedInverse(beta=[])))
    assert resolved.allocation.beta == pytest.approx([0.5, 0.5], abs=1e-12)
    shifted = Scenario(allocation=WeightedInverse(beta=[]))
    shifted.arms[1].grasp_frame = "grasp1"
    with pytest.raises(ValueError, match="grasp frames 'grasp1' and 'grasp1' are 0 cm"):
        resolve_scenario(shifted)
    zero_offset = zero_offset_weights([[0, -0.4, 0], [0, 0.4, 0]]).tolist()
    assert zero_offset == resolved.allocation.beta


def test_resolving_fills_in_the_command_s_strategy_and_its_shares():
    # The plate's three grasps: zero-offset shares 1/3 each, not 1/2.
    plate = load_scenario(
        Path(__file__).parents[2] / "examples/scenarios/plate_three_arms.yaml"
    )
    plate.allocation = None
    default = resolve_scenario(plate)
    assert isinstance(default.allocation, WeightedInverse)
    assert default.allocation.beta == pytest.approx([1 / 3] * 3, abs=1e-12)
    dynamic = resolve_scenario(plate, default_allocation=DynamicNullSpace(K=7.0))
    assert (type(dynamic.allocation), dynamic.allocation.K) == (DynamicNullSpace, 7.0)
    assert dynamic.allocation.beta == default.allocation.beta
    # A strategy without shares is left as it is.
    moore_penrose = resolve_scenario(Scenario(allocation=MoorePenrose(length_m=0.3)))
    assert moore_penrose.allocation == MoorePenrose(length_m=0.3)


def test_the_plant_config_is_drake_s_with_the_stack_s_choices_where_unset():
    welded = resolve_scenario(Scenario(time_step=2e-3, duration=1.0))
    config = welded.plant_config
    assert (config.time_step, config.discrete_contact_approximation) == (
        2e-3,
        "lagged",
    )
    assert config.contact_model == MultibodyPlantConfig().contact_model
    contact = resolve_scenario(
        load_scenario(
            data="contact: {}\nplant_config: {penetration_allowance: 0.002}\n"
        )
    )
    config = contact.plant_config
    assert (config.discrete_contact_approximation, config.contact_model) == (
        "sap",
        "point",
    )
    assert config.penetration_allowance == 0.002  # what the file set stays
    chosen = resolve_scenario(
        load_scenario(data="plant_config: {discrete_contact_approximation: similar}\n")
    )
    assert chosen.plant_config.discrete_contact_approximation == "similar"


def test_builders_refuse_a_scenario_that_was_not_resolved():
    with pytest.raises(ValueError, match="build_x needs a resolved scenario"):
        require_resolved(Scenario(), "build_x")
    with pytest.raises(ValueError, match="build_x needs a resolved scenario"):
        require_resolved(Scenario(allocation=WeightedInverse()), "build_x")
    require_resolved(resolve_scenario(Scenario()), "build_x")
    require_resolved(resolve_scenario(Scenario(contact=ContactConfig())), "build_x")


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


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda s: setattr(s.arms[1], "grasp_frame", "grasp1"), "are 0 cm apart"),
        (
            lambda s: s.arms.append(ArmConfig(name="arm3", grasp_frame="grasp3")),
            r"arms\[arm3\].grasp_frame: the object has no frame 'grasp3'",
        ),
        (
            lambda s: setattr(s, "object_model", "package://coopdrake_models/no.sdf"),
            "object_model: package://coopdrake_models/no.sdf does not resolve",
        ),
        (
            lambda s: setattr(s, "allocation", WeightedInverse(beta=[0.7, 0.5])),
            "allocation.beta must sum to 1, got 1.2",
        ),
        (
            lambda s: setattr(s, "allocation", LimitQP(beta=[0.5, 0.5], lam=[2, -1])),
            r"every entry of allocation.lam must lie in \[0, 1\]",
        ),
    ],
)
def test_resolving_checks_the_object_model_and_weights(change, message):
    scenario = Scenario()
    change(scenario)
    with pytest.raises(ValueError, match=message):
        resolve_scenario(scenario)


def test_resolving_keeps_everything_else():
    scenario = Scenario(allocation=WeightedInverse(beta=[0.6, 0.4]), duration=1.0)
    resolved = resolve_scenario(scenario)
    assert resolved.plant_config.time_step == scenario.time_step
    resolved.plant_config = scenario.plant_config
    assert resolved == scenario
    assert resolve_scenario(resolve_scenario(scenario)) == resolve_scenario(scenario)


def test_files_of_the_earlier_schema_load_with_their_shorthands():
    legacy = load_scenario(
        data="dynamic_allocation:\n"
        "  limits: scripted\n"
        "  initial_limits: [50, 50, 50, 10, 10, 10, 50, 50, 40, 10, 10, 10]\n"
        "  limit_changes: [{start: 1.0, arm: 2, axis: f_z, value: 12.0}]\n"
    )
    assert legacy == capacity_drop_scenario(Scenario())
    limits = legacy.allocation.limits
    assert isinstance(limits, ScriptedLimits) and limits.changes_end == 1.0
    assert isinstance(
        load_scenario(
            data="dynamic_allocation: {limits: configuration}\n"
        ).allocation.limits,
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
        load_scenario(data=f"allocation: !LimitQP {{limits: {limits}}}\n")


def test_overrides_layer_onto_the_scenario():
    base = load_scenario(
        data="impedance: {nullspace_stiffness: 4.0}\ncarry: {start: 2.0}\n"
    )
    layered = with_overrides(
        base, {"impedance.nullspace_damping": 0.3, "carry.duration": 1.0}
    )
    assert layered.impedance.nullspace_stiffness == 4.0  # kept from the base
    assert layered.impedance.nullspace_damping == 0.3
    assert (layered.carry.start, layered.carry.duration) == (2.0, 1.0)
    assert base.carry.duration == 3.0  # the base is not changed
    dynamic = with_overrides(
        capacity_drop_scenario(Scenario()),
        {"allocation.limits.limit_changes.0.value": 20.0},
    )
    assert dynamic.allocation.limits.limit_changes[0].value == 20.0
    assert dynamic.allocation.limits.initial_limits[8] == 40.0
    with pytest.raises(ValueError, match="arms.5.q_nominal: no list entry 5"):
        with_overrides(base, {"arms.5.q_nominal": [0.0] * 7})
    bad = with_overrides(base, {"duration": -1.0})  # checked when resolved
    with pytest.raises(ValueError, match="duration must be finite and > 0 s"):
        resolve_scenario(bad)


def test_an_override_of_beta_or_k_keeps_the_rest_of_the_allocation_block():
    block = DynamicNullSpace(
        beta=[0.55, 0.45], K=50.0, epsilon=0.05, limits=capacity_drop_limits(2)
    )
    base = Scenario(allocation=block)
    for path in ("beta", "allocation.beta"):
        shares = with_overrides(base, {path: [0.6, 0.4]}).allocation
        assert shares == dataclasses.replace(block, beta=[0.6, 0.4]), path
    gain = with_overrides(base, {"allocation.K": 80.0}).allocation
    assert gain == dataclasses.replace(block, K=80.0)
    lam = with_overrides(base, {"lam": [1.0, 0.0]}).allocation
    assert lam == dataclasses.replace(block, lam=[1.0, 0.0])
    # The paths of earlier files: dynamic_allocation[.x] on the weighted
    # inverse makes it dynamic with its shares; null makes it static again.
    static = Scenario(allocation=WeightedInverse(beta=[0.7, 0.3], lam=[1.0, 0.0]))
    made_dynamic = with_overrides(static, {"dynamic_allocation.K": 30.0}).allocation
    assert made_dynamic == DynamicNullSpace(beta=[0.7, 0.3], lam=[1.0, 0.0], K=30.0)
    whole = with_overrides(static, {"dynamic_allocation": {"epsilon": 0.1}})
    assert whole.allocation == DynamicNullSpace(
        beta=[0.7, 0.3], lam=[1.0, 0.0], epsilon=0.1
    )
    made_static = with_overrides(base, {"dynamic_allocation": None}).allocation
    assert made_static == WeightedInverse(beta=[0.55, 0.45])
    with pytest.raises(ValueError, match="allocation.beta: unknown key"):
        with_overrides(Scenario(allocation=MoorePenrose()), {"beta": [0.5, 0.5]})


@pytest.mark.parametrize(
    "value, message",
    [
        ("3", "arms[left].tool_frame must be text, got a number"),
        ("true", "arms[left].tool_frame must be text, got true or false"),
        ("'3'", None),  # quoted: text
        ("tool", None),
    ],
)
def test_a_string_field_of_the_wrong_type_is_named_by_its_path(value, message):
    text = f"arms:\n- name: left\n  tool_frame: {value}\n- name: right\n"
    if message is None:
        (arm, _) = load_scenario(data=text).arms
        assert arm.tool_frame == value.strip("'")
    else:
        with pytest.raises(ValueError, match=re.escape(message)):
            load_scenario(data=text)


def test_two_grasps_in_one_place_name_both_fields():
    text = (
        "arms:\n- name: left\n  grasp_frame: grasp2\n"
        "- name: right\n  grasp_frame: grasp2\n"
    )
    with pytest.raises(ValueError) as raised:
        resolve_scenario(load_scenario(data=text))
    assert str(raised.value).startswith(
        "arms[left].grasp_frame and arms[right].grasp_frame: grasp frames 'grasp2'"
    )


#: Parameters of every shape a factory may take, with ints, floats and
#: signs that a conversion to float, a dropped level or a reordered list
#: would change.
SHAPED_PARAMETERS = {
    "shares": [0.8, 0.2],
    "gains": {"k_p": 50, "k_d": [1.5, -2.0], "nested": {"deep": [[1, 2], [3]]}},
    "scale": -3e-9,
    "count": 3,
}


def test_parameters_of_any_shape_load_dump_and_override():
    text = (
        "allocation: !Custom\n  factory: m:f\n  parameters:\n    shares: [0.8, 0.2]\n"
        "    gains: {k_p: 50, k_d: [1.5, -2.0], nested: {deep: [[1, 2], [3]]}}\n"
        "    scale: -3e-9\n    count: 3\n"
    )
    scenario = load_scenario(data=text)
    parameters = scenario.allocation.parameters
    assert parameters == SHAPED_PARAMETERS
    assert isinstance(parameters["count"], int)  # not made a float
    assert isinstance(parameters["scale"], float)  # YAML 1.1 text, a number
    # Scenario's == compares YAML texts, which a lost field would leave equal.
    reloaded = load_scenario(data=scenario_to_yaml(scenario)).allocation
    assert reloaded.parameters == SHAPED_PARAMETERS
    layered = with_overrides(scenario, {"allocation.parameters.shares": [0.3, 0.7]})
    assert layered.allocation.parameters == {**SHAPED_PARAMETERS, "shares": [0.3, 0.7]}
    assert scenario.allocation.parameters["shares"] == [0.8, 0.2]  # base unchanged
    assert with_overrides(scenario, {"duration": 1.0}).allocation == scenario.allocation


@pytest.mark.parametrize(
    "parameters, message",
    [
        ("{shares: [0.8, x]}", "allocation.parameters.shares[1] must be a number, or"),
        ("{gains: {k: true}}", "allocation.parameters.gains.k must be a number, or a"),
        ("{rot: !Rpy {deg: [0, 0, 1]}}", "allocation.parameters.rot takes no tag"),
        ("[0.8, 0.2]", "allocation.parameters must map names to values"),
        (
            "{gains: {k: [1, .nan]}}",
            "allocation.parameters.gains.k[1] must be a finite",
        ),
        ("{k: .inf}", "allocation.parameters.k must be a finite number, got inf"),
    ],
)
def test_parameters_that_are_not_numbers_are_named_by_their_path(parameters, message):
    text = f"allocation: !Custom {{factory: 'm:f', parameters: {parameters}}}\n"
    with pytest.raises(ValueError, match=re.escape(message)):
        load_scenario(data=text)
