"""tests/mutation.py's own logic: which tests cover a module, how a
cosmic-ray session is scored (no mutant is run here)."""

import json
from pathlib import Path

from tests import mutation


def test_a_module_s_covering_tests_are_its_layer_s_importers_its_own_first():
    tests = mutation.covering_tests(Path("systems/wrench_convention.py"))
    assert tests[0] == Path("tests/systems/test_wrench_convention.py")
    assert all(test.parts[1] == "systems" for test in tests)
    wider = mutation.covering_tests(
        Path("systems/wrench_convention.py"), every_layer=True
    )
    assert set(tests) < set(wider)
    assert Path("tests/diagrams/test_cooperative_plant.py") in wider


def dump_row(operator: str, line: int, outcome: str | None) -> str:
    job = {"mutations": [{"operator_name": operator, "occurrence": 0,
                          "start_pos": [line, 0]}]}  # fmt: skip
    result = None if outcome is None else {"test_outcome": outcome}
    return json.dumps([job, result])


def test_a_session_is_scored_without_its_equivalent_mutants(monkeypatch):
    source = "a = 1\nb = -a\nc = 3\n"
    monkeypatch.setattr(
        mutation, "equivalent_lines",
        lambda: {("m.py", "core/NumberReplacer", "c = 3"): "never read"},
    )  # fmt: skip
    dump = "\n".join(
        [
            dump_row("core/NumberReplacer", 1, "killed"),
            dump_row("core/ReplaceUnaryOperator_Delete_USub", 2, "survived"),
            dump_row("core/NumberReplacer", 3, "survived"),  # equivalent
            dump_row("core/NumberReplacer", 3, "killed"),  # same line: counts
            dump_row("core/NumberReplacer", 1, "incompetent"),
        ]
    )
    record = mutation.session_record(Path("m.py"), [], dump, source, 1.0)
    assert record["outcomes"] == {"killed": 2, "survived": 1, "incompetent": 1}
    assert record["killed_fraction"] == 2 / 3
    assert [s["line"] for s in record["survivors"]] == ["a = 1", "b = -a"]
    assert [e["reason"] for e in record["equivalent"]] == ["never read"]
    line = mutation.summary_line("m.py", record["outcomes"], 1.0)
    assert line == "m.py: 66.7 % killed (2 of 3, 1 incompetent or not run, 1 s)"


DOCS = """intro
<!-- scores:begin -->
| module | killed | mutants (counted) | equivalent | run time |
|---|---|---|---|---|
| `systems/a.py` | 75.0 % | 8 (+2 not run or incompetent) | 1 | 3 min |
| `systems/b.py` | 100.0 % | 5 | 0 | 1 min |
| **systems/ (these modules)** | 84.6 % | 13 (+2 not run or incompetent) | 1 |  |
<!-- scores:end -->
<!-- equivalents:begin -->
- `systems/a.py` line 3, core/X: `x`. Why a.
- `systems/b.py` line 4, core/Y: `y`. Why b.
<!-- equivalents:end -->
tail
"""


def test_docs_keep_the_rows_of_modules_without_a_record(monkeypatch, tmp_path):
    rows = mutation.table_rows(DOCS)
    assert [row["module"] for row in rows] == ["systems/a.py", "systems/b.py"]
    assert rows[0]["outcomes"] == {"killed": 6, "survived": 2, "not run": 2}
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs/testing.md").write_text(DOCS)
    monkeypatch.setattr(mutation, "ROOT", tmp_path)
    record = {"module": "systems/b.py", "outcomes": {"killed": 3, "survived": 1},
              "equivalent": [], "seconds": 120.0}  # fmt: skip
    mutation.write_docs([record])
    text = (tmp_path / "docs/testing.md").read_text()
    assert (
        "| `systems/a.py` | 75.0 % | 8 (+2 not run or incompetent) | 1 | 3 min |"
        in text
    )
    assert "| `systems/b.py` | 75.0 % | 4 | 0 | 2 min |" in text
    # 6 + 3 killed of 12 counted, a's equivalent kept, b's reason gone.
    assert "| **systems/ (these modules)** | 75.0 % | 12 (+2 not run" in text
    assert "Why a." in text and "Why b." not in text
    assert text.startswith("intro\n") and text.endswith("tail\n")
