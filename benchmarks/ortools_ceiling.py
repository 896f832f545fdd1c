"""OR-Tools as the ceiling (docs/calibration.md): nearest-feasible vs the OR-Tools planner on the SAME
unseen instances, per scale and talent vector, with the paired difference and the search time.

Both policies are scored by the environment: nearest-feasible is played by the evaluation harness
(:func:`~codesign_core.evaluation.harness.evaluate_chunk`); the OR-Tools plans are replayed through
:class:`~codesign_core.evaluation.ortools_planner.PlanPolicy` exactly as the harness does. Prints one JSON line per
(talents, scale) and, with ``--out``, writes them to a JSON file.

    python benchmarks/ortools_ceiling.py [--episodes 25 --scales 50x5,100x10,150x15 --talents 10,23,4 ...
        --solution-limit N --workers 2 --out runs/ortools_ceiling.json]
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, episode_seeds
from codesign_core.evaluation.harness import evaluate_chunk
from codesign_core.evaluation.ortools_planner import PlannerConfig, PlanPolicy, plan_instance
from codesign_core.vocabulary import Scale, parse_scales

#: the issue's talents, the quick run's co-design and baselines, and docs/calibration.md's three points
TALENTS = {
    "issue (10, 23, 4)": (10.0, 23.0, 4),
    "quick co-design": (8.98, 32.0, 4),
    "quick more-capacity": (8.54, 32.3, 5),
    "quick less-capacity": (9.50, 33.0, 3),
    "calibration low-range": (7.24, 37.5, 5),
    "calibration mid": (9.45, 32.9, 3),
    "calibration high-range": (11.65, 28.0, 2),
}


def unseen_seeds(master_seed: int, scale: Scale, episodes: int) -> np.ndarray:
    """The evaluation harness's instance seeds of a scale (unseen in training)."""
    return episode_seeds(master_seed, scale.n_tasks, episodes, "dev")


def _play(job):
    label, talents, scale, seeds, config = job
    talents = np.asarray(talents, float)
    nearest = evaluate_chunk("nearest", scale, talents, seeds)["n_success"].to_numpy()
    spec = EnvSpec(InstanceSpec(scale.n_tasks, scale.n_uavs))
    core = BatchedMRTAFlood(spec, len(seeds))
    core.reset(seeds, talents)
    plans = [plan_instance(core.instances[i], spec, talents, config) for i in range(len(seeds))]
    act = PlanPolicy([plan.routes for plan in plans])
    while not core.done.all():
        core.step(act(core))
    return label, scale, nearest, core.n_success.copy(), core.reachability_bound(), plans


def paired_interval(diff: np.ndarray, resamples: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """95 % bootstrap interval of the mean of paired differences."""
    rng = np.random.default_rng(seed)
    means = diff[rng.integers(0, len(diff), (resamples, len(diff)))].mean(axis=1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=25)
    parser.add_argument("--master-seed", type=int, default=0)
    parser.add_argument("--scales", default="50x5,100x10,150x15")
    parser.add_argument("--talents", nargs="*", default=None,
                        help="RANGE,SPEED,CAPACITY ...; default: the built-in set")
    parser.add_argument("--solution-limit", type=int, default=PlannerConfig.solution_limit)
    parser.add_argument("--time-limit", type=float, default=PlannerConfig.time_limit_s)
    parser.add_argument("--chunk", type=int, default=5, help="episodes per parallel job")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    talents = TALENTS if args.talents is None else {
        t: tuple(float(x) for x in t.split(",")) for t in args.talents}
    config = PlannerConfig(solution_limit=args.solution_limit, time_limit_s=args.time_limit)
    scales = parse_scales(args.scales)
    jobs = []
    for label, t in talents.items():
        for scale in scales:
            seeds = unseen_seeds(args.master_seed, scale, args.episodes)
            for chunk in np.array_split(seeds, max(1, args.episodes // args.chunk)):
                jobs.append((label, t, scale, chunk, config))
    parts: dict = {}
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for label, scale, nearest, ortools, bound, plans in pool.map(_play, jobs):
            part = parts.setdefault((label, scale), {"nearest": [], "ortools": [], "bound": [], "plans": []})
            part["nearest"].append(nearest)
            part["ortools"].append(ortools)
            part["bound"].append(bound)
            part["plans"] += plans
    rows = []
    for (label, scale), part in parts.items():
        n = scale.n_tasks
        nearest, ortools = np.concatenate(part["nearest"]) / n, np.concatenate(part["ortools"]) / n
        bound = np.concatenate(part["bound"]) / n
        plans = part["plans"]
        diff = ortools - nearest
        search = np.array([plan.search_s for plan in plans])
        t = talents[label]
        row = {"talents": label, "range_km": t[0], "speed_kmh": t[1], "capacity": int(t[2]), "scale": scale.label,
               "episodes": len(diff), "nearest": round(float(nearest.mean()), 4),
               "ortools": round(float(ortools.mean()), 4),
               "diff": round(float(diff.mean()), 4), "diff_ci": [round(x, 4) for x in paired_interval(diff)],
               "wins": int((diff > 0).sum()), "ties": int((diff == 0).sum()), "losses": int((diff < 0).sum()),
               "bound": round(float(bound.mean()), 4),
               "search_s_median": round(float(np.median(search)), 3), "search_s_max": round(float(search.max()), 3),
               "solutions_median": float(np.median([p.solutions for p in plans])),
               "bound_reached": int(sum(p.bound_reached for p in plans)),
               "time_capped": int(sum(p.time_capped for p in plans)),
               "seed_dropped": int(sum(p.seed_dropped for p in plans)),
               "fallback_to_nearest": int(sum(p.source == "nearest" for p in plans)),
               "solution_limit": config.solution_limit}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
