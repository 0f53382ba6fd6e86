import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def coopdrake(*arguments, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "coopdrake.diagrams.cli", *arguments],
        capture_output=True,
        text=True,
        cwd=cwd,
    )


def test_the_console_script_is_installed():
    assert (Path(sys.executable).parent / "coopdrake").exists()


def test_hold_beam_writes_the_case_files_and_summary(tmp_path):
    result = coopdrake(
        "hold-beam",
        "--beta",
        "0.7",
        "0.3",
        "--lam",
        "1",
        "0",
        "--duration",
        "1.2",
        "--out",
        str(tmp_path),
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    (case,) = summary["cases"]
    assert case["beta"] == [0.7, 0.3] and case["lam"] == [1.0, 0.0]
    desired = np.array([arm["desired"] for arm in case["arms"]])
    np.testing.assert_allclose(desired[:, 2], [23.382, 10.021], atol=5e-4)
    for key in ("max_grasp_residual", "beam_position_error_m", "real_time_factor"):
        assert key in case
    name = case["name"]
    for suffix in (".png", ".npz", ".html"):
        assert (tmp_path / f"{name}{suffix}").stat().st_size > 1000
    assert (tmp_path / "diagram.dot").exists() and (tmp_path / "allocator.dot").exists()
    assert (tmp_path / "diagram.svg").exists()
    assert "arm1" in result.stdout and "23.382" in result.stdout


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["hold-beam", "--speed", "3"], "unrecognized arguments: --speed"),
        (["hold-beam", "--beta", "0.7", "0.5"], "--beta must sum to 1, got 1.2"),
        (["hold-beam", "--beta", "0.7"], "expected 2 arguments"),
        (
            ["hold-beam", "--beta", "0.5", "0.5", "--lam", "2", "-1"],
            "--lam must lie in",
        ),
        (["hold-beam", "--lam", "1", "0"], "--lam needs --beta"),
        (["hold-beam", "--duration", "-1"], "--duration must be > 0"),
        (["carry-beam", "--scenario", "missing.yaml"], "missing.yaml: no such file"),
        (["dance"], "invalid choice: 'dance'"),
    ],
)
def test_bad_input_ends_in_one_line_and_exit_2(tmp_path, arguments, message):
    result = coopdrake(*arguments, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr
    assert result.stderr.strip().count("\n") == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out" / "summary.json").exists()


def test_a_malformed_scenario_file_is_named(tmp_path):
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("beta: [0.5, 0.5]\nunknown_key: 1\n")
    result = coopdrake("hold-beam", "--scenario", str(scenario), "--out", str(tmp_path))
    assert result.returncode == 2
    assert "bad.yaml" in result.stderr and "unknown_key" in result.stderr
    assert result.stderr.strip().count("\n") == 0


def test_an_unwritable_output_folder_is_named(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = coopdrake("hold-beam", "--duration", "0.1", "--out", str(blocker / "out"))
    assert result.returncode == 2
    assert "is not writable" in result.stderr
    assert result.stderr.strip().count("\n") == 0
