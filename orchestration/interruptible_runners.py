"""Prefect's thread- and process-pool task runners as the commands use them: stopped at once by an interrupt,
and a process pool's workers' logs and events sent to the command's own Prefect server.

Prefect's :class:`~prefect.task_runners.ProcessPoolTaskRunner` leaves its context with
``shutdown(cancel_futures=True, wait=True)``: it waits for every task already running in a worker process,
and runs those already handed to the pool. A SIGTERM sent to the command alone (a scheduler or ``kill``,
unlike Ctrl-C in a terminal, which signals the whole process group and so the workers too) then left the
command running until its chunks ended: an OR-Tools chunk runs for minutes (measured: 530 s after the
signal). On an interrupt this runner terminates its worker processes first, so the pool breaks, its futures
fail and the command leaves with 130 / 143; finished chunks are already cached and a rerun resumes from
them. Inside a flow run the interrupt arrives as Prefect's ``TerminationSignal`` (its own SIGTERM handler,
which re-sends the signal to the command's once the flow run has ended) or as ``KeyboardInterrupt``.

Prefect's :class:`~prefect.task_runners.ThreadPoolTaskRunner` waits for its running threads in the same way,
and a thread cannot be terminated: on an interrupt this runner waits inside
:func:`codesign_core.interruption.searches_stopped`, so that an OR-Tools search in a worker thread stops at its
next solution and its chunk fails instead of keeping a cut-short plan (a `codesign evaluate --executor threads`
of the same OR-Tools chunks still ran 9.5 min after its SIGTERM, until it was killed).

Prefect's process pool forwards its workers' logs and events from a thread of its own, started without the
caller's context, so Prefect's settings there are those it read when it was imported: no ``PREFECT_API_URL``
of the command's temporary server. The thread then started a second temporary server of its own at every
process-pool command (a server takes 13 s to start in a bare PREFECT_HOME, 5 s beside a migrated database; it
had no parent-death signal) and sent the workers' events there, where no UI shows
them. This runner's forwarding thread runs in the context of the flow run that entered the runner.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
from types import TracebackType

from prefect.exceptions import TerminationSignal
from prefect.task_runners import ProcessPoolTaskRunner, ThreadPoolTaskRunner

from codesign_core.interruption import searches_stopped
from orchestration.interrupts import received_signal


class _StopsOnInterrupt:
    """What both runners share: on an interrupt, Prefect's waiting exit (and its cancelling of a run's tasks,
    which Prefect calls while it handles the signal) runs inside :meth:`_stopping`."""

    def _stopping(self) -> contextlib.AbstractContextManager:
        raise NotImplementedError

    def __exit__(self, exc_type: type[BaseException] | None, exc_value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        with self._stopping() if is_interrupt(exc_value) else contextlib.nullcontext():
            super().__exit__(exc_type, exc_value, traceback)

    def cancel_all(self) -> None:
        with self._stopping() if is_interrupt(sys.exc_info()[1]) else contextlib.nullcontext():
            super().cancel_all()


class InterruptibleThreadPoolTaskRunner(_StopsOnInterrupt, ThreadPoolTaskRunner):
    """A :class:`~prefect.task_runners.ThreadPoolTaskRunner` whose native searches stop on an interrupt
    instead of being waited for."""

    def _stopping(self) -> contextlib.AbstractContextManager:
        return searches_stopped()


class InterruptibleProcessPoolTaskRunner(_StopsOnInterrupt, ProcessPoolTaskRunner):
    """A :class:`~prefect.task_runners.ProcessPoolTaskRunner` whose workers are terminated on an interrupt
    instead of waited for, and whose workers' logs and events reach the server of the flow run using it."""

    def __enter__(self):
        self._entering_context = contextvars.copy_context()  # read by the forwarding thread super() starts
        return super().__enter__()

    def _forward_subprocess_messages(self) -> None:
        """Prefect's forwarding of the workers' logs and events, in the context of the flow run that entered
        the runner (its settings: the command's server)."""
        self._entering_context.run(super()._forward_subprocess_messages)

    def _stopping(self) -> contextlib.AbstractContextManager:
        self.terminate_workers()
        return contextlib.nullcontext()

    def terminate_workers(self) -> None:
        """SIGTERM every worker process of the pool. ``ProcessPoolExecutor`` keeps them in its ``_processes``
        (pid -> process), the only handle on them it has."""
        executor = getattr(self, "_executor", None)
        for worker in list((getattr(executor, "_processes", None) or {}).values()):
            if worker.is_alive():
                worker.terminate()


def is_interrupt(exc: BaseException | None) -> bool:
    """Whether ``exc`` (the exception being handled, or None) is an interrupt's, or the command has received
    one (:func:`orchestration.interrupts.received_signal`)."""
    return isinstance(exc, (KeyboardInterrupt, TerminationSignal)) or received_signal() is not None
