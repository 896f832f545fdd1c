"""Where a flow's parallel tasks execute: Prefect task runners over threads, processes or Ray.

Workers in other processes (a process pool, Ray) must all talk to *one* Prefect API. Without a server,
each of them would start its own temporary one (6-15 s each), so :func:`shared_prefect_api` starts a
single temporary server in the driver and exports ``PREFECT_API_URL`` before any worker starts.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from tasks.ray_cluster import WORKER_ENV, ray_init_arguments  # noqa: F401  (WORKER_ENV: the workers' environment)


def make_task_runner(executor: str, workers: int | None = None, ray_address: str | None = None):
    """A Prefect task runner for ``executor`` in {'threads', 'processes', 'ray'}."""
    workers = workers or os.cpu_count() or 1
    if executor == "threads":
        from prefect.task_runners import ThreadPoolTaskRunner

        return ThreadPoolTaskRunner(max_workers=workers)
    if executor == "processes":
        from prefect.task_runners import ProcessPoolTaskRunner

        return ProcessPoolTaskRunner(max_workers=workers)
    if executor == "ray":
        from prefect_ray.task_runners import RayTaskRunner

        address, init_kwargs = ray_init_arguments(workers, ray_address)
        return RayTaskRunner(address=address, init_kwargs=init_kwargs)
    raise ValueError(f"unknown executor '{executor}' (choose from threads, processes, ray)")


def _drain_prefect_workers(timeout_s: float = 10.0) -> None:
    """Send queued logs and events before the server stops (else they retry against a dead server)."""
    from prefect.events.worker import EventsWorker
    from prefect.logging.handlers import APILogWorker

    APILogWorker.drain_all(timeout=timeout_s)
    EventsWorker.drain_all(timeout=timeout_s)


def with_executor(flow, execution, executor: str | None = None):
    """``flow`` with the task runner of ``executor`` (default: ``execution.executor``), sized and
    addressed by ``execution`` (an ExecutionConfig)."""
    return flow.with_options(
        task_runner=make_task_runner(executor or execution.executor, execution.workers, execution.ray_address)
    )


@contextlib.contextmanager
def shared_prefect_api(executor: str) -> Iterator[str | None]:
    """Make every worker use one Prefect API; yields its URL (None: in-process threads need nothing).

    If ``PREFECT_API_URL`` is already set (a real ``prefect server start``), it is used as is.
    """
    from prefect.settings import PREFECT_API_URL, temporary_settings

    configured = PREFECT_API_URL.value()
    if executor == "threads" or configured:
        yield configured
        return
    from prefect.server.api.server import SubprocessASGIServer

    server = SubprocessASGIServer()
    server.start()
    previous = os.environ.get("PREFECT_API_URL")
    os.environ["PREFECT_API_URL"] = server.api_url
    try:
        with temporary_settings({PREFECT_API_URL: server.api_url}):
            yield server.api_url
            _drain_prefect_workers()
    finally:
        if previous is None:
            os.environ.pop("PREFECT_API_URL", None)
        else:
            os.environ["PREFECT_API_URL"] = previous
        server.stop()


@contextlib.contextmanager
def task_results_in(folder: Path) -> Iterator[None]:
    """Persist cached task results (and their cache keys) under ``folder``, in this process and in every
    worker it starts: a run folder then resumes wherever it is rerun, whatever PREFECT_HOME is. Files in
    ``folder`` that are not codesign's JSON/Parquet records are set aside first (never decoded)."""
    from prefect.settings import PREFECT_LOCAL_STORAGE_PATH, temporary_settings

    from tasks.results import set_aside_foreign_records

    refused = set_aside_foreign_records(folder)
    if refused:
        print(f"warning: {len(refused)} file(s) in {folder} were not written by codesign (a task result must be "
              f"JSON or Parquet) and were moved to {refused[0].parent}; those stages are recomputed", file=sys.stderr)
    name, previous = "PREFECT_LOCAL_STORAGE_PATH", os.environ.get("PREFECT_LOCAL_STORAGE_PATH")
    os.environ[name] = str(folder.resolve())
    try:
        with temporary_settings({PREFECT_LOCAL_STORAGE_PATH: os.environ[name]}):
            yield
    finally:
        if previous is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = previous
