"""Writing files whole or not at all, in a folder one run holds."""

import json
import os

import pytest

from coopdrake.experiments.outputs import atomic_write


def test_a_file_appears_whole_or_not_at_all(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("the earlier run's")

    def write(temporary):
        temporary.write_text("half of the new")
        assert path.read_text() == "the earlier run's"  # untouched while written
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match=f"cannot write {path}: no space left on device"):
        atomic_write(path, write)
    assert path.read_text() == "the earlier run's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    atomic_write(path, lambda temporary: temporary.write_text("new"))
    assert path.read_text() == "new"


def test_an_unreadable_lock_is_taken_over_and_a_live_one_named(tmp_path, capsys):
    from coopdrake.experiments.outputs import LOCK_NAME, output_lock

    (tmp_path / LOCK_NAME).write_text("{half a record")
    with output_lock(tmp_path, "hold"):
        assert "an unreadable lock" in capsys.readouterr().err
        with pytest.raises(ValueError, match=f"in use by pid {os.getpid()}"):
            with output_lock(tmp_path, "sweep"):
                pass
    assert not (tmp_path / LOCK_NAME).exists()


@pytest.mark.parametrize(
    "answer, alive",
    [(None, True), (PermissionError, True), (ProcessLookupError, False)],
    ids=["ours", "another user's", "gone"],
)
def test_a_lock_of_another_user_s_live_pid_is_not_taken_over(
    answer, alive, tmp_path, monkeypatch
):
    from coopdrake.experiments import outputs

    # As root, every os.kill(pid, 0) succeeds: the answer of a process of
    # another user to an unprivileged run (EPERM) is made here.
    def kill(pid, signal):
        assert (pid, signal) == (4242, 0)
        if answer is not None:
            raise answer

    monkeypatch.setattr(outputs.os, "kill", kill)
    holder = {"pid": 4242, "command": "x", "started": "y"}
    holder["host"] = outputs.socket.gethostname()
    (tmp_path / outputs.LOCK_NAME).write_text(json.dumps(holder))
    if alive:
        with pytest.raises(ValueError, match="in use by pid 4242"):
            with outputs.output_lock(tmp_path, "hold"):
                pass
    else:
        with outputs.output_lock(tmp_path, "hold"):
            pass
        assert not (tmp_path / outputs.LOCK_NAME).exists()


def test_a_write_interrupted_by_ctrl_c_leaves_no_temporary_file(tmp_path):
    def write(temporary):
        temporary.write_text("partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "x.json", write)
    assert list(tmp_path.iterdir()) == []


def test_a_graph_dot_cannot_render_is_kept_as_dot_with_a_note(tmp_path, monkeypatch):
    from coopdrake.diagrams import graphviz

    monkeypatch.setattr(graphviz.shutil, "which", lambda name: "/bin/false")
    written = graphviz.write_graph("digraph { a -> b }", tmp_path / "g")
    assert written["svg"] is None and "render it with: dot -Tsvg" in written["note"]
    assert (tmp_path / "g.dot").exists() and not (tmp_path / "g.svg").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.dot"]
