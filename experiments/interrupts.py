"""One way every loop stops on Ctrl-C (SIGINT) or SIGTERM: the signal is
recorded, and the loop asks at its next safe point.

Nothing is raised from the signal handler. So no KeyboardInterrupt lands
inside a system's Calc called from C++, in the middle of a file being
written, or in a ``__del__`` where Python would print and drop it.
``StopRequests`` installs the handlers for the duration of a command (the
CLI's ``main``), and every loop calls ``check()`` between its steps: a
tenth of a simulated second, a finished case, a sweep result, an LCM
cycle. ``check`` raises ``Interrupted`` once a signal has arrived; the
loop keeps what finished and the command exits 130 (SIGINT) or 143
(SIGTERM), as batch schedulers expect.
"""

import signal
import threading

#: Exit codes of an interrupted command, by the signal that stopped it.
INTERRUPTED_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


class Interrupted(KeyboardInterrupt):
    """A loop stopped at a safe point by SIGINT or SIGTERM (``signal``: its
    name). A KeyboardInterrupt, so ``except Exception`` never swallows it."""

    def __init__(self, signal_name: str = "SIGINT"):
        super().__init__(signal_name)
        self.signal = signal_name


class StopRequests:
    """Records SIGINT and SIGTERM while entered (main thread only; elsewhere
    nothing is ever requested), restoring the previous handlers on exit.

    A StopRequests that was never entered never stops: library calls take
    ``NEVER`` by default.
    """

    def __init__(self):
        self._received: list[int] = []
        self._previous: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._record)
        return self

    def __exit__(self, *exception) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _record(self, signum, frame) -> None:
        self._received.append(signum)

    @property
    def requested(self) -> str | None:
        """The first signal's name ("SIGINT" or "SIGTERM"), or None."""
        if not self._received:
            return None
        return "SIGTERM" if self._received[0] == signal.SIGTERM else "SIGINT"

    def check(self) -> None:
        """Raises ``Interrupted`` when a signal has arrived."""
        if self._received:
            raise Interrupted(self.requested)


#: Never asked to stop (a StopRequests that is never entered).
NEVER = StopRequests()
