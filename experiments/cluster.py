"""The Dask cluster the sweep engine runs on: local, external, or behind TLS.

``dask_map`` runs a module-level function on plain data, one task per key,
on a LocalCluster of processes forked from a server that has this package
imported (``local_cluster``), or on an existing scheduler's cluster
(``--scheduler``, with ``--tls-*`` for ``tls://``). It yields results as
they finish and asks ``stop`` between them, so Ctrl-C ends a sweep within a
fraction of a second of wall time.
"""

import logging
import os
import time

from coopdrake.experiments.interrupts import NEVER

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


def local_cluster(workers: int):
    """Worker processes forked from a server that has the sweep engine (and
    so drake) imported (DASK_CONFIG's multiprocessing method), one thread
    each, every listener on 127.0.0.1 (a random port; nothing on Dask's
    8787).

    Spawned workers would each import drake and scipy first (about 1.5 s of
    CPU each); the fork server imports them once per process that starts
    clusters, and a worker that died is forked again at once.
    """
    import multiprocessing

    from dask.distributed import LocalCluster
    from distributed.utils import get_mp_context

    get_mp_context()  # sets Dask's own preload list once, which this replaces
    multiprocessing.get_context("forkserver").set_forkserver_preload(
        ["distributed", "coopdrake.experiments.sweep"]
    )
    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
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
    while waiting, and cancels what is left on exit."""
    import dask
    from dask.distributed import Client, as_completed

    with dask.config.set(DASK_CONFIG):
        cluster = local_cluster(workers) if scheduler is None else None
        client = Client(
            cluster if cluster is not None else scheduler, security=security
        )
    try:
        futures = {
            client.submit(function, *arguments, key=key, pure=False): key
            for key, arguments in tasks.items()
        }
        finished = as_completed(futures)
        try:
            while not finished.is_empty():
                stop.check()
                batch = finished.next_batch(block=False)
                if not batch:
                    time.sleep(POLL_S)
                for future in batch:
                    yield futures[future], _result(future), _attempts(client, future)
        finally:
            client.cancel(list(futures))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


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


def check_engine_arguments(arguments):
    """Checks --workers and --scheduler; returns the Dask security to use."""
    if arguments.workers is not None and arguments.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {arguments.workers}")
    if arguments.workers is not None and arguments.scheduler is not None:
        raise ValueError("--workers and --scheduler exclude each other")
    return dask_security(arguments)
