import re
from pathlib import Path

from coopdrake.experiments.cli import make_parser
from coopdrake.experiments.commands import EXPERIMENTS
from coopdrake.experiments.flags import FLAGS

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
    assert len([line for line in snippet.splitlines() if line.strip()]) <= 12
    exec(compile(snippet, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "22.588" in printed and "2.33818" in printed  # case 2 h_1, case 3 f_z


def flag_table() -> str:
    """The README's table of shared flags, from the parsers: each group of
    flags that the same commands take, and those commands (the case
    commands, from ``commands.EXPERIMENTS``, named as one)."""
    commands = make_parser()._subparsers._group_actions[0].choices
    cases = set(EXPERIMENTS)
    groups = {}
    for flag in FLAGS:
        users = tuple(
            name
            for name, parser in commands.items()
            if f"--{flag}" in parser._option_string_actions
        )
        groups.setdefault(users, []).append(f"`--{flag}`")
    lines = ["| flags | commands |", "|---|---|"]
    for users, flags in groups.items():
        if len(users) == len(commands):
            who = "every command"
        elif cases <= set(users):
            who = ", ".join(
                ["the case commands", *(u for u in users if u not in cases)]
            )
        else:
            who = ", ".join(users)
        lines.append(f"| {' '.join(flags)} | {who} |")
    return "\n".join(lines)


def test_the_readme_s_flag_table_is_the_parsers():
    (table,) = re.findall(
        r"<!-- flags:begin -->\n(.*?)\n<!-- flags:end -->",
        (ROOT / "README.md").read_text(),
        re.S,
    )
    assert table == flag_table()


def test_the_flag_table_sees_a_flag_a_command_gains():
    parser = make_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert "--no-html" not in commands["control"]._option_string_actions
    assert "| `--no-html` | the case commands, robots |" in flag_table()
