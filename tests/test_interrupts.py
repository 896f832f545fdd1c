"""Interrupts (Ctrl-C = SIGINT, SIGTERM, SIGHUP) keep finished work, exit 130 / 143 / 129, leave no child
process behind, and the rerun resumes.

Each command runs as a real ``codesign`` process with a unique tag in its environment; every process it
starts (Prefect's temporary server, Ray, ``prefect server start``) inherits the tag, so a survivor is
found by scanning ``/proc`` for it after the command has exited.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from codesign_core.io import read_table
from tests.processes import cpu_seconds, prefect_home, tagged_processes

TAG = "CODESIGN_TEST_TAG"


def _start(args: list[str], tmp_path: Path, log: str, own_group: bool = False) -> tuple[subprocess.Popen, str]:
    """The command as a child process (``own_group``: in a process group of its own, as a terminal's job)."""
    tag = uuid.uuid4().hex
    env = {**os.environ, TAG: tag, "PREFECT_HOME": str(prefect_home(tmp_path / "prefect-home"))}
    env.pop("PREFECT_API_URL", None)  # the command starts (and must stop) its own temporary server
    with open(tmp_path / log, "w") as handle:  # the child keeps its own copy of the descriptor
        process = subprocess.Popen([sys.executable, "-m", "codesign_cli", *args], env=env, stdout=handle,
                                   stderr=subprocess.STDOUT, cwd=Path(__file__).resolve().parents[1],
                                   start_new_session=own_group)
    return process, tag


def _wait_for(condition, timeout_s: float, process: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if process.poll() is not None:
            pytest.fail(f"the command ended (code {process.returncode}) before {what}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)


def _assert_no_survivors(tag: str) -> None:
    deadline = time.monotonic() + 5  # reparented processes may need a moment to be reaped
    while (alive := tagged_processes(TAG, tag)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not alive, f"processes outlived the command: {alive}"


def _command_line(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:  # the process has ended
        return b""


def _checkpoints(folder: Path) -> list[Path]:
    return sorted((folder / "checkpoints").glob("update_*.pt")) if (folder / "checkpoints").is_dir() else []


TRAIN = ["train", "--preset", "smoke", "--talents", "fixed:9,30,3", "--total-decisions", "8192"]


# the default suite keeps Ctrl-C (SIGTERM to a command has default tests of its own below: during an OR-Tools search
# and to a process pool); `make test-slow` runs SIGTERM here too
@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130),
                                          pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow)],
                         ids=["sigint", "sigterm"])
def test_interrupted_first_training_keeps_its_checkpoints_stops_its_children_and_resumes(tmp_path, signum, code):
    out = tmp_path / "train"  # a new folder: the command creates it
    process, tag = _start([*TRAIN, "--out", str(out)], tmp_path, "first.log")
    _wait_for(lambda: len(_checkpoints(out)) >= 2, 180, process, "two checkpoints")
    process.send_signal(signum)
    assert process.wait(timeout=60) == code, (tmp_path / "first.log").read_text()[-2000:]
    _assert_no_survivors(tag)
    kept = _checkpoints(out)
    assert kept and (out / "config.yaml").is_file(), "the interrupt removed finished work"
    assert "interrupted" in (tmp_path / "first.log").read_text()

    rerun, tag = _start([*TRAIN, "--out", str(out)], tmp_path, "rerun.log")
    assert rerun.wait(timeout=300) == 0, (tmp_path / "rerun.log").read_text()[-2000:]
    _assert_no_survivors(tag)
    history = read_table(out / "training_history.parquet", "training_history")
    assert history["update"].tolist() == list(range(1, len(history) + 1))
    assert history["decisions"].iloc[-1] >= 8192


def test_sigterm_during_an_ortools_search_stops_the_command(tmp_path, monkeypatch):
    """An interrupt that arrives while OR-Tools searches runs its handler inside the search's Python callback,
    where OR-Tools swallows the exception: the planner must still stop (here in a warm start cloning OR-Tools
    plans, which spends most of its time in the search)."""
    config = tmp_path / "teacher.yaml"
    config.write_text("training:\n  imitation:\n    decisions: 100000\n    teacher: ortools\n"
                      "    ortools_solutions: 500\n")
    out = tmp_path / "train"
    monkeypatch.setenv("PYTHONUNBUFFERED", "1")  # its log tells when the warm start begins
    monkeypatch.setenv("PREFECT_LOGGING_LEVEL", "INFO")
    process, tag = _start([*TRAIN, "--config", str(config), "--out", str(out)], tmp_path, "teacher.log")
    _wait_for(lambda: "warm start, cloning" in (tmp_path / "teacher.log").read_text(), 180, process, "the warm start")
    planning_from = cpu_seconds([process.pid])
    _wait_for(lambda: cpu_seconds([process.pid]) - planning_from >= 2.0, 60, process,
              "2 CPU seconds inside the planning of the teacher's plans")
    process.send_signal(signal.SIGTERM)
    try:
        code = process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("SIGTERM during the OR-Tools search did not stop the command within 60 s")
    assert code == 143, (tmp_path / "teacher.log").read_text()[-2000:]
    _assert_no_survivors(tag)


# the default suite keeps the process pool (the measured 530 s); `make test-slow` runs the threads too
@pytest.mark.parametrize("executor", ["processes", pytest.param("threads", marks=pytest.mark.slow)])
def test_sigterm_to_the_command_alone_stops_its_pool_at_once(tmp_path, monkeypatch, executor):
    """SIGTERM sent to the command's process only (as a scheduler or ``kill`` sends it; Ctrl-C reaches the
    whole group) while a pool runs a long OR-Tools chunk: Prefect's pools wait for the chunk to end (minutes);
    the command must stop its worker processes, or the searches of its worker threads, and leave with 143 at
    once (orchestration/interruptible_runners.py)."""
    config = tmp_path / "long-search.yaml"
    config.write_text("evaluation:\n  ortools_solution_limit: 100000\n  ortools_time_limit_s: 600\n")
    monkeypatch.setenv("PYTHONUNBUFFERED", "1")  # its log tells when the flow run begins
    monkeypatch.setenv("PREFECT_LOGGING_LEVEL", "INFO")
    log = tmp_path / "evaluate.log"
    process, tag = _start(["evaluate", "--preset", "smoke", "--config", str(config), "--policy", "ortools",
                           "--talents", "fixed:9.1,31.1,3", "--scales", "50x5", "--episodes", "4",
                           "--executor", executor, "--workers", "1", "--out", str(tmp_path / "ev")],
                          tmp_path, log.name)

    def workers() -> list[int]:
        if executor == "threads":
            return [process.pid]
        return [pid for pid in tagged_processes(TAG, tag) if b"multiprocessing" in _command_line(pid)]

    _wait_for(lambda: workers() and "Beginning flow run" in log.read_text(), 120, process, "the evaluation's flow run")
    # inside the search: a worker process imports the project first (about 4 CPU seconds), then searches
    busy_from = 0.0 if executor == "processes" else cpu_seconds(workers())
    _wait_for(lambda: cpu_seconds(workers()) - busy_from >= 7.0, 120, process, "7 CPU seconds of the worker")
    started = time.monotonic()
    process.send_signal(signal.SIGTERM)
    try:
        code = process.wait(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail(f"SIGTERM did not stop the command's {executor} pool within 60 s")
    assert code == 143, log.read_text()[-2000:]
    assert time.monotonic() - started < 60
    assert not list((tmp_path / "ev").glob("*.parquet")), "a cut-short search was kept as a result"
    _assert_no_survivors(tag)
    # one server for the command and its pool (the pool's forwarding thread started a second one before)
    assert log.read_text().count("Starting temporary server") == 1, log.read_text()[-2000:]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _answers(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
        return True
    except OSError:
        return False


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143),
                                          pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow),
                                          pytest.param(signal.SIGKILL, -9, marks=pytest.mark.slow)])
def test_a_signal_stops_codesign_ui_and_its_prefect_server(tmp_path, signum, code):
    """SIGTERM and SIGHUP (a closed terminal) stop the ui cleanly; SIGKILL leaves no chance to, and the server
    stops by its parent-death signal."""
    port = _free_port()
    process, tag = _start(["ui", "--port", str(port)], tmp_path, "ui.log")
    _wait_for(lambda: _answers(port), 120, process, "the Prefect server to listen")
    process.send_signal(signum)
    assert process.wait(timeout=60) == code, (tmp_path / "ui.log").read_text()[-2000:]
    _assert_no_survivors(tag)
    assert not _answers(port)


@pytest.mark.slow
def test_sigterm_during_a_reproduction_keeps_the_fronts_and_stops_ray(tmp_path):
    out = tmp_path / "run"
    args = ["run", "--preset", "smoke", "--out", str(out)]
    process, tag = _start(args, tmp_path, "run.log")
    _wait_for(lambda: ((out / "mrta" / "pareto.parquet").is_file()
                       and list(out.glob("*/seed-*/codesign/checkpoints/*.pt"))),
              600, process, "a front and a co-design checkpoint")
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=120) == 143, (tmp_path / "run.log").read_text()[-2000:]
    _assert_no_survivors(tag)
    front = (out / "mrta" / "pareto.parquet").read_bytes()
    rerun, tag = _start(args, tmp_path, "rerun.log")
    assert rerun.wait(timeout=900) == 0, (tmp_path / "rerun.log").read_text()[-2000:]
    _assert_no_survivors(tag)
    assert (out / "mrta" / "pareto.parquet").read_bytes() == front
    assert (out / "report.md").is_file()


@pytest.mark.slow
def test_a_training_whose_ui_goes_away_stops_within_30_s_and_resumes(tmp_path):
    """A training reports to a running ``codesign ui``; the ui is killed (its server with it): the training
    stops within 30 s with one ``error:`` line last and exit code 1, leaves no process, and a rerun resumes."""
    port = _free_port()
    ui, ui_tag = _start(["ui", "--port", str(port)], tmp_path, "ui.log")
    _wait_for(lambda: _answers(port), 120, ui, "the Prefect server to listen")
    out = tmp_path / "train"
    train = [*TRAIN[:-1], "65536", "--out", str(out)]
    process, tag = _start(train, tmp_path, "train.log")
    _wait_for(lambda: len(_checkpoints(out)) >= 1, 300, process, "a checkpoint")
    ui.kill()
    killed = time.monotonic()
    assert process.wait(timeout=90) == 1, (tmp_path / "train.log").read_text()[-2000:]
    assert time.monotonic() - killed <= 30
    last = (tmp_path / "train.log").read_text().strip().splitlines()[-1]
    assert last.startswith("error: the Prefect server at ") and "rerun" in last, last
    _assert_no_survivors(tag)
    _assert_no_survivors(ui_tag)
    kept = _checkpoints(out)
    assert kept, "finished work was lost"
    rerun, tag = _start(train, tmp_path, "rerun.log")
    assert rerun.wait(timeout=600) == 0, (tmp_path / "rerun.log").read_text()[-2000:]
    _assert_no_survivors(tag)
    history = read_table(out / "training_history.parquet", "training_history")
    assert history["update"].tolist() == list(range(1, len(history) + 1))


def test_the_temporary_server_of_a_command_is_out_of_its_process_group():
    """A terminal's Ctrl-C signals the whole group: the server must outlive the command's last records."""
    import httpx

    from orchestration.prefect_api import _server_of_its_own

    server = _server_of_its_own()
    server.start()
    try:
        pid = server.server_process.pid
        assert os.getpgid(pid) != os.getpgid(0) and os.getsid(pid) == pid
        assert httpx.get(server.api_url + "/health", timeout=10).status_code == 200
    finally:
        server.stop()
    assert server.server_process is None


def test_a_command_on_threads_killed_outright_leaves_no_temporary_server(tmp_path):
    """SIGKILL runs no handler and no atexit: Prefect's own temporary server (an in-process flow's) must stop
    with the command through the parent-death signal, not run on."""
    out = tmp_path / "train"
    process, tag = _start([*TRAIN, "--out", str(out)], tmp_path, "train.log")

    def server_started() -> bool:
        return any(b"uvicorn" in _command_line(pid) for pid in tagged_processes(TAG, tag) if pid != process.pid)

    _wait_for(server_started, 120, process, "its temporary server")
    process.kill()
    assert process.wait(timeout=30) == -signal.SIGKILL
    _assert_no_survivors(tag)


@pytest.mark.slow
def test_ctrl_c_to_the_whole_group_during_training_on_ray_exits_promptly(tmp_path):
    """SIGINT to every process of the command's group, as a terminal's Ctrl-C: the command exits 130 within
    seconds (not after minutes of retries against a stopped Prefect server) and leaves nothing running."""
    out = tmp_path / "run"
    process, tag = _start(["run", "--preset", "smoke", "--out", str(out)], tmp_path, "run.log", own_group=True)
    _wait_for(lambda: list(out.glob("*/seed-*/codesign/checkpoints/*.pt")), 600, process, "a co-design checkpoint")
    started = time.monotonic()
    os.killpg(process.pid, signal.SIGINT)
    assert process.wait(timeout=60) == 130, (tmp_path / "run.log").read_text()[-2000:]
    assert time.monotonic() - started < 30
    _assert_no_survivors(tag)
    assert (out / "mrta" / "pareto.parquet").is_file()
