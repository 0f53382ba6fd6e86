"""A fork server for mutation testing: each mutant's tests start in a fork
of a process that has already imported numpy, scipy, pydrake, pytest and
hypothesis (docs/testing.md).

Starting the interpreter and those libraries takes about 3 s on the 2-core
machine, and a module's covering tests often less than 1 s, so forking
from a warm process makes a mutant about 4x quicker. The server never
imports coopdrake: each fork imports it from the files on disk (the mutant)
and compiles them afresh, so that no bytecode cached for another mutant is
ever read.

    python -m tests.mutation_server SOCKET            # serve (tests/mutation.py)
    python tests/mutation_server.py SOCKET -- ARGS    # run pytest ARGS in a fork

The second form is cosmic-ray's test command. It imports nothing but the
standard library, and exits with the tests' exit code.
"""

import importlib
import json
import os
import socket
import struct
import sys

#: In this order: the conftest sets OPENBLAS_CORETYPE before numpy loads.
PRELOADED = ("tests.conftest", "hypothesis", "numpy", "scipy.linalg",
             "scipy.optimize", "pydrake.all", "pytest", "xdist")  # fmt: skip
#: Seconds a fork may run its tests before it is stopped (a mutant that
#: loops forever); tests/mutation.py passes its own timeout.
DEFAULT_TIMEOUT_S = 300


def run_tests(server: str, arguments: list[str]) -> int:
    """Runs pytest with ``arguments`` in forks of the server at ``server``
    (a Unix socket), in this process's working directory; the tests' exit
    code. The first test file named runs alone first (a mutant's own
    module's tests, which kill most mutants), the others only if it passes:
    pytest would collect them all before its first test."""
    files = [argument for argument in arguments if argument.endswith(".py")]
    options = [argument for argument in arguments if not argument.endswith(".py")]
    code = _run_in_fork(server, options + files[:1])
    if code == 0 and len(files) > 1:
        code = _run_in_fork(server, options + files[1:])
    return code


def _run_in_fork(server: str, arguments: list[str]) -> int:
    with socket.socket(socket.AF_UNIX) as connection:
        connection.connect(server)
        connection.sendall(json.dumps({"cwd": os.getcwd(), "args": arguments}).encode())
        connection.shutdown(socket.SHUT_WR)
        reply = connection.recv(4)
    return struct.unpack("!i", reply)[0] if len(reply) == 4 else 3


def serve(path: str, timeout_s: int) -> None:
    """Preloads the libraries, then forks one child per request on the Unix
    socket ``path``, created only once the preload is done."""
    for name in PRELOADED:
        importlib.import_module(name)

    pyc_root = path + ".pyc"  # every fork's bytecode, under one folder
    os.makedirs(pyc_root, exist_ok=True)
    listener = socket.socket(socket.AF_UNIX)
    listener.bind(path + ".partial")
    os.rename(path + ".partial", path)  # ready when it appears
    listener.listen()
    while True:
        connection, _ = listener.accept()
        if os.fork() == 0:
            listener.close()
            _serve_one(connection, timeout_s, pyc_root)  # never returns
        connection.close()
        while _reap():
            pass


def _reap() -> bool:
    try:
        pid, _ = os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        return False
    return pid != 0


def _serve_one(connection: socket.socket, timeout_s: int, pyc_root: str) -> None:
    """In the fork: runs the request's tests and replies with their exit code."""
    import shutil
    import signal

    import pytest

    request = json.loads(b"".join(iter(lambda: connection.recv(65536), b"")))
    signal.alarm(timeout_s)  # SIGALRM ends the fork: the mutant counts as killed
    sys.dont_write_bytecode = True
    sys.pycache_prefix = os.path.join(pyc_root, str(os.getpid()))
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.chdir(request["cwd"])
    try:
        code = int(pytest.main(request["args"]))
    except BaseException:
        code = 4
    shutil.rmtree(sys.pycache_prefix, ignore_errors=True)
    connection.sendall(struct.pack("!i", code))
    connection.close()
    os._exit(0)


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[2] == "--":
        sys.exit(run_tests(sys.argv[1], sys.argv[3:]))
    serve(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else DEFAULT_TIMEOUT_S)
