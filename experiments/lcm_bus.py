"""The LCM bus of the hardware path, made so that it cannot kill its process.

LCM's TCP client (``lcm_tcpq.c``, in Drake's bundled LCM) marks a lost hub
by setting its socket to -1. The next ``DrakeLcm.HandleSubscriptions``
then puts -1 into an ``fd_set`` (``lcm_handle_timeout``), and glibc's
fortified ``FD_SET`` aborts the process: "bit out of range 0 - FD_SETSIZE
on fd_set", SIGABRT, no log. ``Bus`` keeps the process from reaching that
call:

- for ``tcpq://HOST:PORT`` it first reaches the hub itself (resolving HOST
  to its IPv4 address, which LCM's client does not do, and exchanging the
  hub's greeting), so that an unreachable bus is bad input;
- before every call into LCM it checks that LCM's own connection is still
  the socket it opened and not at its end (Linux: found through /proc;
  elsewhere a second connection to the hub stands in for it), and raises
  ``BusLostError`` instead of calling in.

``memq://`` (one process) and ``udpm://`` (multicast, no hub) have nothing
to lose. Every message handler runs inside ``HandleSubscriptions``; the
handlers here never raise (``Inbox`` counts what does not decode).
"""

import os
import select
import socket
import struct
from pathlib import Path

from pydrake.lcm import DrakeLcm

from coopdrake.experiments.lcm_messages import check_lcm_url

#: LCM's TCP hub protocol (lcm_tcpq.c): the words a client and the hub send
#: first, then the protocol version.
HUB_CLIENT_MAGIC, HUB_SERVER_MAGIC, HUB_VERSION = 0x287617FB, 0x287617FA, 0x0100
#: How long reaching the hub may take at start-up, s.
CONNECT_TIMEOUT_S = 2.0
#: Linux's table of this network namespace's IPv4 TCP sockets.
PROC_TCP = Path("/proc/net/tcp")


class BusLostError(Exception):
    """The LCM bus went away: the hub closed or lost the connection."""


class Bus:
    """A ``DrakeLcm`` on ``url`` that raises ``BusLostError`` where LCM
    would abort (module docstring).

    Raises:
        ValueError: for a URL this command cannot use, a host that does not
            resolve, or no LCM hub answering at HOST:PORT.
    """

    def __init__(self, url: str):
        url = check_lcm_url(url)
        self._watch = None
        if url.startswith("tcpq://"):
            address = reach_hub(url)
            url = f"tcpq://{address[0]}:{address[1]}"
            before = hub_sockets(address)
            self.lcm = DrakeLcm(url)
            self._watch = ConnectionWatch.of(address, before)
        else:
            self.lcm = DrakeLcm(url)
        self.url = url

    def check(self) -> None:
        """Raises BusLostError when the bus is gone."""
        if self._watch is not None:
            problem = self._watch.lost()
            if problem:
                self._watch = Lost(problem)
                raise BusLostError(f"the LCM bus {self.url} is lost: {problem}")

    def handle(self, timeout_ms: int = 0) -> int:
        """Waits up to ``timeout_ms`` for a message, then handles every one
        pending; how many were handled."""
        self.check()
        handled = self.lcm.HandleSubscriptions(timeout_ms)
        while handled and (more := self._handle_pending()):
            handled += more
        return handled

    def _handle_pending(self) -> int:
        self.check()
        return self.lcm.HandleSubscriptions(0)

    def publish(self, channel: str, data: bytes) -> None:
        self.check()
        self.lcm.Publish(channel, data)

    def subscribe(self, channel: str, handler) -> None:
        self.lcm.Subscribe(channel, handler)


def reach_hub(url: str) -> tuple[str, int]:
    """(IPv4 address, port) of the LCM TCP hub of ``tcpq://HOST:PORT``,
    after a greeting exchanged with it.

    Raises:
        ValueError: naming the URL and what failed.
    """
    host, _, port = url.removeprefix("tcpq://").rpartition(":")
    try:
        found = socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_STREAM)
    except (socket.gaierror, ValueError) as error:
        raise ValueError(f"--lcm-url {url}: cannot resolve {host!r}") from error
    address = found[0][4][0]  # (family, type, protocol, name, (address, port))
    try:
        with socket.create_connection((address, int(port)), CONNECT_TIMEOUT_S) as hub:
            hub.sendall(struct.pack(">II", HUB_CLIENT_MAGIC, HUB_VERSION))
            greeting = _receive(hub, 8)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise ValueError(
            f"--lcm-url {url}: no LCM hub answers at {address}:{port} ({reason})"
        ) from error
    if struct.unpack(">II", greeting)[0] != HUB_SERVER_MAGIC:
        raise ValueError(f"--lcm-url {url}: {address}:{port} is not an LCM TCP hub")
    return address, int(port)


def _receive(connection: socket.socket, size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = connection.recv(size - len(data))
        if not chunk:
            raise ConnectionResetError(0, "the hub closed the connection")
        data += chunk
    return data


def hub_sockets(address: tuple[str, int]) -> dict[int, int]:
    """{socket inode: file descriptor} of this process's TCP connections to
    ``address`` (Linux /proc; empty elsewhere)."""
    inodes = _tcp_inodes_to(address)
    found = {}
    for entry in Path("/proc/self/fd").glob("*") if inodes else []:
        try:
            target = os.readlink(entry)
        except OSError:
            continue
        if target.startswith("socket:["):
            inode = int(target[8:-1])
            if inode in inodes:
                found[inode] = int(entry.name)
    return found


def _tcp_inodes_to(address: tuple[str, int]) -> set[int]:
    """Inodes of the IPv4 TCP sockets whose remote end is ``address``."""
    try:
        lines = PROC_TCP.read_text().splitlines()[1:]
    except OSError:
        return set()
    packed = socket.inet_aton(address[0])[::-1].hex().upper()
    remote = f"{packed}:{address[1]:04X}"
    return {int(line.split()[9]) for line in lines if line.split()[2] == remote}


class ConnectionWatch:
    """Whether LCM's TCP connection to the hub is still open: the same
    socket (its inode) at its descriptor, with no end of file waiting."""

    def __init__(self, descriptor: int, inode: int | None, keep=None):
        self._descriptor, self._inode, self._keep = descriptor, inode, keep

    @classmethod
    def of(cls, address: tuple[str, int], before: dict) -> "ConnectionWatch":
        """The watch of the connection LCM opened since ``before``
        (``hub_sockets``); where /proc cannot tell, a connection of its own
        to the hub, which ends when the hub does."""
        if not PROC_TCP.exists():
            own = socket.create_connection(address, CONNECT_TIMEOUT_S)
            own.sendall(struct.pack(">II", HUB_CLIENT_MAGIC, HUB_VERSION))
            _receive(own, 8)
            return cls(own.fileno(), None, keep=own)
        opened = {i: fd for i, fd in hub_sockets(address).items() if i not in before}
        if len(opened) != 1:
            raise ValueError(
                f"--lcm-url tcpq://{address[0]}:{address[1]}: LCM did not connect"
                " to the hub"
            )
        ((inode, descriptor),) = opened.items()
        return cls(descriptor, inode)

    def lost(self) -> str:
        """Why the connection is gone, or ""."""
        try:
            status = os.fstat(self._descriptor)
        except OSError:
            return "LCM closed its connection to the hub"
        if self._inode is not None and status.st_ino != self._inode:
            return "LCM closed its connection to the hub"
        poll = select.poll()
        poll.register(self._descriptor, select.POLLIN)
        if not poll.poll(0):
            return ""
        with socket.socket(fileno=os.dup(self._descriptor)) as connection:
            try:
                waiting = connection.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
            except BlockingIOError:
                return ""
            except OSError as error:
                return error.strerror or type(error).__name__
        return "" if waiting else "the hub closed the connection"


class Lost:
    """The watch of a bus already lost: it stays lost, for its reason."""

    def __init__(self, reason: str):
        self._reason = reason

    def lost(self) -> str:
        return self._reason
