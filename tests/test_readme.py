import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    blocks = re.findall(r"```\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)
    return [block for block in blocks if block.startswith("python3 -m venv")]


def test_readme_opens_with_exactly_two_set_up_commands():
    main_job, tests = readme_commands()
    assert "pip install" in main_job and "pip install" in tests
    assert "pytest" in tests


def test_ci_runs_the_readme_test_command_verbatim():
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert readme_commands()[1] in ci_lines
