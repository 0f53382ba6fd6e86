"""How much a command prints: ``--quiet`` (errors and the final table),
the default (progress, notes and warnings; Dask's INFO lines left out), or
``--verbose`` (Dask's INFO lines too).

One setting per process, as Python's logging levels are: the command line
sets it once (``configure``) before the command runs."""

import logging
import sys

#: [quiet, the level of Dask's loggers].
_QUIET = [False]
_DASK_LEVEL = [logging.WARNING]


def add_verbosity_flags(parser) -> None:
    """``--quiet`` and ``--verbose``, exclusive, on a command's parser."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--quiet", action="store_true",
        help="print only errors and the final table (default: False)",
    )  # fmt: skip
    group.add_argument(
        "--verbose", action="store_true",
        help="also print Dask's INFO lines (default: False)",
    )  # fmt: skip


def configure(*, quiet: bool = False, verbose: bool = False) -> None:
    """Sets this process's verbosity (module docstring)."""
    _QUIET[0] = quiet
    _DASK_LEVEL[0] = logging.INFO if verbose else logging.WARNING
    if quiet:
        _DASK_LEVEL[0] = logging.ERROR
    for name in ("coopdrake", "drake"):
        logging.getLogger(name).setLevel(logging.ERROR if quiet else logging.WARNING)
    logging.getLogger("distributed").setLevel(_DASK_LEVEL[0])


def dask_log_level() -> int:
    """The level of Dask's loggers: distributed sets its own (INFO) as it
    is imported, so a cluster sets this one again once it has imported it."""
    return _DASK_LEVEL[0]


def quiet() -> bool:
    """Whether only errors and the final table are printed."""
    return _QUIET[0]


def note(text: str) -> None:
    """Prints ``text`` (progress, what was written) unless quiet."""
    if not _QUIET[0]:
        print(text, flush=True)


def status(text: str) -> None:
    """Prints ``text`` on stderr unless quiet (a status, not an error)."""
    if not _QUIET[0]:
        print(text, file=sys.stderr, flush=True)
