"""Which Prefect server a command's flow runs report to, and a link to its runs that still works afterwards.

A command reports to the first of:

1. the server of ``PREFECT_API_URL`` (environment or Prefect profile), as it is;
2. a running ``codesign ui`` of the same ``PREFECT_HOME``: the ui announces itself in
   ``PREFECT_HOME/codesign-ui.json`` (:func:`announced_ui`) and is used when its API answers ``GET /health``
   within :data:`UI_PROBE_TIMEOUT_S` (:func:`running_ui`);
3. a temporary server that stops with the command: started here, in the driver, when tasks run in other
   processes (a process pool, Ray), so that all workers share it; otherwise the one Prefect starts for an
   in-process flow, started here too so that it stops even when the command is killed outright.

While a command reports to a lasting server (1 or 2), :func:`watching_api` probes it; one that has not
answered for :data:`API_LOST_AFTER_S` seconds (a stopped ``codesign ui``) stops the command with one
``error:`` line and exit code 1, its finished work kept, instead of Prefect's client retrying for minutes.

A temporary server writes into the same database (``PREFECT_HOME/prefect.db``) as ``codesign ui``, so the runs
stay visible there: :func:`run_link_line` prints the command that shows them and the link that then works.
"""

from __future__ import annotations

import contextlib
import os
import shlex
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from orchestration.interrupts import exit_after_interrupt

#: the address ``codesign ui`` binds by default
UI_HOST = "127.0.0.1"
UI_PORT = 4200
#: the file in PREFECT_HOME where a running ``codesign ui`` says where it is
UI_FILE_NAME = "codesign-ui.json"
#: seconds a command waits for an announced ui to answer before it starts a temporary server instead
UI_PROBE_TIMEOUT_S = 1.0
#: seconds without an answer after which a lasting server is taken as gone (the command stops, exit 1)
API_LOST_AFTER_S = 20.0
#: seconds between two probes of a lasting server's API
API_PROBE_INTERVAL_S = 2.0
#: the environment variables that choose the database a Prefect server opens (PREFECT_HOME holds the default one)
DATABASE_VARIABLES = ("PREFECT_HOME", "PREFECT_API_DATABASE_CONNECTION_URL", "PREFECT_SERVER_DATABASE_CONNECTION_URL")


@dataclass(frozen=True)
class PrefectServer:
    """The server a command's flow runs report to. ``ui_url``: where its UI shows them after the command
    (None: a temporary server, gone when the command ends); ``exported_api``: the API URL this module points
    the command at (a running ui's), None when the environment or profile already names the server or the
    server is Prefect's own temporary one."""

    ui_url: str | None
    exported_api: str | None = None

    @property
    def temporary(self) -> bool:
        return self.ui_url is None


def ui_url(host: str = UI_HOST, port: int = UI_PORT) -> str:
    """The URL at which a client on this machine reaches a ui bound to ``host:port`` (a wildcard address
    becomes 127.0.0.1)."""
    if host in ("0.0.0.0", "::", ""):
        host = "127.0.0.1"
    return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"


def ui_file() -> Path:
    """Where a running ``codesign ui`` announces itself: ``PREFECT_HOME/codesign-ui.json``."""
    from prefect.settings import PREFECT_HOME

    return Path(PREFECT_HOME.value()) / UI_FILE_NAME


@contextlib.contextmanager
def announced_ui(host: str, port: int) -> Iterator[str]:
    """Announce the ui of ``host:port`` in :func:`ui_file` while the block runs (the file is removed at the
    end unless another ui has announced itself since); yields the ui's URL."""
    import json

    from codesign_core.io import atomic_write_text

    url, path = ui_url(host, port), ui_file()
    record = {"url": url, "pid": os.getpid()}
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(record) + "\n")
    try:
        yield url
    finally:
        if _read_ui_file(path) == record:
            path.unlink(missing_ok=True)


def _read_ui_file(path: Path) -> dict | None:
    """The record of a ui file, or None if there is none or it is not one (never an error)."""
    from codesign_core.io import read_json_file

    try:
        record = read_json_file(path, "ui file", ValueError)
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("url"), str) else None


def running_ui() -> str | None:
    """The URL of the ``codesign ui`` announced in :func:`ui_file` if its API answers now, else None (no ui,
    a stale file, or a ui still starting)."""
    path = ui_file()
    record = _read_ui_file(path) if path.is_file() else None
    if record is None:
        return None
    import httpx

    try:
        answer = httpx.get(record["url"].rstrip("/") + "/api/health", timeout=UI_PROBE_TIMEOUT_S)
    except (httpx.HTTPError, ValueError):
        return None
    return record["url"].rstrip("/") if answer.status_code == 200 else None


@contextlib.contextmanager
def reporting_to(api_url: str) -> Iterator[None]:
    """Point this process's Prefect client, and every worker it starts (through the environment), at
    ``api_url`` while the block runs."""
    from prefect.settings import PREFECT_API_URL, temporary_settings

    previous = os.environ.get("PREFECT_API_URL")
    os.environ["PREFECT_API_URL"] = api_url
    try:
        with temporary_settings({PREFECT_API_URL: api_url}):
            yield
    finally:
        if previous is None:
            os.environ.pop("PREFECT_API_URL", None)
        else:
            os.environ["PREFECT_API_URL"] = previous


def _drain_prefect_workers(timeout_s: float = 10.0) -> None:
    """Send queued logs and events before the command ends (else they retry against a stopped server)."""
    from prefect.events.worker import EventsWorker
    from prefect.logging.handlers import APILogWorker

    APILogWorker.drain_all(timeout=timeout_s)
    EventsWorker.drain_all(timeout=timeout_s)


def _configured_ui_url() -> str | None:
    """The UI of the server ``PREFECT_API_URL`` names (Prefect's own rule, e.g. ``.../api`` -> ``...``), or None
    when none is configured."""
    from prefect.settings import PREFECT_API_URL, PREFECT_UI_URL

    if not PREFECT_API_URL.value():
        return None
    return (PREFECT_UI_URL.value() or PREFECT_API_URL.value().removesuffix("/api")).rstrip("/")


def lasting_server() -> PrefectServer | None:
    """The server that outlives the command: ``PREFECT_API_URL``'s, else a running ``codesign ui``'s; None when
    there is neither."""
    if (configured := _configured_ui_url()) is not None:
        return PrefectServer(configured)
    if (ui := running_ui()) is not None:
        return PrefectServer(ui, exported_api=ui + "/api")
    return None


@contextlib.contextmanager
def reporting_to_lasting(server: PrefectServer) -> Iterator[None]:
    """Report to the :func:`lasting_server` ``server`` while the block runs, and send the queued logs and
    events at its end."""
    with reporting_to(server.exported_api) if server.exported_api else contextlib.nullcontext():
        yield
        _drain_prefect_workers()


@contextlib.contextmanager
def command_server(executor: str) -> Iterator[PrefectServer]:
    """Make the command's flow runs, and every worker of ``executor`` (threads, processes, ray, auto), report
    to one Prefect server, chosen as the module docstring says; yields it."""
    if (server := lasting_server()) is not None:
        with reporting_to_lasting(server), watching_api(server.exported_api or _configured_api_url()):
            yield server
        return
    if executor == "threads":  # in process: Prefect's own temporary server, shared with the process's later flows
        _start_prefects_own_server()
        yield PrefectServer(None)
        return
    temporary = _server_of_its_own()
    temporary.start()
    try:
        with reporting_to(temporary.api_url):
            yield PrefectServer(None)
            _drain_prefect_workers()
    finally:
        temporary.stop()


def _configured_api_url() -> str:
    from prefect.settings import PREFECT_API_URL

    return str(PREFECT_API_URL.value())


def api_answers(api_url: str, timeout_s: float = 5.0) -> bool:
    """Whether a Prefect API answers ``GET /health`` at all (any HTTP status: a server is there)."""
    import httpx

    try:
        httpx.get(api_url.rstrip("/") + "/health", timeout=timeout_s)
    except (httpx.HTTPError, ValueError):
        return False
    return True


@contextlib.contextmanager
def watching_api(api_url: str) -> Iterator[None]:
    """While the block runs, probe the API at ``api_url`` every :data:`API_PROBE_INTERVAL_S`; once it has not
    answered for :data:`API_LOST_AFTER_S`, stop the command from the watching thread (its children stopped,
    one ``error:`` line, exit code 1; finished work is on disk already, so a rerun resumes)."""
    import threading
    import time

    stopped = threading.Event()

    def watch() -> None:
        answered = time.monotonic()
        while not stopped.wait(API_PROBE_INTERVAL_S):
            if api_answers(api_url, timeout_s=API_PROBE_INTERVAL_S):
                answered = time.monotonic()
            elif time.monotonic() - answered >= API_LOST_AFTER_S and not stopped.is_set():
                exit_after_interrupt(1, f"error: the Prefect server at {api_url} stopped answering (was `codesign ui` "
                                        "stopped?); finished results are kept: rerun the same command to resume")

    thread = threading.Thread(target=watch, name="codesign-api-watch", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stopped.set()


def _server_of_its_own():
    """Prefect's temporary server (``SubprocessASGIServer``), started in a session of its own and set to stop
    when the command's process dies.

    In the command's process group, a Ctrl-C in the terminal (or a supervisor signalling the group) would
    stop the server at the same moment as the command, which then retries for minutes to record its runs
    as crashed on a server that is gone. Out of the group, only the command stops it (``stop()``), after
    those records; and the parent-death signal (Linux) stops it even when the command is killed outright.
    """
    import typing

    from prefect.server.api import server as prefect_server

    class OwnSessionServer(prefect_server.SubprocessASGIServer):
        _instances: typing.ClassVar[dict] = {}  # not shared with the servers Prefect starts itself

        def _run_uvicorn_command(self):
            with _server_processes_started(start_new_session=True, preexec_fn=stop_with_parent):
                return super()._run_uvicorn_command()

    return OwnSessionServer()


def _start_prefects_own_server() -> None:
    """Start the temporary server Prefect starts for an in-process flow (its singleton, which the process's
    later flows reuse) now, with the parent-death signal, so that a command killed outright (SIGKILL) leaves
    no server behind. Left to Prefect off the main thread (the signal follows the thread that started the
    child, and a worker thread may end before the command) or when Prefect may not start one."""
    import threading

    from prefect.server.api import server as prefect_server
    from prefect.settings import PREFECT_SERVER_EPHEMERAL_ENABLED

    if threading.current_thread() is not threading.main_thread() or not PREFECT_SERVER_EPHEMERAL_ENABLED.value():
        return
    server = prefect_server.SubprocessASGIServer()
    if not server.running:
        with _server_processes_started(preexec_fn=stop_with_parent):
            server.start()


@contextlib.contextmanager
def _server_processes_started(**popen_options) -> Iterator[None]:
    """While the block runs, Prefect's server module starts its uvicorn process with ``popen_options``."""
    import functools
    import subprocess
    import types

    from prefect.server.api import server as prefect_server

    popen = functools.partial(subprocess.Popen, **popen_options)
    prefect_server.subprocess = types.SimpleNamespace(**{**vars(subprocess), "Popen": popen})
    try:
        yield
    finally:
        prefect_server.subprocess = subprocess


def stop_with_parent() -> None:
    """In a child process before it runs: receive SIGTERM when the parent exits (Linux; elsewhere nothing)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


# the flow runs a command started, for its link -------------------------------------------------------------
_started_flow_runs: list[str] = []


def recorded(flow):
    """``flow`` (a Prefect flow) that records its flow run's id when it starts running (its subflows are not
    recorded): :func:`started_flow_runs` then names the run a command's link points to."""
    return flow.with_options(on_running=[*flow.on_running_hooks, _record_flow_run])


def _record_flow_run(flow, flow_run, state) -> None:
    """Prefect's ``on_running`` hook of :func:`recorded` flows."""
    _started_flow_runs.append(str(flow_run.id))


def started_flow_runs() -> list[str]:
    """The ids of the :func:`recorded` flow runs this process started, oldest first."""
    return list(_started_flow_runs)


def ui_command() -> str:
    """The shell command that starts a ui on this command's Prefect database: ``codesign ui``, preceded by the
    variables that chose the database when they are set (e.g. ``PREFECT_HOME=/data/prefect codesign ui``)."""
    settings = [f"{name}={shlex.quote(os.environ[name])}" for name in DATABASE_VARIABLES if os.environ.get(name)]
    return " ".join([*settings, "codesign", "ui"])


def run_link_line(server: PrefectServer, flow_run_id: str) -> str:
    """The line a command prints after its flow run ``flow_run_id``: the run's link on ``server``'s UI, or, for a
    temporary server, the command that shows the run afterwards and the link that then works."""
    if not server.temporary:
        return f"Prefect UI of this run: {server.ui_url}/runs/flow-run/{flow_run_id}"
    return (f"this run stays in Prefect's database: run `{ui_command()}` and open "
            f"{ui_url()}/runs/flow-run/{flow_run_id}")
