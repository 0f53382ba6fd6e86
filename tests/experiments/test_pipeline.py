"""The one scenario pipeline: a command's file is validated once, each case
resolved (and so validated) once, and nothing downstream does either again."""

from pathlib import Path

import pytest

import coopdrake.diagrams.resolve
from coopdrake.diagrams.cooperative_stack import build_cooperative_stack
from coopdrake.diagrams.scenario import Scenario, scenario_to_yaml
from coopdrake.diagrams.squeeze_stack import build_squeeze_stack
from coopdrake.experiments import pipeline
from coopdrake.experiments.cli import make_parser
from coopdrake.experiments.lcm_control import build_control_stack
from coopdrake.experiments.settings import CaseScenario
from tests.cases import planned

SCENARIOS = Path(__file__).resolve().parents[2] / "examples" / "scenarios"


@pytest.fixture
def calls(monkeypatch):
    """Counts of Scenario.validate (any schema) and of resolve_scenario."""
    counts = {"validate": 0, "resolve": 0}
    validate, resolve = Scenario.validate, pipeline.resolve_scenario

    def counted_validate(self):
        counts["validate"] += 1
        validate(self)

    def counted_resolve(scenario, **kwargs):
        counts["resolve"] += 1
        return resolve(scenario, **kwargs)

    monkeypatch.setattr(Scenario, "validate", counted_validate)
    monkeypatch.setattr(pipeline, "resolve_scenario", counted_resolve)
    return counts


def forbid_validation_and_resolution(monkeypatch):
    def refuse(*_, **__):
        raise AssertionError("validated or resolved again")

    for schema in (Scenario, CaseScenario):
        monkeypatch.setattr(schema, "validate", refuse)
    monkeypatch.setattr(coopdrake.diagrams.resolve, "resolve_scenario", refuse)
    monkeypatch.setattr(pipeline, "resolve_scenario", refuse)


def test_a_command_validates_its_file_once_and_resolves_each_case_once(calls):
    arguments = make_parser().parse_args(
        ["hold-beam", "--scenario", str(SCENARIOS / "sec_v_beam.yaml")]
        + ["--duration", "0.7", "--beta", "0.6", "0.4"]
    )
    cases = pipeline.plan_command(arguments)
    # One case (--beta chooses it); CaseScenario.validate runs Scenario's.
    assert [name for name, _ in cases] == ["beta_0.6-0.4_lam_0.6-0.4"]
    assert calls == {"validate": 2, "resolve": 1}  # the file, then the case
    (_, case), = cases  # fmt: skip
    assert case.duration == 0.7 and case.allocation.beta == [0.6, 0.4]


def test_the_three_sec_v_cases_are_resolved_once_each(calls):
    arguments = make_parser().parse_args(["hold-beam"])
    cases = pipeline.plan_command(arguments)
    assert len(cases) == 3
    assert calls == {"validate": 3, "resolve": 3}  # the default base is not read


def test_a_worker_reads_a_case_back_without_validating_it(monkeypatch):
    case = planned(command="capacity-drop")
    text = scenario_to_yaml(case)
    forbid_validation_and_resolution(monkeypatch)
    assert scenario_to_yaml(pipeline.case_from_yaml(text)) == text
    with pytest.raises(ValueError, match="a worker needs a resolved scenario"):
        pipeline.case_from_yaml(scenario_to_yaml(CaseScenario()))


def test_the_builders_neither_validate_nor_resolve(monkeypatch):
    welded, contact = planned(), planned(command="squeeze-box")
    forbid_validation_and_resolution(monkeypatch)
    assert build_cooperative_stack(welded).arm_names == ["arm1", "arm2"]
    assert build_control_stack(welded).arm_names == ["arm1", "arm2"]
    names = [arm.name for arm in contact.arms]
    assert build_squeeze_stack(contact).arm_names == names
