"""Interrupts that survive native code which swallows Python exceptions.

A signal handler runs at the next Python bytecode of the main thread. While OR-Tools searches, the only Python
code that runs is the search's own callback (``AddAtSolutionCallback``), and OR-Tools swallows any exception
raised in it: the ``KeyboardInterrupt`` of a Ctrl-C, or the exception a SIGTERM handler raises (this project's,
or Prefect's ``TerminationSignal`` inside a flow run), would vanish and the command would run on. Around such a
search, :func:`recording_interrupts` wraps whatever SIGINT and SIGTERM handlers are installed so that the
exception they raise is also recorded (SIGHUP's too): the callback stops the search when :func:`stop_requested`, and the
exception is raised again once the search has returned.

A search in a worker thread (an evaluation chunk on the threads executor) runs no handler at all: while an
interrupt unwinds the command, which waits for its worker threads, :func:`searches_stopped` asks every search
of the process to stop, and each raises :class:`SearchStopped` once it has returned, so that a cut-short plan
is never kept as a result.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator

#: the interrupt raised during the current native search and not yet raised again (at most one)
_requested: list[BaseException] = []
_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: set while an interrupt unwinds the command: every native search of the process stops (:func:`searches_stopped`)
_stop_every_search = threading.Event()


class SearchStopped(RuntimeError):
    """A native search in a worker thread was stopped because the command is being interrupted; its plan,
    cut short, is discarded."""


def stop_requested() -> bool:
    """Whether the current native search should stop: an interrupt arrived during it, or the command is being
    interrupted (:func:`searches_stopped`)."""
    return bool(_requested) or _stop_every_search.is_set()


@contextlib.contextmanager
def searches_stopped() -> Iterator[None]:
    """While the block runs, every native search of this process stops at its next solution, those of worker
    threads too, and raises :class:`SearchStopped` once it has returned: for the block in which an interrupted
    command waits for its worker threads."""
    _stop_every_search.set()
    try:
        yield
    finally:
        _stop_every_search.clear()


def _recording(previous):
    def handler(signum, frame) -> None:
        action = previous[signum]
        try:
            if callable(action):
                action(signum, frame)
            elif action == signal.SIG_DFL:  # the default action (SIGTERM's: terminate), as if never wrapped
                signal.signal(signum, signal.SIG_DFL)
                os.kill(os.getpid(), signum)
        except BaseException as exc:
            if not _requested:  # the first: a later one may be an error of OR-Tools' callback bridge
                _requested.append(exc)
            raise
    return handler


@contextlib.contextmanager
def recording_interrupts() -> Iterator[None]:
    """Around a native search that calls back into Python: an interrupt arriving meanwhile runs the installed
    handler as before, and what the handler raises is kept; when the block ends without an exception of its
    own, the kept interrupt is raised. Off the main thread (where no handler runs) the block runs as is, and
    raises :class:`SearchStopped` if every search was asked to stop meanwhile (:func:`searches_stopped`)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        if _stop_every_search.is_set():
            raise SearchStopped("the command was interrupted during this search")
        return
    previous = {signum: signal.getsignal(signum) for signum in _SIGNALS}
    handler = _recording(previous)
    for signum in _SIGNALS:
        signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum, action in previous.items():
            signal.signal(signum, action)
        kept = _requested[:]
        _requested.clear()
    if kept:
        raise kept[0]
