"""The layers, visible in the folders: systems/ <- diagrams/ <- experiments/
and analysis/ (arrows point down only), functions kept short everywhere,
and no module reaching into another's private helpers."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Libraries of the application (command line, cluster, plots, progress).
APPLICATION_LIBRARIES = {"argparse", "dask", "distributed", "matplotlib", "tqdm"}
#: What each shipped folder must not import (coopdrake.<folder>).
FORBIDDEN = {
    "systems": {"diagrams", "experiments", "analysis", "benchmarks", "tests"},
    "diagrams": {"experiments", "analysis", "benchmarks", "tests"},
    "analysis": {"experiments", "benchmarks", "tests"},
    "experiments": {"benchmarks", "tests"},
    "models": {"systems", "diagrams", "experiments", "analysis"},
}
MAX_FUNCTION_LINES = 60


def imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports, at any depth (inside functions too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def layer_violations(folder: str) -> list[str]:
    found = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        for module in imported_modules(path):
            top = module.split(".")[0]
            inner = module.split(".")[1] if module.startswith("coopdrake.") else None
            if inner in FORBIDDEN[folder] or top in {"benchmarks", "tests"}:
                found.append(f"{path.relative_to(ROOT)} imports {module}")
            if folder in ("systems", "diagrams") and top in APPLICATION_LIBRARIES:
                found.append(f"{path.relative_to(ROOT)} imports {module}")
    return found


@pytest.mark.parametrize("folder", sorted(FORBIDDEN))
def test_imports_point_down_the_layers_only(folder):
    assert layer_violations(folder) == []


def test_the_layer_check_sees_a_wrong_import():
    bad = ROOT / "diagrams" / "_layer_probe.py"
    bad.write_text(
        "def f():\n    import matplotlib\n    from coopdrake.experiments import cli\n"
    )
    try:
        assert sorted(layer_violations("diagrams")) == [
            "diagrams/_layer_probe.py imports coopdrake.experiments",
            "diagrams/_layer_probe.py imports matplotlib",
        ]
    finally:
        bad.unlink()


def long_functions(folders) -> list[str]:
    found = []
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > MAX_FUNCTION_LINES:
                        where = f"{path.relative_to(ROOT)}:{node.lineno}"
                        found.append(f"{where} {node.name} ({lines} lines)")
    return found


#: Every folder with Python code: the shipped packages, the benchmarks, the
#: tests and the examples.
EVERY_PACKAGE = [*FORBIDDEN, "benchmarks", "tests", "examples"]


def test_no_function_in_any_package_is_over_60_lines():
    assert long_functions(EVERY_PACKAGE) == []


def test_the_length_check_sees_a_long_function(tmp_path, monkeypatch):
    probe = ROOT / "systems" / "_length_probe.py"
    probe.write_text("def f():\n" + "    x = 1\n" * MAX_FUNCTION_LINES)
    try:
        assert long_functions(["systems"]) == [
            f"systems/_length_probe.py:1 f ({MAX_FUNCTION_LINES + 1} lines)"
        ]
    finally:
        probe.unlink()


def private_imports(folders) -> list[str]:
    """Every ``from coopdrake... import _name`` (or tests., benchmarks.) and
    every ``module._name`` attribute of an imported coopdrake module."""
    found = []
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            tree = ast.parse(path.read_text())
            modules = set()
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module:
                    ours = node.module.split(".")[0] in (
                        "coopdrake",
                        "tests",
                        "benchmarks",
                    )
                    for alias in node.names if ours else []:
                        if alias.name.startswith("_"):
                            found.append(
                                f"{path.relative_to(ROOT)} imports {alias.name}"
                            )
                        modules.add(alias.asname or alias.name)
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.Attribute)
                    and isinstance(node.value, ast.Name)
                    and node.value.id in modules
                    and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                ):
                    found.append(
                        f"{path.relative_to(ROOT)} uses {node.value.id}.{node.attr}"
                    )
    return found


def test_no_module_uses_another_s_private_helper():
    assert private_imports(EVERY_PACKAGE) == []


def test_the_runner_does_not_know_which_stack_it_runs():
    text = (ROOT / "experiments" / "runner.py").read_text()
    for name in ("CooperativeStack", "SqueezeStack", "contact", "isinstance(stack"):
        assert name not in text, name


def spelled_signal_names(folders) -> list[str]:
    """Every string literal, outside ``diagrams/signals.py``, that is the
    name of a logged signal (``signals``' constants)."""
    from coopdrake.diagrams import signals

    names = {
        value
        for key, value in vars(signals).items()
        if key.isupper() and isinstance(value, str)
    }
    found = []
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Constant) and node.value in names:
                    where = f"{path.relative_to(ROOT)}:{node.lineno}"
                    found.append(f"{where} {node.value!r}")
    return found


def test_the_readers_of_the_logs_name_signals_by_their_constants():
    # Not systems/, diagrams/ and examples/strategies/ (your own strategy is
    # a system): a system's port may share a signal's name.
    readers = ["experiments", "analysis", "benchmarks", "examples"]
    found = spelled_signal_names(readers)
    assert [
        where for where in found if not where.startswith("examples/strategies/")
    ] == []


def test_the_signal_check_sees_a_spelled_name():
    probe = ROOT / "analysis" / "_signal_probe.py"
    probe.write_text('def f(log):\n    return log["arm_wrenches"]\n')
    try:
        assert spelled_signal_names(["analysis"]) == [
            "analysis/_signal_probe.py:2 'arm_wrenches'"
        ]
    finally:
        probe.unlink()
