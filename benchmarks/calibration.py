"""Calibration of the baselines (issue 3, docs/calibration.md): completion rates of the heuristics and
the OR-Tools planner at three scales, for low / mid / high-range talents decoded from the MRTA boundary.

Writes ``--out``/calibration.parquet and prints one JSON line per (talents, scale, policy). The paired
comparison of OR-Tools with nearest-feasible (search times included) is ``benchmarks/ortools_ceiling.py``.

    python benchmarks/calibration.py --boundary runs/quick/mrta/boundary.json --out runs/calibration \
        [--episodes 250 --ortools-episodes 20 --ortools-solution-limit 300]
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pandas as pd

from codesign_core.env.instance import episode_seeds
from codesign_core.evaluation.harness import evaluate_chunk, summarize
from codesign_core.evaluation.ortools_planner import PlannerConfig
from codesign_core.io import write_table
from codesign_core.talents.boundary import TalentBoundary
from codesign_core.vocabulary import Scale, talent_array

POINTS = {"low-range": (0.1, 0.5), "mid": (0.5, 0.5), "high-range": (0.9, 0.5)}
SCALES = (Scale(50, 5), Scale(100, 10), Scale(150, 15))


def _job(args):
    label, talents, policy, scale, seeds, planner = args
    table = evaluate_chunk(policy, scale, talents, seeds, planner=planner)
    table["talent_point"] = label
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boundary", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=250)
    parser.add_argument("--ortools-episodes", type=int, default=20)
    parser.add_argument("--ortools-solution-limit", type=int, default=PlannerConfig.solution_limit)
    parser.add_argument("--ortools-time-limit", type=float, default=PlannerConfig.time_limit_s)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    args = parser.parse_args()
    boundary = TalentBoundary.load(args.boundary)
    planner = PlannerConfig(solution_limit=args.ortools_solution_limit, time_limit_s=args.ortools_time_limit)
    jobs = []
    for label, y in POINTS.items():
        talents = talent_array(boundary.decode(np.array([y])))[0]
        for scale in SCALES:
            seeds = episode_seeds(0, scale.n_tasks, args.episodes, "dev")
            for policy in ("feas-rnd", "edf", "nearest"):
                jobs.append((label, talents, policy, scale, seeds, planner))
            for chunk in np.array_split(seeds[: args.ortools_episodes], max(1, args.ortools_episodes // 5)):
                jobs.append((label, talents, "ortools", scale, chunk, planner))
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        table = pd.concat(list(pool.map(_job, jobs)), ignore_index=True)
    write_table(table, args.out / "calibration.parquet", table="calibration")
    for label in POINTS:
        part = table[table["talent_point"] == label]
        talents = part[["range_km", "speed_kmh", "capacity"]].iloc[0].tolist()
        for _, row in summarize(part).iterrows():
            print(json.dumps({"talent_point": label, "range_km": round(talents[0], 2),
                              "speed_kmh": round(talents[1], 1), "capacity": int(talents[2]),
                              "scale": f"{row.n_tasks}x{row.n_uavs}", "policy": row.policy,
                              "episodes": int(row.episodes), "mean": round(row["mean"], 3),
                              "ci": [round(row.ci_low, 3), round(row.ci_high, 3)], "median": round(row["median"], 3),
                              "reachability_bound": round(row.reachability_bound, 3)}))


if __name__ == "__main__":
    main()
