"""Benchmark of the talent-Pareto stage: wall seconds of N x NSGA-II + merge + boundary fit.

Prints one JSON line. ``core_*`` figures time the pure functions (no Prefect): sequentially in this
process and on a process pool; ``--flows`` adds the whole Prefect flow per executor (including the
temporary server's start-up). Goal (issue 2): <= 10 s for 6 x 120 x 40 on 2 cores.

    python benchmarks/pareto_stage.py [--runs 6 --pop-size 120 --generations 40 --repeats 3 --flows]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from codesign_core.config import resolve_config
from codesign_core.talents.boundary import fit_boundary
from codesign_core.talents.pareto import derive_run_seeds, merge_fronts, run_nsga2


def _one_run(args):
    bounds, pop_size, generations, seed, run = args
    return run_nsga2(bounds, pop_size=pop_size, generations=generations, seed=seed, run=run)


def stage(runs: int, pop_size: int, generations: int, pool: ProcessPoolExecutor | None) -> tuple[float, dict]:
    cfg = resolve_config("paper")
    bounds = cfg.case_bounds("mrta")
    jobs = [(bounds, pop_size, generations, s, i) for i, s in enumerate(derive_run_seeds(cfg.case_seed("mrta"), runs))]
    start = time.perf_counter()
    populations = list(pool.map(_one_run, jobs)) if pool else [_one_run(job) for job in jobs]
    front = merge_fronts(populations)
    boundary = fit_boundary(front)
    wall = time.perf_counter() - start
    return wall, {"pareto_points": len(front), "capacity_r2": round(boundary.capacity_r2, 4),
                  "beyond_front_fraction": boundary.beyond_front_fraction}


def flow_wall(executor: str, runs: int, pop_size: int, generations: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "PREFECT_HOME": str(Path(tmp) / "home"), "PREFECT_SERVER_ANALYTICS_ENABLED": "false"}
        cmd = [str(Path(sys.executable).with_name("codesign")), "pareto", "--out", str(Path(tmp) / "out"),
               "--runs", str(runs), "--pop-size", str(pop_size), "--generations", str(generations),
               "--executor", executor]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, env=env, capture_output=True)
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6)
    parser.add_argument("--pop-size", type=int, default=120)
    parser.add_argument("--generations", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--flows", action="store_true", help="also time the Prefect flow per executor")
    args = parser.parse_args()
    budget = (args.runs, args.pop_size, args.generations)

    sequential = [stage(*budget, None) for _ in range(args.repeats)]
    with ProcessPoolExecutor(max_workers=os.cpu_count()) as pool:
        list(pool.map(_one_run, [(resolve_config("paper").case_bounds("mrta"), 8, 1, 0, 0)] * 2))  # warm-up
        pooled = [stage(*budget, pool) for _ in range(args.repeats)]
    result = {
        "benchmark": "pareto_stage",
        "runs": args.runs, "pop_size": args.pop_size, "generations": args.generations,
        "cpus": os.cpu_count(),
        "core_sequential_wall_s": round(statistics.median(w for w, _ in sequential), 3),
        "core_process_pool_wall_s": round(statistics.median(w for w, _ in pooled), 3),
        **sequential[0][1],
    }
    if args.flows:
        for executor in ("threads", "processes", "ray"):
            result[f"flow_{executor}_wall_s"] = round(flow_wall(executor, *budget), 2)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
