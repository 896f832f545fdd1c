"""An interrupt that arrives while a finalizer runs (an object's ``__del__``) is not lost (orchestration/interrupts.py).

Python runs a signal's handler at the next bytecode; when that is inside a finalizer, the handler's exception is
reported ("Exception ignored in") and dropped, and the command ran on. A SIGTERM to ``codesign train`` during
its OR-Tools warm start was lost this way twice in a row (2026-12-24, fixed at 9151543)."""

from __future__ import annotations

import os
import signal
import time

import pytest

from orchestration.interrupts import Terminated, install_signal_handlers, restore_signal_handlers


class _SignalledInItsFinalizer:
    """Sends ``signum`` to this process from its ``__del__``, which then runs on: the handler raises in there."""

    def __init__(self, signum: int) -> None:
        self.signum = signum

    def __del__(self) -> None:
        os.kill(os.getpid(), self.signum)
        for _ in range(10_000):
            pass


def _run_on(seconds: float = 5.0) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        time.sleep(0.01)


@pytest.mark.parametrize("signum, raised", [(signal.SIGTERM, Terminated), (signal.SIGINT, KeyboardInterrupt)])
def test_a_signal_that_arrives_inside_a_finalizer_is_sent_again_and_unwinds_the_command(signum, raised, capsys):
    previous = install_signal_handlers()
    try:
        started = time.monotonic()
        with pytest.raises(raised):
            _SignalledInItsFinalizer(signum)  # dropped at once: its __del__ runs here
            _run_on()
        assert time.monotonic() - started < 2.0
    finally:
        restore_signal_handlers(previous)
    assert "arrived inside a finalizer; sending it again" in capsys.readouterr().err


def test_prefects_sigterm_bridge_swallowed_by_a_finalizer_is_sent_again():
    """Inside a flow run Prefect's own SIGTERM handler raises ``TerminationSignal``; dropped in a finalizer, it is
    sent again too."""
    from prefect.exceptions import TerminationSignal
    from prefect.utilities.engine import capture_sigterm

    previous = install_signal_handlers()
    try:
        with pytest.raises((TerminationSignal, Terminated)), capture_sigterm():
            _SignalledInItsFinalizer(signal.SIGTERM)
            _run_on()
    finally:
        restore_signal_handlers(previous)


def test_any_other_exception_of_a_finalizer_goes_to_the_previous_hook():
    import sys

    from orchestration.interrupts import swallowed_signal

    seen = []
    before = sys.unraisablehook
    sys.unraisablehook = seen.append
    previous = install_signal_handlers()
    try:
        class Failing:
            def __del__(self):
                raise ValueError("a finalizer's own error")

        Failing()
        assert [type(u.exc_value) for u in seen] == [ValueError]
        assert swallowed_signal(ValueError()) is None and swallowed_signal(Terminated()) == signal.SIGTERM
    finally:
        restore_signal_handlers(previous)
        sys.unraisablehook = before
    assert sys.unraisablehook is before


def test_sighup_interrupts_a_command_unless_it_runs_under_nohup():
    """SIGHUP (a closed terminal) unwinds a command like SIGTERM; under `nohup` it stays ignored, so the command
    outlives its terminal as the user asked."""
    original = signal.getsignal(signal.SIGHUP)
    try:
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        replaced = install_signal_handlers()
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN and signal.SIGHUP not in replaced
        restore_signal_handlers(replaced)
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
        replaced = install_signal_handlers()
        assert callable(signal.getsignal(signal.SIGHUP)) and signal.SIGHUP in replaced
        restore_signal_handlers(replaced)
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, original)
