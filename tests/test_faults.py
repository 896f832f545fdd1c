"""Fault injection: a killed evaluation resumes without replaying finished chunks, a killed Ray worker's
task is retried, and a write killed halfway leaves the previous file intact. (SIGKILL during training:
tests/test_training.py.) The two Ray tests take about a minute each: marked slow (`make test-slow`)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from codesign_cli.app import main
from codesign_core.io import read_table

CHUNKS = 8
EVAL_ARGS = ["--preset", "smoke", "--policy", "ortools", "--policy", "nearest", "--talents", "fixed:9.4,33,3",
             "--scales", "20x2", "--episodes", str(CHUNKS), "--ortools-time-limit", "0.5", "--seed", "3"]


def _one_episode_chunks(tmp: Path) -> Path:
    config = tmp / "chunks.yaml"
    config.write_text("evaluation:\n  chunk_size: 1\n")
    return config


def _evaluate(out: Path, storage: Path, config: Path) -> subprocess.Popen:
    """`codesign evaluate` on Ray in its own session, its task results kept in ``storage``."""
    env = {**os.environ, "PREFECT_LOCAL_STORAGE_PATH": str(storage)}
    env.pop("PREFECT_API_URL", None)
    argv = [sys.executable, "-m", "codesign_cli", "evaluate", "--out", str(out), "--config", str(config),
            "--executor", "ray", *EVAL_ARGS]
    return subprocess.Popen(argv, env=env, cwd=Path(__file__).resolve().parents[1], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _results(storage: Path) -> dict[Path, int]:
    return {p: p.stat().st_mtime_ns for p in storage.glob("*") if p.is_file()} if storage.exists() else {}


def _kill_session(proc: subprocess.Popen) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, prefect_api):
    """The evaluation table of the same command, run to the end in-process on threads."""
    tmp = tmp_path_factory.mktemp("uninterrupted")
    out = tmp / "out"
    assert main(["evaluate", "--out", str(out), "--config", str(_one_episode_chunks(tmp)), "--executor", "threads",
                 *EVAL_ARGS]) == 0
    return read_table(out / "evaluation.parquet", "evaluation")


def _wait_for(predicate, proc: subprocess.Popen, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc.poll() is not None:
            pytest.fail(f"{what}: the command ended ({proc.returncode}) first: {proc.stderr.read()[-2000:]}")
        time.sleep(0.1)
    pytest.fail(f"timed out waiting for {what}")


@pytest.mark.slow
def test_sigkill_during_a_ray_evaluation_then_rerun_replays_no_finished_chunk(uninterrupted, tmp_path):
    out, storage, config = tmp_path / "out", tmp_path / "results", _one_episode_chunks(tmp_path)
    proc = _evaluate(out, storage, config)
    _wait_for(lambda: len(_results(storage)) >= 3, proc, 300, "three finished chunks")
    _kill_session(proc)
    finished = _results(storage)
    assert 3 <= len(finished) < 2 * CHUNKS, "the kill came too late to interrupt anything"
    assert not (out / "evaluation.parquet").exists()

    rerun = _evaluate(out, storage, config)
    assert rerun.wait(timeout=300) == 0, rerun.stderr.read()[-3000:]
    after = _results(storage)
    assert len(after) == 2 * CHUNKS  # two policies x CHUNKS one-episode chunks, each computed once
    assert {p: after[p] for p in finished} == finished, "a finished chunk was computed again"
    table = read_table(out / "evaluation.parquet", "evaluation")
    pd.testing.assert_frame_equal(table, uninterrupted)


def _evaluation_workers(session: int) -> list[int]:
    """PIDs of Ray worker processes running an evaluation chunk, started by the raylet of ``session``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            title = (entry / "cmdline").read_bytes().split(b"\0")[0]
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            parent_group = os.getpgid(parent)
        except (OSError, ValueError, IndexError):
            continue
        if title.startswith(b"ray::evaluate-chunk") and parent_group == session:
            pids.append(int(entry.name))
    return pids


@pytest.mark.slow
def test_a_killed_ray_worker_is_retried_and_the_table_is_complete(uninterrupted, tmp_path):
    out, storage, config = tmp_path / "out", tmp_path / "results", _one_episode_chunks(tmp_path)
    proc = _evaluate(out, storage, config)
    victim = _wait_for(lambda: _evaluation_workers(proc.pid), proc, 300, "a Ray worker running a chunk")[0]
    os.kill(victim, signal.SIGKILL)
    assert proc.wait(timeout=300) == 0, proc.stderr.read()[-3000:]
    table = read_table(out / "evaluation.parquet", "evaluation")
    pd.testing.assert_frame_equal(table, uninterrupted)


WRITER = """
import sys
import numpy as np, pandas as pd
from codesign_core.io import atomic_write_text, write_table
table, text = sys.argv[1], sys.argv[2]
for i in range(10**9):
    k = i % 2
    write_table(pd.DataFrame({"k": np.full(200_000, k), "x": np.arange(200_000) * (k + 1)}), table, "evaluation")
    atomic_write_text(text, ('{"k": %d, "pad": "' % k) + "x" * 2_000_000 + '"}')
"""


def test_sigkill_during_writes_leaves_the_previous_file_intact(tmp_path):
    import json

    table, text = tmp_path / "t.parquet", tmp_path / "t.json"
    rng = np.random.default_rng(0)
    for _ in range(8):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(table), str(text)],
                                cwd=Path(__file__).resolve().parents[1])
        deadline = time.monotonic() + 60
        while not (table.exists() and text.exists()) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 0.6))  # somewhere inside a write, most of the time
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        frame = read_table(table, "evaluation")
        k = int(frame["k"].iloc[0])
        assert len(frame) == 200_000 and (frame["k"] == k).all() and (frame["x"] == np.arange(200_000) * (k + 1)).all()
        assert json.loads(text.read_text())["k"] in (0, 1)
