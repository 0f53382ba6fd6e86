"""The documentation against the code: the README's size and commands, the
scenario reference's fields, the links between the pages."""

import dataclasses
import re
import typing
from pathlib import Path

import pytest

from coopdrake.diagrams.config_yaml import field_types, union_options
from coopdrake.experiments.cli import make_parser
from coopdrake.experiments.compare import SCENARIO_KEYS, STUDY_KEYS
from coopdrake.experiments.settings import CaseScenario
from coopdrake.experiments.sweep import SWEEP_KEYS

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
SCENARIO_PAGE = (ROOT / "docs" / "scenario.md").read_text()


def schema_classes(root=CaseScenario) -> list:
    """Every dataclass reachable from ``root`` through field types and
    tagged unions (Drake's own structs left out: Drake documents them)."""
    found, stack = [], [root]
    while stack:
        kind = stack.pop()
        if kind in found or not dataclasses.is_dataclass(kind):
            continue
        found.append(kind)
        stack.extend(kind.__mro__[1:])  # the cell under the settings
        for field_type in field_types(kind).values():
            for option in union_options(field_type):
                stack.extend(typing.get_args(option) or (option,))
    return found


def own_fields(kind) -> list[str]:
    """The fields a dataclass declares itself (not those of a base)."""
    return [
        field.name
        for field in dataclasses.fields(kind)
        if field.name in kind.__dict__.get("__annotations__", {})
    ]


def undocumented_fields(page: str, root=CaseScenario) -> list[str]:
    """``Class.field`` of every field that has no row in the section of the
    class that declares it (sections start at ``## `Class```)."""
    sections = dict(re.findall(r"(?ms)^## `(\w+)`\n(.*?)(?=^## |\Z)", page))
    return [
        f"{kind.__name__}.{name}"
        for kind in schema_classes(root)
        for name in own_fields(kind)
        if f"| `{name}` |" not in sections.get(kind.__name__, "")
    ]


def test_every_scenario_field_is_on_the_reference_page():
    assert undocumented_fields(SCENARIO_PAGE) == []
    for key in (*SWEEP_KEYS, *STUDY_KEYS, *SCENARIO_KEYS):
        assert f"| `{key}` |" in SCENARIO_PAGE, key


def test_a_field_added_without_documentation_is_reported():
    @dataclasses.dataclass
    class Extended(CaseScenario):
        # A new field nobody documented.
        new_gain: float = 1.0

    section = "\n## `Extended`\n\n| field | type | default | meaning |\n"
    missing = undocumented_fields(SCENARIO_PAGE + section, Extended)
    assert missing == ["Extended.new_gain"]
    documented = section + "| `new_gain` | `float` | `1.0` | A gain. |\n"
    assert undocumented_fields(SCENARIO_PAGE + documented, Extended) == []


def test_the_readme_is_short():
    assert len(README.splitlines()) <= 200


def test_the_readme_lists_exactly_the_commands_of_the_cli():
    (table,) = re.findall(
        r"<!-- commands:begin -->(.*?)<!-- commands:end -->", README, re.S
    )
    rows = dict(re.findall(r"^\| `coopdrake ([\w-]+)[^`]*` \| (.+) \|$", table, re.M))
    commands = make_parser()._subparsers._group_actions[0].choices
    assert sorted(rows) == sorted(commands)
    assert all(len(description) > 20 for description in rows.values())


def test_the_readme_scenario_example_loads_and_plans(tmp_path):
    (example,) = [
        block
        for block in re.findall(r"```yaml\n(.*?)\n```", README, re.S)
        if block.startswith("# coopdrake capacity-drop")
    ]
    path = tmp_path / "my_beam.yaml"
    path.write_text(example)
    from coopdrake.diagrams.scenario import DynamicNullSpace
    from coopdrake.experiments.cli import make_parser as parser
    from coopdrake.experiments.pipeline import plan_command

    arguments = parser().parse_args(["capacity-drop", "--scenario", str(path)])
    ((name, scenario),) = plan_command(arguments)
    assert name == "capacity-drop" and scenario.duration == 3.0
    assert isinstance(scenario.allocation, DynamicNullSpace)
    assert scenario.allocation.K == 100.0


@pytest.mark.parametrize(
    "page", ["README.md", *sorted(p.name for p in (ROOT / "docs").glob("*.md"))]
)
def test_every_local_link_resolves(page):
    path = ROOT / page if page == "README.md" else ROOT / "docs" / page
    for target in re.findall(r"\]\(([^)#]+)\)", path.read_text()):
        if target.startswith(("http://", "https://")):
            continue
        assert (path.parent / target).exists(), (page, target)


def test_every_test_the_validation_page_names_exists():
    text = (ROOT / "docs/validation.md").read_text()
    named, module = [], None
    for match in re.finditer(r"`(tests/[\w/]+\.py)(?:::(\w+))?`|`::(\w+)`", text):
        module = match.group(1) or module
        name = match.group(2) or match.group(3)
        source = (ROOT / module).read_text()
        if name:
            named.append(name)
            assert f"def {name}(" in source, (module, name)
    assert len(named) >= 20


@pytest.mark.parametrize(
    "notebook", sorted(p.name for p in (ROOT / "examples/tutorials").glob("*.ipynb"))
)
def test_tutorials_are_stored_without_outputs(notebook):
    import json

    cells = json.loads((ROOT / "examples/tutorials" / notebook).read_text())["cells"]
    code = [cell for cell in cells if cell["cell_type"] == "code"]
    assert code and all(not c["outputs"] and c["execution_count"] is None for c in code)
