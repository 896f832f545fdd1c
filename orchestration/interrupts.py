"""Interrupts (Ctrl-C, SIGTERM, SIGHUP): keep finished work, stop every child process, exit 130 / 143 / 129.

:func:`install_signal_handlers` turns SIGINT into ``KeyboardInterrupt``, SIGTERM into :class:`Terminated`
and SIGHUP (a closed terminal) into :class:`HungUp` (both ``KeyboardInterrupt``, so Prefect and Ray unwind
the same way for all three) and
records which arrived (Prefect's own SIGTERM bridge inside a flow run re-sends the signal to the handler
it replaced, so it is recorded too). A signal whose exception is raised inside a finalizer (an object's
``__del__`` run by the garbage collector, which Python reports as "Exception ignored in" and goes on)
would be lost, and the command would run on: :func:`install_signal_handlers` also hooks
``sys.unraisablehook`` and sends such a signal again, so that it lands outside the finalizer.

After an interrupt, :func:`stop_descendants` stops what the command started: Prefect's temporary
server (uvicorn), the local Ray cluster (GCS, raylet, workers), process-pool workers, ``prefect server start``
under ``codesign ui``.

Finished work needs no saving: every result file is written atomically when it is finished, and a
training checkpoints as it goes, so rerunning the command resumes.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

#: exit codes of a command stopped by a signal (the shell's convention: 128 + signal number)
EXIT_SIGINT = 128 + signal.SIGINT
EXIT_SIGTERM = 128 + signal.SIGTERM
EXIT_SIGHUP = 128 + signal.SIGHUP
#: the signals that interrupt a command
INTERRUPTS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM."""


class HungUp(Terminated):
    """The process received SIGHUP (its terminal closed)."""


#: the signals this process received (SIGINT, SIGTERM, SIGHUP), in order
_received: list[int] = []


def _on_signal(signum, frame) -> None:
    _received.append(signum)
    raise {signal.SIGTERM: Terminated, signal.SIGHUP: HungUp}.get(signum, KeyboardInterrupt)()


#: seconds after which a signal swallowed by a finalizer is sent again
REDELIVERY_DELAY_S = 0.05
#: the ``sys.unraisablehook`` that :func:`install_signal_handlers` replaced
_previous_unraisablehook = None


def swallowed_signal(exc: BaseException | None) -> int | None:
    """The signal whose handler raised ``exc`` (ours: ``KeyboardInterrupt`` for SIGINT, :class:`Terminated`
    for SIGTERM; Prefect's: ``TerminationSignal``, which names its signal), or None for any other exception."""
    if isinstance(exc, HungUp):
        return signal.SIGHUP
    if isinstance(exc, Terminated):
        return signal.SIGTERM
    if isinstance(exc, KeyboardInterrupt):
        return signal.SIGINT
    signum = getattr(exc, "signal", None)
    return signum if type(exc).__name__ == "TerminationSignal" and isinstance(signum, int) else None


def _redeliver_swallowed_signal(unraisable) -> None:
    """``sys.unraisablehook``: an interrupt raised inside a finalizer is reported and dropped by Python; send its
    signal again, from a timer thread, so the main thread receives it once the finalizer has returned. Anything
    else goes to the hook this one replaced."""
    signum = swallowed_signal(unraisable.exc_value)
    if signum is None:
        (_previous_unraisablehook or sys.__unraisablehook__)(unraisable)
        return
    print(f"codesign: signal {signal.Signals(signum).name} arrived inside a finalizer; sending it again",
          file=sys.stderr)
    timer = threading.Timer(REDELIVERY_DELAY_S, os.kill, (os.getpid(), signum))
    timer.daemon = True
    timer.start()


def install_signal_handlers() -> dict[int, object]:
    """Record SIGINT, SIGTERM and SIGHUP, and make each unwind the stack like Ctrl-C (``finally`` blocks and
    context managers run). Libraries may turn the ``KeyboardInterrupt`` into something else (typer
    returns exit code 130 for both signals); :func:`received_signal` still knows which came. An interrupt
    a finalizer swallowed is sent again (:func:`_redeliver_swallowed_signal`).
    Returns the handlers it replaced (for :func:`restore_signal_handlers`)."""
    global _previous_unraisablehook
    _received.clear()
    if sys.unraisablehook is not _redeliver_swallowed_signal:
        _previous_unraisablehook = sys.unraisablehook
        sys.unraisablehook = _redeliver_swallowed_signal
    # a command started under `nohup` ignores SIGHUP on purpose (it must outlive its terminal): left so
    return {signum: signal.signal(signum, _on_signal) for signum in INTERRUPTS
            if not (signum == signal.SIGHUP and signal.getsignal(signum) is signal.SIG_IGN)}


def restore_signal_handlers(previous: dict[int, object]) -> None:
    global _previous_unraisablehook
    for signum, handler in previous.items():
        signal.signal(signum, handler)
    if sys.unraisablehook is _redeliver_swallowed_signal:
        sys.unraisablehook = _previous_unraisablehook or sys.__unraisablehook__
        _previous_unraisablehook = None


def received_signal() -> int | None:
    """The first interrupting signal this process received since :func:`install_signal_handlers`."""
    return _received[0] if _received else None


def note_foreign_sigterm(exc: BaseException) -> None:
    """Record SIGTERM when a library's own handler turned it into ``SystemExit(15)``: ``ray.init``
    replaces the process's SIGTERM handler with ``sys.exit(signal.SIGTERM)``."""
    if isinstance(exc, SystemExit) and exc.code == signal.SIGTERM and not _received:
        _received.append(signal.SIGTERM)


def stop_descendants(grace_s: float = 10.0) -> int:
    """Stop every process this one started, children of children included: SIGTERM, then SIGKILL after
    ``grace_s`` seconds. Returns how many were stopped. Signals are ignored meanwhile, so a second
    Ctrl-C cannot cut the clean-up short."""
    import psutil

    if threading.current_thread() is threading.main_thread():  # only the main thread may set handlers
        for signum in INTERRUPTS:
            signal.signal(signum, signal.SIG_IGN)
    stopped = 0
    for _ in range(3):  # a process may start another while it is being stopped
        try:
            tree = psutil.Process(os.getpid()).children(recursive=True)
        except psutil.Error:
            return stopped
        if not tree:
            break
        for process in tree:
            try:
                process.terminate()
            except psutil.Error:
                pass
        _, alive = psutil.wait_procs(tree, timeout=grace_s)
        for process in alive:
            try:
                process.kill()
            except psutil.Error:
                pass
        psutil.wait_procs(alive, timeout=grace_s)
        stopped += len(tree)
    return stopped


def exit_after_interrupt(code: int, message: str) -> None:
    """Stop the children, print ``message``, and leave now with ``code``. Callable from any thread (a watchdog
    that finds the command's Prefect server gone stops the command with it).

    ``os._exit`` rather than ``sys.exit``: a worker thread still inside a task would otherwise keep the
    interpreter alive until the task ends (Python joins non-daemon threads on exit).
    """
    stop_descendants()
    print(message, file=sys.stderr)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)
