"""Wall time and peak memory of every stage of a ``codesign run``, as JSON.

Runs ``codesign run`` with the arguments given after ``--`` and samples, every ``--interval`` seconds, the
resident memory of its whole process tree (the driver, the local Ray cluster it starts and its workers, the
temporary Prefect server). When the run has finished, the run folder's ``costs.parquet`` gives each stage's
start and end (wall clock), and the samples inside that window give the stage's peak. Memory of nodes of a
remote Ray cluster is not seen.

    python benchmarks/reproduction_profile.py --timeline runs/paper-check.timeline.csv -- \\
        --preset paper --config paper-check.yaml --out runs/paper-check

Prints one JSON object: the command, its exit code, total wall seconds, peak resident MiB over the whole run,
and one row per stage (case, stage, wall_s, peak_rss_mib, samples). Ctrl-C or SIGTERM is passed on to the
run (which keeps its finished work); the samples taken so far are still written.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil

MIB = 2**20


def tree_rss_bytes(root: psutil.Process) -> int:
    """Resident bytes of ``root`` and all its descendants (processes that vanish meanwhile count 0)."""
    total = 0
    for process in [root, *root.children(recursive=True)]:
        try:
            total += process.memory_info().rss
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return total


def sample_until_exit(child: subprocess.Popen, interval_s: float) -> list[tuple[float, int]]:
    """(unix seconds, tree resident bytes) every ``interval_s`` until ``child`` exits."""
    root = psutil.Process(child.pid)
    samples = []
    while child.poll() is None:
        try:
            samples.append((time.time(), tree_rss_bytes(root)))
        except psutil.NoSuchProcess:
            break
        time.sleep(interval_s)
    return samples


def stage_rows(costs: pd.DataFrame, samples: list[tuple[float, int]]) -> list[dict]:
    """One row per stage of ``costs`` (needs its started/finished columns) with the peak of its samples."""
    rows = []
    for stage in costs.itertuples(index=False):
        inside = [rss for t, rss in samples if stage.started_unix_s <= t <= stage.finished_unix_s]
        rows.append({"case": stage.case, "stage": stage.stage, "wall_s": round(float(stage.wall_s), 1),
                     "peak_rss_mib": round(max(inside) / MIB) if inside else None, "samples": len(inside)})
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--interval", type=float, default=1.0, help="seconds between memory samples")
    parser.add_argument("--timeline", type=Path, help="also write every sample here (CSV: unix_s, rss_mib)")
    parser.add_argument("run_args", nargs=argparse.REMAINDER, help="-- then the arguments of `codesign run`")
    args = parser.parse_args()
    run_args = args.run_args[1:] if args.run_args[:1] == ["--"] else args.run_args
    if "--out" not in run_args:
        parser.error("the run's arguments need --out DIR (its costs.parquet gives the stages)")
    out = Path(run_args[run_args.index("--out") + 1])
    command = [str(Path(sys.executable).with_name("codesign")), "run", *run_args]

    started = time.time()
    child = subprocess.Popen(command, start_new_session=True)

    def pass_on(signum, _frame):
        os.killpg(child.pid, signum)

    signal.signal(signal.SIGINT, pass_on)
    signal.signal(signal.SIGTERM, pass_on)
    samples = sample_until_exit(child, args.interval)
    returncode = child.wait()
    if args.timeline:
        with args.timeline.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["unix_s", "rss_mib"])
            writer.writerows((round(t, 2), round(rss / MIB, 1)) for t, rss in samples)

    costs_path = out / "costs.parquet"
    stages = stage_rows(pd.read_parquet(costs_path), samples) if returncode == 0 and costs_path.exists() else []
    print(json.dumps({"command": command, "returncode": returncode, "wall_s": round(time.time() - started, 1),
                      "peak_rss_mib": round(max((rss for _, rss in samples), default=0) / MIB),
                      "stages": stages}, indent=2))
    return returncode


if __name__ == "__main__":
    sys.exit(main())
