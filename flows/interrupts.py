"""Interrupts (Ctrl-C, SIGTERM): keep finished work, stop every child process, exit 130 / 143.

Python turns SIGINT into ``KeyboardInterrupt``; :func:`install_sigterm_handler` turns SIGTERM into
:class:`Terminated` (a ``KeyboardInterrupt``, so Prefect and Ray unwind the same way for both). Prefect's
own SIGTERM bridge raises ``TerminationSignal`` inside a flow run; :func:`interrupt_exit_code` reads
all three. After an interrupt, :func:`stop_descendants` stops what the command started: Prefect's
temporary server (uvicorn), the local Ray cluster (GCS, raylet, workers), process-pool workers,
``prefect server start`` under ``codesign ui``.

Finished work needs no saving: every result file is written atomically when it is finished, and a
training checkpoints as it goes, so rerunning the command resumes.
"""

from __future__ import annotations

import os
import signal
import sys

#: exit codes of a command stopped by a signal (the shell's convention: 128 + signal number)
EXIT_SIGINT = 128 + signal.SIGINT
EXIT_SIGTERM = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM."""

    signal = signal.SIGTERM


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


def install_sigterm_handler() -> None:
    """Make SIGTERM unwind the stack like Ctrl-C does (so ``finally`` blocks and context managers run)."""
    signal.signal(signal.SIGTERM, _raise_terminated)


def interrupt_exit_code(exc: BaseException) -> int | None:
    """130 or 143 if ``exc`` (or what it was raised from) is an interrupt, else None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, Terminated):
            return EXIT_SIGTERM
        if isinstance(exc, KeyboardInterrupt):
            return EXIT_SIGINT
        if type(exc).__name__ == "TerminationSignal" and isinstance(getattr(exc, "signal", None), int):
            return 128 + int(exc.signal)  # Prefect's SIGTERM bridge inside a flow run
        exc = exc.__cause__ or exc.__context__
    return None


def stop_descendants(grace_s: float = 10.0) -> int:
    """Stop every process this one started, children of children included: SIGTERM, then SIGKILL after
    ``grace_s`` seconds. Returns how many were stopped. Signals are ignored meanwhile, so a second
    Ctrl-C cannot cut the clean-up short."""
    import psutil

    for signum in (signal.SIGINT, signal.SIGTERM):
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
    """Stop the children, print ``message``, and leave now with ``code``.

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
