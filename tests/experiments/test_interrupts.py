"""One signal mechanism: Ctrl-C and SIGTERM are recorded, never raised by
the handler, and a loop stops at its next safe point."""

import os
import signal

import pytest

from coopdrake.experiments.interrupts import (
    INTERRUPTED_EXIT_CODES,
    NEVER,
    Interrupted,
    StopRequests,
)
from tests.commands import lose_a_ctrl_c


@pytest.fixture
def default_handlers():
    """SIGINT and SIGTERM at their defaults during the test (a background job
    starts with SIGINT ignored), restored after."""
    defaults = {
        signal.SIGINT: signal.default_int_handler,
        signal.SIGTERM: signal.SIG_DFL,
    }
    previous = {number: signal.signal(number, h) for number, h in defaults.items()}
    yield
    for number, handler in previous.items():
        signal.signal(number, handler)


@pytest.mark.parametrize(
    "signum, name", [(signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")]
)
def test_a_signal_is_recorded_and_raised_only_when_asked(
    default_handlers, signum, name
):
    finished = []
    with StopRequests() as stop:
        stop.check()  # nothing yet
        assert stop.requested is None
        os.kill(os.getpid(), signum)
        finished.append(True)  # the handler raised nothing: the code goes on
        assert stop.requested == name
        with pytest.raises(Interrupted) as interrupted:
            stop.check()
        assert interrupted.value.signal == name
        assert isinstance(interrupted.value, KeyboardInterrupt)  # no `except Exception`
    assert finished == [True]
    assert INTERRUPTED_EXIT_CODES[name] == {"SIGINT": 130, "SIGTERM": 143}[name]
    # The previous handlers are back once the command is over.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_the_first_signal_names_the_stop_and_one_lost_in_a_destructor_counts(
    default_handlers,
):
    with StopRequests() as stop:
        lose_a_ctrl_c()  # Python drops an exception raised in __del__
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested == "SIGINT"
    with StopRequests() as fresh:  # a new command starts with none recorded
        assert fresh.requested is None


def test_a_stop_request_never_entered_never_stops(default_handlers):
    NEVER.check()
    assert NEVER.requested is None
    with pytest.raises(KeyboardInterrupt):  # outside any command: Python's own
        os.kill(os.getpid(), signal.SIGINT)
