"""Writing a run's files: atomically (``diagrams.files.atomic_write``),
self-describing (the versions that made them, the columns of each log), in
an output folder one run holds at a time (``output_lock``). Ctrl-C never
interrupts a write: signals only ask the loops to stop
(``experiments/interrupts.py``)."""

import contextlib
import datetime
import json
import os
import platform
import socket
import sys
import time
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
    """Deletes the files an earlier run listed in ``summary.json``, and
    their temporary ``.<name>.partial`` files (a run lists each file before
    it writes it, so a killed run leaves nothing unlisted)."""
    summary = out_dir / "summary.json"
    try:
        listed = json.loads(summary.read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return
    for name in [*listed, summary.name]:
        if Path(name).name == name:  # never a path out of the folder
            (out_dir / name).unlink(missing_ok=True)
            (out_dir / f".{name}.partial").unlink(missing_ok=True)


def report_interruption(summary: dict) -> None:
    """One stderr line when a run or sweep was interrupted."""
    if summary["interrupted"]:
        print(
            f"coopdrake: interrupted ({summary['signal']}); the finished cases are"
            " written",
            file=sys.stderr,
        )


#: The lock file of an output folder in use.
LOCK_NAME = ".coopdrake.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _held_elsewhere(holder: dict, host: str) -> bool:
    """Whether a lock names another host (its pid means nothing here)."""
    return isinstance(holder.get("host"), str) and holder["host"] != host


def _lock_holder(path: Path) -> dict | None:
    """The lock's record, or None when it cannot be read (a lock being
    written is given a moment)."""
    for _ in range(3):
        try:
            holder = json.loads(path.read_text())
            if isinstance(holder, dict) and isinstance(holder.get("pid"), int):
                return holder
        except (OSError, ValueError):
            pass
        time.sleep(0.05)
    return None


@contextlib.contextmanager
def output_lock(out_dir: Path, command: str):
    """Holds ``out_dir`` for one run: a second run into it exits 2 naming
    this one (host, pid, command, start time); the lock of a run on this
    host that died is taken over with a note, and one held on another host
    (a shared network folder) is never taken over.

    Raises:
        ValueError: when a live process holds the folder.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK_NAME
    record = {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "command": command,
        "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    while True:
        try:
            descriptor = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _lock_holder(path)
            if holder is not None and _held_elsewhere(holder, record["host"]):
                raise ValueError(
                    f"output folder {out_dir} is in use by pid {holder['pid']} on"
                    f" host {holder['host']} (coopdrake {holder.get('command')},"
                    f" started {holder.get('started')}); this host cannot tell"
                    f" whether it is alive: if it is not, remove {path}"
                ) from None
            if holder is not None and _alive(holder["pid"]):
                raise ValueError(
                    f"output folder {out_dir} is in use by pid {holder['pid']}"
                    f" (coopdrake {holder.get('command')}, started"
                    f" {holder.get('started')}); wait for it or choose another --out"
                ) from None
            gone = "an unreadable lock" if holder is None else f"pid {holder['pid']}"
            print(
                f"coopdrake: note: took over the lock of a run that is gone ({gone})"
                f" in {out_dir}",
                file=sys.stderr,
            )
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(descriptor, "w") as file:
            json.dump(record, file)
        break
    try:
        yield
    finally:
        path.unlink(missing_ok=True)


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
