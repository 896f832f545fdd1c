"""Benchmark of a small command's start-up (issue 15): a bare Prefect flow against a small ``codesign evaluate``.

Each run is a fresh Python process under the Prefect settings the CLI uses: no ``PREFECT_API_URL``, so both
start Prefect's temporary server; analytics off; the benchmark's own throwaway ``PREFECT_HOME`` (its database
is created by one warm-up run that is not timed) and a fresh result store per run, so no cached chunk is
reused. The two are timed alternately, so that both see the same load. Prints one JSON line: the median wall
seconds of (a) the bare flow, (b) the command, and (b) - (a). Goal: at most 8 s.

    python benchmarks/small_command.py [--repeats 3] [--episodes 20] [--executor auto|threads|processes|ray]
                                       [--with-ui]

``--with-ui`` also times the command while a ``codesign ui`` of the same ``PREFECT_HOME`` runs (the command
then reports to that server instead of starting a temporary one).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from codesign_cli.runner import PREFECT_DEFAULTS  # what the CLI sets before any flow runs

#: a trivial flow, run as a script in a fresh process
BARE_FLOW = """
from prefect import flow

@flow
def trivial() -> int:
    return 1

trivial()
"""
CODESIGN = Path(sys.executable).with_name("codesign")


def prefect_env(home: Path, store: Path) -> dict[str, str]:
    """This process's environment with the CLI's Prefect settings, ``home`` as PREFECT_HOME, ``store`` for task
    results, and neither a Prefect API nor a Ray cluster to join (a fresh, local set-up)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PREFECT_API_URL", "RAY_ADDRESS")}
    return env | PREFECT_DEFAULTS | {"PREFECT_HOME": str(home), "PREFECT_LOCAL_STORAGE_PATH": str(store)}


def timed(command: list[str], env: dict[str, str]) -> float:
    """Wall seconds of ``command`` run to completion (it must succeed)."""
    start = time.perf_counter()
    result = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({result.returncode}): {result.stderr.strip()[-2000:]}")
    return wall


def evaluate_command(out: Path, episodes: int, executor: str | None) -> list[str]:
    """The issue's small evaluation: nearest-feasible, one scale (50 tasks, 5 UAVs), ``episodes`` episodes."""
    command = [str(CODESIGN), "evaluate", "--policy", "nearest", "--talents", "fixed:10,23,4", "--scales", "50x5",
               "--episodes", str(episodes), "--out", str(out)]
    return command + (["--executor", executor] if executor else [])


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextmanager
def running_ui(env: dict[str, str], timeout_s: float = 180.0) -> Iterator[None]:
    """A ``codesign ui`` on a free port with ``env``, until the block ends (its process group is stopped)."""
    port = free_port()
    ui = subprocess.Popen([str(CODESIGN), "ui", "--port", str(port)], env=env, start_new_session=True,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2):
                    break
            except OSError:
                if time.monotonic() > deadline or ui.poll() is not None:
                    raise SystemExit("codesign ui did not answer") from None
                time.sleep(0.5)
        yield
    finally:
        os.killpg(ui.pid, signal.SIGTERM)
        try:
            ui.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(ui.pid, signal.SIGKILL)
            ui.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each (the median is reported)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes of the evaluation")
    parser.add_argument("--executor", default=None, help="--executor of the evaluation (default: the command's)")
    parser.add_argument("--with-ui", action="store_true", help="also time the command with `codesign ui` running")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="small-command-") as tmp:
        root = Path(tmp)

        def env(run: str) -> dict[str, str]:
            return prefect_env(root / "prefect-home", root / f"store-{run}")

        timed([sys.executable, "-c", BARE_FLOW], env("warm-up"))  # creates the database: not timed
        bare, command = [], []
        for k in range(args.repeats):
            bare.append(timed([sys.executable, "-c", BARE_FLOW], env(f"bare-{k}")))
            command.append(timed(evaluate_command(root / f"out-{k}", args.episodes, args.executor), env(f"cmd-{k}")))
        bare_s, command_s = round(statistics.median(bare), 2), round(statistics.median(command), 2)
        result = {
            "benchmark": "small_command", "cpus": os.cpu_count(), "repeats": args.repeats,
            "episodes": args.episodes, "executor": args.executor or "default",
            "bare_flow_wall_s": bare_s, "evaluate_wall_s": command_s, "difference_s": round(command_s - bare_s, 2),
            "bare_flow_runs_s": [round(x, 2) for x in bare], "evaluate_runs_s": [round(x, 2) for x in command],
        }
        if args.with_ui:
            with running_ui(env("ui")):
                with_ui = [timed(evaluate_command(root / f"out-ui-{k}", args.episodes, args.executor),
                                 env(f"cmd-ui-{k}")) for k in range(args.repeats)]
            result["evaluate_with_ui_wall_s"] = round(statistics.median(with_ui), 2)
            result["evaluate_with_ui_runs_s"] = [round(x, 2) for x in with_ui]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
