"""The package as a user installs it: one coopdrake namespace, its version,
its own errata, and nothing that points outside the repository."""

import json
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import coopdrake
from tests.commands import COOPDRAKE

ROOT = Path(__file__).resolve().parents[1]
ERRATA = ROOT / "docs" / "errata.md"
# "errata item 5b", "errata items 1, 2, 3 and 3b", "errata items C1-C5".
ERRATA_CITATION = re.compile(
    r"errata\s+items?\s+((?:C?\d+[a-z]?(?:\s*(?:,|-|and)\s*)?)+)", re.I
)


def tracked_files() -> list[Path]:
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return [ROOT / name for name in listed if (ROOT / name).is_file()]


def text_of(path: Path) -> str:
    try:
        return path.read_text()
    except UnicodeDecodeError:
        return ""


def pyproject_version() -> str:
    with open(ROOT / "pyproject.toml", "rb") as file:
        return tomllib.load(file)["project"]["version"]


def test_version_agrees_with_pyproject_and_the_command():
    assert coopdrake.__version__ == pyproject_version()
    printed = subprocess.run(
        [COOPDRAKE, "--version"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert printed.strip() == f"coopdrake {pyproject_version()}"


def test_code_imports_only_the_coopdrake_namespace():
    bare = re.compile(r"^\s*(from|import)\s+(systems|diagrams|models)\b", re.M)
    offenders = [
        str(path.relative_to(ROOT))
        for path in tracked_files()
        if path.suffix == ".py" and bare.search(text_of(path))
    ]
    assert offenders == []


def test_nothing_refers_outside_the_repository():
    offenders = [
        str(path.relative_to(ROOT))
        for path in tracked_files()
        if "shared" + "/" in text_of(path)
    ]
    assert offenders == []


def cited_items(text: str) -> set[str]:
    items = set()
    for match in ERRATA_CITATION.finditer(text):
        tokens = re.findall(r"C?\d+[a-z]?", match.group(1))
        if "-" in match.group(1) and len(tokens) == 2 and tokens[0][0] == "C":
            first, last = (int(token[1:]) for token in tokens)
            tokens = [f"C{number}" for number in range(first, last + 1)]
        items.update(tokens)
    return items


def test_every_errata_citation_names_an_item_of_docs_errata():
    held = set(re.findall(r"^### Item (C?\d+[a-z]?):", ERRATA.read_text(), re.M))
    assert {"1", "2", "3", "3b", "4", "5", "5b", "6", "C1", "C5"} <= held
    cited = {}
    for path in tracked_files():
        if path.suffix in (".py", ".md") and path != ERRATA:
            for item in cited_items(text_of(path)):
                cited.setdefault(item, []).append(path.name)
    assert cited, "the code cites no errata item"
    missing = {item: files for item, files in cited.items() if item not in held}
    assert missing == {}
    assert cited_items("errata items C1-C3 and errata item 5b") == {
        "C1",
        "C2",
        "C3",
        "5b",
    }


def test_each_errata_item_names_a_test_that_exists():
    text = ERRATA.read_text()
    for path, name in re.findall(r"`(tests/[\w/]+\.py)::(\w+)`", text):
        assert f"def {name}(" in (ROOT / path).read_text(), (path, name)
    for name in re.findall(r"`::(\w+)`", text):
        assert any(
            f"def {name}(" in text_of(path) for path in (ROOT / "tests").rglob("*.py")
        ), name


def test_license_and_citation_are_there():
    assert "BSD 3-Clause" in (ROOT / "LICENSE").read_text()
    citation = (ROOT / "CITATION.cff").read_text()
    assert f'version: "{pyproject_version()}"' in citation
    for title in (
        "Dynamic load distribution in cooperative manipulation tasks",
        "Optimal hold and moving force/torque",
    ):
        assert title in citation


def test_a_regular_install_lives_beside_pypi_diagrams(tmp_path):
    """A fresh venv: PyPI's ``diagrams`` first, then ``pip install .``."""
    venv = tmp_path / "venv"
    python = venv / "bin" / "python"

    def run(*command, cwd=tmp_path):
        result = subprocess.run(command, cwd=cwd, capture_output=True, text=True)
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
        return result.stdout

    # The files git would ship, copied: the build leaves nothing in the tree.
    source = tmp_path / "coopdrake-src"
    for path in tracked_files():
        (source / path.relative_to(ROOT)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, source / path.relative_to(ROOT))
    # Without pip of its own (ensurepip takes seconds): this venv's pip,
    # found through the .pth line below, runs in it.
    run(sys.executable, "-m", "venv", "--without-pip", str(venv))
    pip = (python, "-m", "pip")
    # The dependencies come from this venv (a .pth line, after the new venv's
    # own site-packages), so only coopdrake and PyPI's diagrams are installed.
    site = Path(
        run(
            python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
        ).strip()
    )
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    run(*pip, "install", "-q", "diagrams")
    # One build: the wheel ``pip install .`` would build, installed.
    (wheel_dir := tmp_path / "wheel").mkdir()
    run(*pip, "wheel", "-q", "--no-deps", "-w", wheel_dir, source)
    (wheel,) = wheel_dir.glob("coopdrake-*.whl")
    run(*pip, "install", "-q", "--no-deps", str(wheel))
    imported = run(
        python,
        "-c",
        "import diagrams, diagrams.aws, coopdrake.experiments.cli, coopdrake.systems;"
        "import coopdrake; print(diagrams.__file__); print(coopdrake.__file__);"
        "print(coopdrake.__version__)",
    ).split()
    assert imported[0].endswith("site-packages/diagrams/__init__.py")
    assert imported[1].endswith("site-packages/coopdrake/__init__.py")
    assert imported[2] == pyproject_version()
    tops = {name.split("/")[0] for name in zipfile.ZipFile(wheel).namelist()}
    assert tops == {"coopdrake", f"coopdrake-{pyproject_version()}.dist-info"}

    out = tmp_path / "out"
    run(
        venv / "bin" / "coopdrake",
        "hold",
        "--duration",
        "0.3",
        "--no-html",
        "--out",
        out,
    )
    assert json.loads((out / "summary.json").read_text())["passed"]
