"""The layers, visible in the folders: systems/ <- diagrams/ <- experiments/
and analysis/ (arrows point down only), and builders kept short."""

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


def test_no_function_in_the_builders_or_the_application_is_over_60_lines():
    assert long_functions(["diagrams", "experiments", "analysis"]) == []


def test_the_runner_does_not_know_which_stack_it_runs():
    text = (ROOT / "experiments" / "runner.py").read_text()
    for name in ("CooperativeStack", "SqueezeStack", "contact", "isinstance(stack"):
        assert name not in text, name
