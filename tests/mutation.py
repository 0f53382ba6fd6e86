"""Mutation testing of named modules with cosmic-ray, each mutant against
the tests that cover its module (docs/testing.md).

    python -m tests.mutation systems/grasp.py diagrams/arm_model.py
    python -m tests.mutation systems/          # every module of a package

For each module: the covering tests are the test files (tests/**/test_*.py)
that import it by name (``coopdrake.systems.grasp``); cosmic-ray applies
each mutant to the file in place, runs those tests serially (``-x``, no
xdist, no notebooks), and restores the file. Scores exclude the mutants
that ``tests/data/equivalent_mutants.json`` lists as equivalent (matched
by module, operator and the mutated line's text, when they survive), each
with its reason.

Results go to ``tests/data/mutation/<module>.json`` (kept in the
repository, so that a score outlives the checkout that measured it: the
surviving mutants with their line) and one line per module and per package
on stdout. Cosmic-ray edits
the module on disk while it runs, so run it in a checkout of its own (a
clone with its own ``pip install -e '.[test]'``), never where other tests
run; the file is checked against its original at the end and restored if
a killed run left it changed.

Exit codes: 0 done, 2 bad input (a module that does not exist, or one no
test imports).
"""

import argparse
import contextlib
import json
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EQUIVALENTS = ROOT / "tests/data/equivalent_mutants.json"
RESULTS = ROOT / "tests/data/mutation"
#: A killed run's backup of the module it was mutating (not kept).
BACKUPS = ROOT / ".mutation"
#: Seconds a mutant's tests may take before it counts as killed (a mutant
#: that loops forever).
DEFAULT_TIMEOUT_S = 300.0


def dotted_name(module: Path) -> str:
    """``systems/grasp.py`` -> ``coopdrake.systems.grasp``."""
    return "coopdrake." + ".".join(module.with_suffix("").parts)


def covering_tests(module: Path, *, every_layer: bool = False) -> list[Path]:
    """The test files of the module's own layer (``tests/systems`` for
    ``systems/``; with ``every_layer``, of every layer) that import it by
    its dotted name (``from coopdrake.systems.grasp import ...``, ``import
    coopdrake.systems.grasp``) or from its package (``from coopdrake.systems
    import grasp``)."""
    name = dotted_name(module)
    package, _, leaf = name.rpartition(".")
    patterns = [
        re.compile(rf"^\s*(from|import)\s+{re.escape(name)}\b", re.MULTILINE),
        re.compile(
            rf"^\s*from\s+{re.escape(package)}\s+import\s+\(?[^)]*\b{leaf}\b",
            re.MULTILINE,
        ),
    ]
    found = [
        path.relative_to(ROOT)
        for path in (ROOT / "tests").rglob("test_*.py")
        if every_layer or path.parent.name == module.parts[0]
        if any(pattern.search(path.read_text()) for pattern in patterns)
    ]
    # The module's own test file first, then by layer: with -x a mutant
    # stops at its first failing test, so the quick unit tests go first.
    layers = ["systems", "diagrams", "analysis", "experiments"]

    def order(path: Path):
        layer = path.parts[1] if len(path.parts) > 2 else ""
        rank = layers.index(layer) if layer in layers else len(layers)
        return (path.name != f"test_{leaf}.py", rank, str(path))

    return sorted(found, key=order)


def equivalent_lines() -> dict:
    """(module, operator, stripped line) -> reason, from EQUIVALENTS."""
    entries = json.loads(EQUIVALENTS.read_text()) if EQUIVALENTS.exists() else []
    return {
        (entry["module"], entry["operator"], entry["line"].strip()): entry["reason"]
        for entry in entries
    }


def cosmic_ray(*arguments) -> subprocess.CompletedProcess:
    command = [Path(sys.executable).parent / "cosmic-ray", *map(str, arguments)]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True)


def restore_if_killed(module: Path) -> None:
    """Puts back the original of ``module`` that a killed run left in
    BACKUPS (cosmic-ray restores a file only when its run ends)."""
    backup = BACKUPS / (str(module).replace("/", ".") + ".original")
    if backup.exists():
        (ROOT / module).write_bytes(backup.read_bytes())
        backup.unlink()
        print(f"mutation: note: restored {module} from a killed run", file=sys.stderr)


@contextlib.contextmanager
def fork_server(folder: Path, timeout: float):
    """A tests/mutation_server.py serving in ``folder``: its socket's path."""
    path = folder / "server.socket"
    server = subprocess.Popen(
        [sys.executable, "-m", "tests.mutation_server", str(path), str(int(timeout))],
        cwd=ROOT,
    )
    try:
        while not path.exists():
            if server.poll() is not None:
                raise RuntimeError("the mutation fork server failed to start")
            time.sleep(0.1)
        yield path
    finally:
        server.kill()
        server.wait()


def run_module(module: Path, tests: list[Path], timeout: float, server: Path) -> dict:
    """Runs every mutant of ``module`` against ``tests``, each in a fork of
    ``server``; its record."""
    BACKUPS.mkdir(exist_ok=True)
    restore_if_killed(module)
    original = (ROOT / module).read_bytes()
    backup = BACKUPS / (str(module).replace("/", ".") + ".original")
    backup.write_bytes(original)
    test_command = " ".join(
        [
            str(Path(sys.executable)), str(ROOT / "tests/mutation_server.py"),
            str(server), "--", "-x", "-q",
            "-p", "no:cacheprovider", "-p", "no:nbmake", "-n", "0",
            "-o", "addopts=--import-mode=importlib",
            *map(str, tests),
        ]
    )  # fmt: skip
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coopdrake-mutation-") as folder:
        config, session = Path(folder) / "config.toml", Path(folder) / "session.sqlite"
        config.write_text(
            "[cosmic-ray]\n"
            f"module-path = {json.dumps(str(module))}\n"
            f"timeout = {timeout}\n"
            "excluded-modules = []\n"
            f"test-command = {json.dumps(test_command)}\n"
            '[cosmic-ray.distributor]\nname = "local"\n'
        )
        try:
            for step in ("init", "exec"):
                result = cosmic_ray(step, config, session)
                if result.returncode != 0:
                    raise RuntimeError(f"cosmic-ray {step}: {result.stderr.strip()}")
            dump = cosmic_ray("dump", session).stdout
        finally:
            if (ROOT / module).read_bytes() != original:
                (ROOT / module).write_bytes(original)
            backup.unlink()
    return session_record(
        module, tests, dump, original.decode(), time.perf_counter() - started
    )


def session_record(module: Path, tests, dump: str, source: str, seconds: float) -> dict:
    lines = source.splitlines()
    equivalents = equivalent_lines()
    outcomes, survivors, equivalent = Counter(), [], []
    for row in dump.splitlines():
        job, result = json.loads(row)
        (mutation,) = job["mutations"]
        line = lines[mutation["start_pos"][0] - 1]
        outcome = result["test_outcome"] if result else "not run"
        key = (str(module), mutation["operator_name"], line.strip())
        where = {
            "operator": mutation["operator_name"],
            "occurrence": mutation["occurrence"],
            "line_number": mutation["start_pos"][0],
            "line": line.strip(),
        }
        if key in equivalents and outcome == "survived":  # killed ones count
            equivalent.append({**where, "reason": equivalents[key]})
            continue
        outcomes[outcome] += 1
        if outcome != "killed":
            survivors.append({**where, "outcome": outcome})
    counted = outcomes["killed"] + outcomes["survived"]
    return {
        "module": str(module),
        "tests": [str(test) for test in tests],
        "outcomes": dict(outcomes),
        "killed_fraction": outcomes["killed"] / counted if counted else None,
        "equivalent": equivalent,
        "survivors": sorted(survivors, key=lambda s: s["line_number"]),
        "seconds": seconds,
    }


def modules_of(targets: list[str]) -> list[Path]:
    """The modules named (files, or every module of a package folder)."""
    modules = []
    for target in targets:
        path = Path(target)
        if (ROOT / path).is_dir():
            modules += sorted(
                p.relative_to(ROOT)
                for p in (ROOT / path).glob("*.py")
                if p.name != "__init__.py"
            )
        elif (ROOT / path).is_file() and path.suffix == ".py":
            modules.append(path)
        else:
            raise ValueError(f"{target}: not a module or package folder of {ROOT}")
    return modules


def write_docs(records: list[dict]) -> None:
    """The score and equivalent-mutant tables of docs/testing.md, from
    ``records`` (every module's, sorted by module); a row already there for
    a module with no record (measured before records were kept) stays."""
    docs = ROOT / "docs/testing.md"
    text = docs.read_text()
    recorded = {record["module"] for record in records}
    kept = [row for row in table_rows(text) if row["module"] not in recorded]
    rows = ["| module | killed | mutants (counted) | equivalent | run time |",
            "|---|---|---|---|---|"]  # fmt: skip
    packages, equivalents = defaultdict(Counter), Counter()
    entries = [
        (r["module"], Counter(r["outcomes"]), len(r["equivalent"]),
         f"{r['seconds'] / 60:.0f} min")
        for r in records
    ]  # fmt: skip
    entries += [(r["module"], r["outcomes"], r["equivalent"], r["time"]) for r in kept]
    for module, outcomes, equivalent, time_text in sorted(entries, key=lambda e: e[0]):
        packages[module.split("/")[0]].update(outcomes)
        equivalents[module.split("/")[0]] += equivalent
        rows.append(_row(f"`{module}`", outcomes, equivalent, time_text))
    for package, outcomes in sorted(packages.items()):
        name = f"**{package}/ (these modules)**"
        rows.append(_row(name, outcomes, equivalents[package], ""))
    reasons = [
        line
        for line in _section(text, "equivalents")
        if any(line.startswith(f"- `{row['module']}` ") for row in kept)
    ] + [
        f"- `{r['module']}` line {e['line_number']}, {e['operator']}: `{e['line']}`."
        f" {e['reason']}"
        for r in records
        for e in r["equivalent"]
    ]
    for name, lines in (("scores", rows), ("equivalents", reasons)):
        begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
        head, _, rest = text.partition(begin)
        _, _, tail = rest.partition(end)
        text = "\n".join([head + begin, *lines, end + tail])
    docs.write_text(text)


def _section(text: str, name: str) -> list[str]:
    """The lines between ``<!-- name:begin -->`` and ``<!-- name:end -->``."""
    _, _, rest = text.partition(f"<!-- {name}:begin -->")
    return rest.partition(f"<!-- {name}:end -->")[0].strip("\n").splitlines()


def table_rows(text: str) -> list[dict]:
    """The module rows of docs/testing.md's score table: module, outcomes
    (killed, survived and the rest, back from the score and the counts),
    equivalent count and run time."""
    pattern = re.compile(
        r"^\| `(?P<module>[^`]+)` \| (?P<score>[\d.]+) % \| (?P<counted>\d+)"
        r"(?: \(\+(?P<other>\d+) not run or incompetent\))? \| (?P<equivalent>\d+)"
        r" \| (?P<time>[^|]*) \|$"
    )
    rows = []
    for line in _section(text, "scores"):
        match = pattern.match(line)
        if match is None:
            continue
        counted = int(match["counted"])
        killed = round(float(match["score"]) / 100 * counted)
        outcomes = Counter(killed=killed, survived=counted - killed)
        if match["other"]:
            outcomes["not run"] = int(match["other"])
        rows.append({
            "module": match["module"], "outcomes": outcomes,
            "equivalent": int(match["equivalent"]), "time": match["time"].strip(),
        })  # fmt: skip
    return rows


def _row(name: str, outcomes: Counter, equivalent: int, time_text: str) -> str:
    killed, survived = outcomes.get("killed", 0), outcomes.get("survived", 0)
    counted = killed + survived
    score = f"{100 * killed / counted:.1f} %" if counted else "n/a"
    other = sum(outcomes.values()) - counted
    count = f"{counted}" + (f" (+{other} not run or incompetent)" if other else "")
    return f"| {name} | {score} | {count} | {equivalent} | {time_text} |"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("targets", nargs="*", help="modules or package folders")
    parser.add_argument(
        "--timeout", type=float, default=DEFAULT_TIMEOUT_S,
        help="seconds a mutant's tests may take (longer: killed)",
    )  # fmt: skip
    parser.add_argument(
        "--every-layer", action="store_true",
        help="also the tests of other layers that import the module (slower)",
    )  # fmt: skip
    parser.add_argument(
        "--docs", action="store_true",
        help="then rewrite docs/testing.md's tables from every record kept",
    )  # fmt: skip
    arguments = parser.parse_args(argv)
    try:
        modules = modules_of(arguments.targets) if arguments.targets else []
        plan = {
            module: covering_tests(module, every_layer=arguments.every_layer)
            for module in modules
        }
    except ValueError as error:
        print(f"mutation: error: {error}", file=sys.stderr)
        return 2
    uncovered = [str(module) for module, tests in plan.items() if not tests]
    if uncovered:
        print(
            f"mutation: error: no test imports {', '.join(uncovered)}", file=sys.stderr
        )
        return 2
    packages = defaultdict(Counter)
    with (
        tempfile.TemporaryDirectory(prefix="coopdrake-mutation-") as folder,
        fork_server(Path(folder), arguments.timeout) as server,
    ):
        for module, tests in plan.items():
            record = run_module(module, tests, arguments.timeout, server)
            RESULTS.mkdir(parents=True, exist_ok=True)
            out = RESULTS / (str(module).replace("/", ".") + ".json")
            out.write_text(json.dumps(record, indent=1) + "\n")
            packages[module.parts[0]].update(record["outcomes"])
            print(summary_line(str(module), record["outcomes"], record["seconds"]))
    for package, outcomes in packages.items():
        print(summary_line(f"{package}/ (all modules above)", outcomes, None))
    if arguments.docs:
        records = [json.loads(path.read_text()) for path in RESULTS.glob("*.json")]
        write_docs(sorted(records, key=lambda record: record["module"]))
    return 0


def summary_line(name: str, outcomes: Counter, seconds) -> str:
    killed, survived = outcomes.get("killed", 0), outcomes.get("survived", 0)
    counted = killed + survived
    score = f"{100 * killed / counted:.1f} %" if counted else "n/a"
    other = sum(outcomes.values()) - counted
    time_text = "" if seconds is None else f", {seconds:.0f} s"
    return (
        f"{name}: {score} killed ({killed} of {counted}"
        f"{f', {other} incompetent or not run' if other else ''}{time_text})"
    )


if __name__ == "__main__":
    sys.exit(main())
