"""Writing files whole or not at all, and holding Ctrl-C until they are."""

import os
import signal

import pytest

from coopdrake.experiments.outputs import Terminated, atomic_write, interrupts_deferred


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


@pytest.mark.parametrize(
    "signum, raised", [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, Terminated)]
)
def test_a_signal_while_files_are_written_is_held_then_raised(signum, raised):
    finished = []
    previous = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        with pytest.raises(raised):
            with interrupts_deferred():
                os.kill(os.getpid(), signum)
                finished.append(True)  # the block runs to its end
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert finished == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
