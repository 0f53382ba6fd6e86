"""Hostile input: every bad file, flag and model is refused in one line with
exit 2 before anything is simulated or removed, names its field by path
(arms by name) and quotes no file's text; work is bounded."""

import json
import os
import re
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from coopdrake.experiments.outputs import LOCK_NAME, output_lock
from tests.commands import COOPDRAKE, coopdrake

MODELS = Path(__file__).resolve().parents[2] / "models"
ARMS = """arms:
- name: left
  model: {model}
  X_WA: {{translation: [0.0, -0.4, 0.0]}}
  q_nominal: {q_nominal}
  grasp_frame: grasp1
- name: right
  model: package://coopdrake_models/arm7_light.sdf
  X_WA: {{translation: [0.0, 0.4, 0.0]}}
  q_nominal: [0.0, -0.33, 0.0, -2.3, 0.0, 1.95, 0.0]
  grasp_frame: grasp2
"""
Q_NOMINAL = "[0.0, 0.2, 0.0, -1.8, 0.0, 1.15, 0.0]"


def arm7_with(folder: Path, old: str, new: str) -> str:
    """arm7.sdf with its first ``old`` replaced by ``new``; its URL."""
    text = (MODELS / "arm7.sdf").read_text()
    assert old in text
    path = folder / "arm7_edited.sdf"
    path.write_text(text.replace(old, new, 1))
    return path.as_uri()


def arms(folder: Path, *, edit=None, q_nominal: str = Q_NOMINAL) -> str:
    model = "package://coopdrake_models/arm7.sdf"
    if edit is not None:
        model = arm7_with(folder, *edit)
    return ARMS.format(model=model, q_nominal=q_nominal)


LINK1_MASS = "<mass>5.76</mass>"
LINK1_VISUAL = (
    '<visual name="link1_0_visual"><pose>0 0 0.10125 0 0 0</pose><geometry>'
    "<cylinder><radius>0.06</radius><length>0.2025</length></cylinder></geometry>"
)
#: (scenario text of ``folder``, the line's text): input that a build, not
#: the file's schema, rejected on the main before this issue, after it had
#: emptied --out; and input that ended in a traceback or a false exit 0.
LATE = {
    "stiffness": (
        lambda folder: "impedance: {stiffness: [1500, 1500, 1500, -5, 60, 60]}\n",
        "impedance.stiffness must be >= 0",
    ),
    "epsilon": (
        lambda folder: "allocation: !DynamicNullSpace {epsilon: 7}\n",
        "allocation.epsilon must lie in (0, 1), got 7.0",
    ),
    "q_nominal": (
        lambda folder: arms(folder, q_nominal="[0.0, 0.5, 0.0]"),
        "arms[left].q_nominal must have 7 entries (one per joint of",
    ),
    "missing_mesh": (
        lambda folder: arms(
            folder,
            edit=(
                LINK1_VISUAL,
                '<visual name="link1_0_visual"><geometry><mesh><uri>gone.obj</uri>'
                "</mesh></geometry>",
            ),
        ),
        "arms[left].model:",
    ),
    "unreachable": (
        lambda folder: arms(folder).replace("[0.0, -0.4, 0.0]", "[0.0, -0.4, 0.9]"),
        "arms[left] cannot reach its grasp within its joint limits",
    ),
    "negative_mass": (
        lambda folder: arms(folder, edit=(LINK1_MASS, "<mass>-1.2</mass>")),
        "link 'link1': mass -1.2 kg (must be finite and >= 0)",
    ),
    "nan_mass": (
        lambda folder: arms(folder, edit=(LINK1_MASS, "<mass>nan</mass>")),
        "link 'link1': mass nan kg (must be finite and >= 0)",
    ),
    "nan_pose": (
        lambda folder: "X_WO: {translation: [.nan, 0.0, 0.4]}\n",
        "X_WO: translation and rotation must be finite",
    ),
    "zero_axis": (
        lambda folder: (
            "X_WO: {rotation: !AngleAxis {angle_deg: 30, axis: [0, 0, 0]}}\n"
        ),
        "X_WO.rotation: not a rotation",
    ),
    "tiny_time_step": (
        lambda folder: "time_step: 1.0e-300\n",
        "plant steps of time_step 1e-300 s, over the bound of 1e+08: shorten",
    ),
    "carry": (
        lambda folder: "carry: {displacement: [0, 0.1, 0], start: 0.2, duration: 0}\n",
        "carry.duration must be finite and > 0 s, got 0",
    ),
    "duplicate_key": (
        lambda folder: "duration: 1.0\nlog_period: 0.01\nduration: 2.0\n",
        "duplicate key 'duration' at line 3 (first at line 1)",
    ),
    "wrong_kind": (
        lambda folder: "arms: left and right\n",
        "arms must be a list",
    ),
}


@pytest.fixture(scope="module")
def good_hold(tmp_path_factory) -> Path:
    """A folder with a finished, passing 0.3 s hold."""
    out = tmp_path_factory.mktemp("good") / "out"
    result = coopdrake("hold", "--duration", 0.3, "--no-html", "--out", out)
    assert result.returncode == 0, result.stderr
    return out


def snapshot(folder: Path) -> dict:
    return {path.name: path.read_bytes() for path in folder.iterdir()}


@pytest.mark.parametrize("name", sorted(LATE))
def test_bad_input_exits_2_and_leaves_a_good_folder_byte_for_byte(
    tmp_path, good_hold, name
):
    text, message = LATE[name]
    out = tmp_path / "out"
    shutil.copytree(good_hold, out)
    before = snapshot(out)
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("duration: 0.3\n" * (name != "duplicate_key") + text(tmp_path))
    begin = time.monotonic()
    result = coopdrake("hold", "--scenario", scenario, "--no-html", "--out", out)
    assert result.returncode == 2, result.stderr
    (line,) = [line for line in result.stderr.splitlines() if line.strip()]
    assert line.startswith("coopdrake: error: ") and message in line, line
    assert time.monotonic() - begin < 10.0  # nothing simulated
    assert snapshot(out) == before


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["hold", "--duration", "1e12"],
         "1e+15 plant steps of time_step 0.001 s, over the bound of 1e+08"),
        (["hold", "--duration", "2000", "--log-period", "0.001"],
         "2e+06 log samples of log_period 0.001 s, over the bound of 1e+06:"
         " shorten duration or raise log_period (--log-period)"),
        (["robustness", "--trials", "1000000000", "--workers", "1"],
         "robustness with --trials 1000000000 has 3,000,000,000 cases, more than"
         " --max-cases 10,000: raise --max-cases"),
        (["stability", "--gains", "1e30", "--workers", "1"],
         "--gains 1e+30: at most 10000 N/s are simulated"),
        (["stability", "--rates", "1e30", "--workers", "1"],
         "--rates 1e+30: at most 1e+07 N/s are simulated"),
    ],
)  # fmt: skip
def test_unbounded_work_is_refused_at_once_saying_how_to_go_past(
    tmp_path, arguments, message
):
    begin = time.monotonic()
    result = coopdrake(*arguments, "--out", tmp_path / "out")
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert time.monotonic() - begin < 5.0
    assert not (tmp_path / "out").exists()


def test_more_workers_than_four_per_core_need_a_cluster(tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("command: hold\noverrides: {duration: 0.3}\n")
    cores = len(os.sched_getaffinity(0))
    result = coopdrake("sweep", sweep, "--workers", 100000, "--out", tmp_path / "o")
    assert result.returncode == 2
    assert (
        f"--workers 100000: at most 4 per core here ({4 * cores} on {cores} cores);"
        " for more, start a Dask cluster and pass its --scheduler"
    ) in result.stderr


STUDY = """strategies: {{zero_offset: !WeightedInverse {{}}}}
scenarios: {{hold: {{command: hold, {entry}}}}}
trials: {trials}
"""


def test_a_huge_study_is_refused_before_it_is_planned(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(STUDY.format(entry="overrides: {duration: 0.3}", trials=10**9))
    begin = time.monotonic()
    result = coopdrake("compare", study, "--workers", 1, "--out", tmp_path / "o")
    assert result.returncode == 2
    assert "the study has 1,000,000,001 cases, more than --max-cases" in result.stderr
    assert time.monotonic() - begin < 5.0


@pytest.mark.parametrize(
    "command, text",
    [
        ("sweep", "command: hold\noverrides: {impedance.stiffness: [1, 1, -1]}\n"),
        ("compare", STUDY.format(entry="overrides: {carry.duration: -1.0}", trials=0)),
    ],
)  # fmt: skip
def test_invalid_overrides_of_sweeps_and_studies_exit_2_at_planning(
    tmp_path, command, text
):
    path = tmp_path / f"{command}.yaml"
    path.write_text(text)
    result = coopdrake(command, path, "--workers", 1, "--out", tmp_path / "o")
    assert result.returncode == 2, result.stderr
    assert re.search(r"(impedance\.stiffness|carry\.duration) must", result.stderr)
    assert not (tmp_path / "o" / "cases").exists()


def test_errors_quote_no_file_s_text(tmp_path):
    secret = "hunter2-the-password"
    (tmp_path / "notes.txt").write_text(f"{secret}\nsecond line\n")
    study = tmp_path / "study.yaml"
    study.write_text(STUDY.format(entry="scenario: notes.txt", trials=0))
    texts = {
        "scenario.yaml": f"duration: {secret}\n",
        "list.yaml": f"arms: [{secret}]\n",
        "pose.yaml": f"X_WO: {{translation: {secret}}}\n",
        "choice.yaml": f"contact: {{method: {secret}}}\n",
    }
    results = [coopdrake("compare", study, "--out", tmp_path / "o")]
    for name, text in texts.items():
        (tmp_path / name).write_text(text)
        results.append(coopdrake("hold", "--scenario", tmp_path / name))
    for result in results:
        assert result.returncode == 2 and "error" in result.stderr
        assert secret not in result.stderr, result.stderr


def test_a_lock_held_on_another_host_is_never_taken_over(tmp_path):
    host = f"not-{socket.gethostname()}"
    record = {"host": host, "pid": 1, "command": "sweep", "started": "earlier"}
    (tmp_path / LOCK_NAME).write_text(json.dumps(record))
    result = coopdrake("hold", "--duration", 0.3, "--out", tmp_path)
    assert result.returncode == 2
    assert f"in use by pid 1 on host {host}" in result.stderr
    assert f"if it is not, remove {tmp_path / LOCK_NAME}" in result.stderr
    assert json.loads((tmp_path / LOCK_NAME).read_text()) == record
    (tmp_path / LOCK_NAME).unlink()
    with output_lock(tmp_path, "hold"):  # a lock of this host names it
        mine = json.loads((tmp_path / LOCK_NAME).read_text())
    assert (mine["host"], mine["pid"]) == (socket.gethostname(), os.getpid())


def test_a_local_cluster_keeps_its_scratch_space_private_and_removes_it(tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        "command: hold\noverrides: {duration: 0.2}\n"
        "grid: {impedance.nullspace_stiffness: [5.0, 10.0]}\n"
    )
    # Short: the fork server's socket lives in TMPDIR (a pytest tmp_path
    # can be too long for a Unix socket, the next test's subject).
    temporary = Path(tempfile.mkdtemp(prefix="cd-", dir="/tmp"))
    environment = dict(os.environ, TMPDIR=str(temporary))
    try:
        result = subprocess.run(
            [COOPDRAKE, "sweep", sweep, "--workers", "2", "--no-plots", "--out",
             tmp_path / "out"],
            capture_output=True, text=True, env=environment, timeout=300,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        assert list(temporary.iterdir()) == []  # no dask-scratch-space, no locks
    finally:
        shutil.rmtree(temporary, ignore_errors=True)


@pytest.mark.parametrize("extra", [0, 1])
def test_a_tmpdir_too_long_for_the_fork_server_socket_is_bad_input(
    extra, tmp_path, monkeypatch
):
    from coopdrake.experiments.cluster import check_temporary_directory

    # At the edge: 75 bytes + the socket's 32 + its zero = 108 fits.
    folder = "/" + "t" * (74 + extra)
    if extra == 0:
        check_temporary_directory(folder)
        return
    with pytest.raises(OSError, match="TMPDIR must be at most 75 bytes long"):
        check_temporary_directory(folder)
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text("command: hold\ngrid: {impedance.nullspace_stiffness: [5.0]}\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "earlier.json").write_text("{}")
    monkeypatch.setattr(tempfile, "tempdir", folder)  # what TMPDIR sets
    result = coopdrake("sweep", sweep, "--workers", "2", "--out", tmp_path / "out")
    assert result.returncode == 2
    last_line = result.stderr.strip().splitlines()[-1]
    assert last_line.startswith("coopdrake: error: TMPDIR must be at most 75 bytes")
    assert (tmp_path / "out" / "earlier.json").exists()
