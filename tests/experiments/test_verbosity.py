"""--quiet and --verbose (experiments/verbosity.py): a quiet command prints
its errors and its result only; Dask's INFO lines need --verbose."""

import logging
import subprocess

import pytest

from coopdrake.experiments import verbosity
from tests.commands import COOPDRAKE, coopdrake


@pytest.fixture
def restored():
    yield
    verbosity.configure()


@pytest.mark.usefixtures("restored")
@pytest.mark.parametrize(
    "flags, dask, ours",
    [
        ({}, logging.WARNING, logging.WARNING),
        ({"verbose": True}, logging.INFO, logging.WARNING),
        ({"quiet": True}, logging.ERROR, logging.ERROR),
    ],
)
def test_each_setting_sets_the_loggers_levels(flags, dask, ours):
    verbosity.configure(**flags)
    assert verbosity.dask_log_level() == dask
    assert logging.getLogger("distributed").level == dask
    assert logging.getLogger("coopdrake").level == ours
    assert logging.getLogger("drake").level == ours
    assert verbosity.quiet() == flags.get("quiet", False)


@pytest.mark.usefixtures("restored")
def test_a_quiet_hold_prints_its_table_and_nothing_else(tmp_path):
    result = coopdrake("hold", "--duration", "0.6", "--no-html", "--no-plots",
                       "--out", tmp_path, "--quiet")  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # no progress lines
    lines = result.stdout.splitlines()
    assert lines[0].startswith("case ") and len(lines) == 3  # header, 2 arms
    assert "wrote" not in result.stdout
    loud = coopdrake("hold", "--duration", "0.6", "--no-html", "--no-plots",
                     "--out", tmp_path)  # fmt: skip
    assert "hold case 1/1" in loud.stderr and "wrote" in loud.stdout


def test_quiet_and_verbose_exclude_each_other(tmp_path):
    result = coopdrake("hold", "--quiet", "--verbose", "--out", tmp_path)
    assert result.returncode == 2
    assert "not allowed with argument" in result.stderr


STUDY = """strategies:
  zero_offset: !WeightedInverse {}
  dynamic: !DynamicNullSpace {}
  moore_penrose: !MoorePenrose {}
scenarios:
  beam: {command: hold, overrides: {duration: 0.6}}
  heavier: {command: hold, overrides: {duration: 0.6, object_mass: 4.0}}
trials: 2
seed: 0
"""


def test_a_quiet_study_of_18_cases_prints_at_most_20_lines(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(STUDY)
    result = subprocess.run(
        [COOPDRAKE, "compare", study, "--workers", "2", "--no-plots", "--out",
         tmp_path / "out", "--quiet"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    printed = (result.stdout + result.stderr).splitlines()
    assert len(printed) <= 20, printed
    assert f"18 of 18 cases finished; wrote {tmp_path}/out/comparison.md" in printed
