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


def test_the_readme_python_example_runs(capsys):
    (snippet,) = re.findall(
        r"```python\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S
    )
    assert len([line for line in snippet.splitlines() if line.strip()]) <= 11
    exec(compile(snippet, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "22.588" in printed and "2.33818" in printed  # case 2 h_1, case 3 f_z
