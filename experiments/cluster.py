"""The Dask cluster the sweep engine runs on: local, external, or behind TLS.

``dask_map`` runs a module-level function on plain data, one task per key,
on a LocalCluster of processes forked from a server that has this package
imported (``local_cluster``), or on an existing scheduler's cluster
(``--scheduler``, with ``--tls-*`` for ``tls://``). It yields results as
they finish and asks ``stop`` between them, so Ctrl-C ends a sweep within a
fraction of a second of wall time.
"""

import contextlib
import logging
import os
import shutil
import tempfile
import time

from coopdrake.experiments.interrupts import NEVER
from coopdrake.experiments.verbosity import dask_log_level

#: Dask settings of every sweep: a worker that dies takes its task along
#: once, the second death fails the task (recorded), instead of Dask's
#: default of three; no HTTP routes (Dask always opens an HTTP listener: it
#: answers 404 to everything, /health and /metrics included).
DASK_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.scheduler.http.routes": [],
    "distributed.worker.http.routes": [],
    "distributed.worker.multiprocessing-method": "forkserver",
}
#: How often (s of wall time) a waiting sweep asks whether to stop.
POLL_S = 0.1


def default_workers() -> int:
    """One worker per core this process may run on."""
    return max(1, len(os.sched_getaffinity(0)))


#: How long (s) closing the client or the local cluster may take.
CLOSE_TIMEOUT_S = 5.0

#: Longest path (bytes) of a Unix socket on Linux, its terminating zero
#: included (``sun_path``).
UNIX_SOCKET_PATH_MAX = 108
#: The fork server's socket, as multiprocessing names it in the system's
#: temporary directory: ``pymp-XXXXXXXX/listener-XXXXXXXX``.
FORKSERVER_SOCKET_SUFFIX = len("/pymp-xxxxxxxx/listener-xxxxxxxx")


def check_temporary_directory(folder: str) -> None:
    """Raises OSError (exit 2, before any case runs) when the fork server's
    socket in ``folder`` (TMPDIR) would not fit a Unix socket path: Dask's
    nannies would otherwise fail with a traceback per worker."""
    length = len(os.fsencode(folder)) + FORKSERVER_SOCKET_SUFFIX + 1
    if length > UNIX_SOCKET_PATH_MAX:
        longest = UNIX_SOCKET_PATH_MAX - FORKSERVER_SOCKET_SUFFIX - 1
        raise OSError(
            f"TMPDIR must be at most {longest} bytes long for local Dask "
            f"workers (theirs is {len(os.fsencode(folder))}): a Unix socket "
            f"path holds {UNIX_SOCKET_PATH_MAX} bytes"
        )


@contextlib.contextmanager
def private_scratch():
    """A folder of this run alone (mode 700) for the local workers' scratch
    space and lock files, removed at the end: Dask's default is a shared
    folder of the system's temporary directory, left behind."""
    folder = tempfile.mkdtemp(prefix="coopdrake-dask-")
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def local_cluster(workers: int, scratch: str):
    """Worker processes forked from a server that has the sweep engine (and
    so drake) imported (DASK_CONFIG's multiprocessing method), one thread
    each, every listener on 127.0.0.1 (a random port; nothing on Dask's
    8787), their scratch space in ``scratch``.

    Spawned workers would each import drake and scipy first (about 1.5 s of
    CPU each); the fork server imports them once per process that starts
    clusters, and a worker that died is forked again at once.
    """
    import multiprocessing

    from dask.distributed import LocalCluster
    from distributed.utils import get_mp_context

    logging.getLogger("distributed").setLevel(dask_log_level())  # after its import
    get_mp_context()  # sets Dask's own preload list once, which this replaces
    multiprocessing.get_context("forkserver").set_forkserver_preload(
        [
            "distributed",
            "coopdrake.experiments.sweep",
            "coopdrake.experiments.worker_logging",  # the workers' log level
        ]
    )
    return LocalCluster(
        n_workers=workers,
        local_directory=scratch,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.INFO
        if dask_log_level() <= logging.INFO
        else logging.ERROR,
    )


def task_attempts(dask_scheduler, key: str) -> int:
    """Runs on the scheduler: 1 + how often a worker died running ``key``."""
    task = dask_scheduler.tasks.get(key)
    return 1 + (task.suspicious if task is not None else 0)


def dask_map(
    function, tasks: dict, *, workers: int, scheduler: str | None, security,
    stop=NEVER,
):  # fmt: skip
    """Runs function(*arguments) for each key -> arguments of ``tasks`` on a
    local cluster of ``workers`` processes (or the ``scheduler``'s cluster);
    yields (key, result, attempts) as they finish (an exception raised in
    the task, e.g. KilledWorker, as the result), asks ``stop`` every POLL_S
    while waiting, and releases what is left on exit (closing its client
    and the local cluster, each within CLOSE_TIMEOUT_S)."""
    import dask
    from dask.distributed import Client, as_completed

    with contextlib.ExitStack() as stack, dask.config.set(DASK_CONFIG):
        cluster = None
        if scheduler is None:
            check_temporary_directory(tempfile.gettempdir())
            scratch = stack.enter_context(private_scratch())
            stack.enter_context(dask.config.set({"temporary-directory": scratch}))
            cluster = local_cluster(workers, scratch)
            stack.callback(cluster.close, timeout=CLOSE_TIMEOUT_S)
        client = Client(
            cluster if cluster is not None else scheduler, security=security
        )
        # Closing the client releases its tasks (no cancel: a blocking call
        # that once waited forever after a write error).
        stack.callback(client.close, timeout=CLOSE_TIMEOUT_S)
        futures = {
            client.submit(function, *arguments, key=key, pure=False): key
            for key, arguments in tasks.items()
        }
        finished = as_completed(futures)
        while not finished.is_empty():
            stop.check()
            batch = finished.next_batch(block=False)
            if not batch:
                time.sleep(POLL_S)
            for future in batch:
                yield futures[future], _result(future), _attempts(client, future)


def _result(future):
    try:
        return future.result()
    except Exception as error:  # noqa: BLE001 - e.g. KilledWorker, recorded
        return error


def _attempts(client, future) -> int:
    return client.run_on_scheduler(task_attempts, key=future.key)


def dask_security(arguments):
    """A ``distributed.Security`` from the --tls-* options, or None (Dask's
    own configuration then applies)."""
    files = (arguments.tls_ca_file, arguments.tls_cert, arguments.tls_key)
    if not any(files):
        return None
    if not (arguments.scheduler or "").startswith("tls://"):
        raise ValueError(
            "--tls-ca-file, --tls-cert and --tls-key need --scheduler tls://"
        )
    if not all(files):
        raise ValueError("--tls-ca-file, --tls-cert and --tls-key go together")
    for path in files:
        if not path.is_file():
            raise ValueError(f"TLS file {path}: no such file")
    from distributed import Security

    return Security(
        tls_ca_file=str(arguments.tls_ca_file),
        tls_client_cert=str(arguments.tls_cert),
        tls_client_key=str(arguments.tls_key),
        require_encryption=True,
    )


#: Local workers per core at most: each is a process with drake loaded
#: (~0.3 GB), and more than a few per core only queue for the cores.
MAX_WORKERS_PER_CORE = 4


def check_engine_arguments(arguments):
    """Checks --workers, --max-cases and --scheduler; returns the Dask
    security to use."""
    workers = arguments.workers
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if workers is not None and arguments.scheduler is not None:
        raise ValueError("--workers and --scheduler exclude each other")
    cores = default_workers()
    if workers is not None and workers > MAX_WORKERS_PER_CORE * cores:
        raise ValueError(
            f"--workers {workers}: at most {MAX_WORKERS_PER_CORE} per core here"
            f" ({MAX_WORKERS_PER_CORE * cores} on {cores} cores); for more, start a"
            " Dask cluster and pass its --scheduler"
        )
    if arguments.scheduler is None and (workers or cores) > 1:
        check_temporary_directory(tempfile.gettempdir())
    max_cases = getattr(arguments, "max_cases", None)
    if max_cases is not None and max_cases < 1:
        raise ValueError(f"--max-cases must be >= 1, got {max_cases}")
    return dask_security(arguments)


def check_case_count(count: int, max_cases: int, what: str) -> None:
    """Raises ValueError, before any case is planned, when ``what`` would
    run more than ``max_cases`` cases."""
    if count > max_cases:
        raise ValueError(
            f"{what} has {count:,} cases, more than --max-cases {max_cases:,}: raise"
            " --max-cases to run it"
        )
