"""Writing a run's files: atomically (``diagrams.files.atomic_write``),
self-describing (the versions that made them, the columns of each log), and
never half-written when Ctrl-C arrives."""

import contextlib
import json
import platform
import signal
import threading
from importlib.metadata import version
from pathlib import Path

import numpy as np

from coopdrake.diagrams.files import atomic_write, write_text

__all__ = ["atomic_write", "write_text"]


def versions() -> dict:
    """The versions that made an output."""
    return {
        "coopdrake": version("coopdrake"),
        "drake": version("drake"),
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def write_json(path: Path, data: dict) -> None:
    """Writes JSON atomically (a partial file never appears)."""
    write_text(path, json.dumps(data, indent=2) + "\n")


def save_log_npz(path: Path, log: dict, columns: dict) -> None:
    """One case's logged signals as a compressed NPZ: an array per signal
    (``.`` in names becomes ``__``) and ``columns``, JSON naming every
    signal's columns with units and frames."""
    arrays = {key.replace(".", "__"): value for key, value in log.items()}

    def save(temporary):
        with open(temporary, "wb") as file:
            np.savez_compressed(file, columns=json.dumps(columns), **arrays)

    atomic_write(path, save)


def remove_previous_outputs(out_dir: Path) -> None:
    """Deletes the files an earlier run listed in ``summary.json``."""
    summary = out_dir / "summary.json"
    try:
        listed = json.loads(summary.read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return
    for name in [*listed, summary.name]:
        if Path(name).name == name:  # never a path out of the folder
            (out_dir / name).unlink(missing_ok=True)


@contextlib.contextmanager
def interrupts_deferred():
    """Holds back Ctrl-C while a case's files and summary are written, so a
    case is either written whole or not at all; re-raises it afterwards.
    (Only the main thread receives signals; elsewhere it does nothing.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda *_: received.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def check_writable(folder: Path) -> None:
    """Raises ValueError when ``folder`` cannot be made or written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".coopdrake-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as error:
        raise ValueError(
            f"output folder {folder} is not writable: {error.strerror}"
        ) from error
