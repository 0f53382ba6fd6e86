"""Writing a run's files: atomically (``diagrams.files.atomic_write``),
self-describing (the versions that made them, the columns of each log), and
never half-written when Ctrl-C arrives."""

import contextlib
import datetime
import json
import os
import platform
import signal
import sys
import threading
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


class Terminated(KeyboardInterrupt):
    """SIGTERM (what batch schedulers send at a time limit), handled as
    Ctrl-C is: the finished work is kept."""


#: Exit codes of an interrupted command, by the signal that stopped it.
INTERRUPTED_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


#: The signals received through ``handle_signals``'s handler whose
#: interruption has not been handled yet.
_pending: list[int] = []


def signal_name(interruption: KeyboardInterrupt) -> str:
    """The name of the signal behind ``interruption``, which is handled
    from now on (no longer pending)."""
    _pending.clear()
    return "SIGTERM" if isinstance(interruption, Terminated) else "SIGINT"


def report_interruption(summary: dict) -> None:
    """One stderr line when a run or sweep was interrupted."""
    if summary["interrupted"]:
        print(
            f"coopdrake: interrupted ({summary['signal']}); the finished cases are"
            " written",
            file=sys.stderr,
        )


def _interruption(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _raise_interruption(signum, frame):
    _pending.append(signum)
    raise _interruption(signum)


def handle_signals() -> None:
    """From now on Ctrl-C raises KeyboardInterrupt and SIGTERM raises
    ``Terminated`` in the main thread, and each stays pending until handled
    (see ``raise_pending_signal``)."""
    _pending.clear()
    signal.signal(signal.SIGINT, _raise_interruption)
    signal.signal(signal.SIGTERM, _raise_interruption)


def raise_pending_signal() -> None:
    """Raises again the interruption of a signal whose exception was lost.
    Python prints and drops an exception raised in ``__del__`` or a weakref
    callback ("Exception ignored in ..."): a Ctrl-C arriving while garbage
    is collected would stop nothing. Loops over cases call this after each
    case."""
    if _pending:
        raise _interruption(_pending[0])


@contextlib.contextmanager
def signals_as_requests():
    """While inside, Ctrl-C and SIGTERM only ask to stop: yields a callable
    giving the first signal's name ("SIGINT" or "SIGTERM"), or None. Loops
    that call into Drake check it between steps, so that no
    KeyboardInterrupt is raised inside a system's Calc called from C++.
    (Only the main thread receives signals; elsewhere nothing is asked.)"""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: None
        return
    received = []
    previous = {
        signum: signal.signal(signum, lambda number, _: received.append(number))
        for signum in (signal.SIGINT, signal.SIGTERM)
    }

    def requested() -> str | None:
        if not received:
            return None
        return "SIGTERM" if received[0] == signal.SIGTERM else "SIGINT"

    try:
        yield requested
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def interrupts_deferred():
    """Holds back Ctrl-C and SIGTERM while a case's files and summary are
    written, so a case is either written whole or not at all; re-raises the
    first afterwards."""
    with signals_as_requests() as requested:
        yield
    if requested() is not None:
        raise Terminated if requested() == "SIGTERM" else KeyboardInterrupt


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
    this one (pid, command, start time); the lock of a run that died is
    taken over with a note.

    Raises:
        ValueError: when a live process holds the folder.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK_NAME
    record = {
        "pid": os.getpid(),
        "command": command,
        "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    while True:
        try:
            descriptor = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _lock_holder(path)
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
