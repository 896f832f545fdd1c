"""Benchmark of the MRTA-Flood environment; prints one JSON line.

* ``batched_decisions_per_s``: batched core, B = 256 episodes, 50 tasks / 5 UAVs, Feas-RND, one core
  (goal >= 100,000);
* ``gym_decisions_per_s``: one ``gymnasium.make("MRTAFlood-v0")`` env with its default wrappers,
  random allowed actions (goal >= 8,000; the authors' environment runs about 800/s), and the same for
  the unwrapped env;
* ``heuristics_eval_s``: 3 heuristics x 3 scales (50/5, 100/10, 150/15) x 250 episodes, in-process
  (goal <= 60 s).

Medians over ``--repeats`` runs.  python benchmarks/env_throughput.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np

import codesign_core  # noqa: F401
from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, episode_seeds
from codesign_core.evaluation.harness import evaluate_chunk
from codesign_core.evaluation.heuristics import FeasibleRandom
from codesign_core.vocabulary import Scale

TALENTS = (9.4, 33.0, 3)


def batched(decisions: int = 300_000, batch: int = 256) -> float:
    core = BatchedMRTAFlood(EnvSpec(InstanceSpec(50, 5)), batch)
    policy, next_seed = FeasibleRandom(0), batch
    core.reset(np.arange(batch), TALENTS)
    done, start = 0, time.perf_counter()
    while done < decisions:
        running = int((~core.done).sum())
        _, _terminated, _ = core.step(policy(core))
        done += running
        finished = np.flatnonzero(core.done)
        if finished.size:  # keep the batch full, as a training rollout does
            core.reset(np.arange(next_seed, next_seed + finished.size), TALENTS, finished)
            next_seed += finished.size
    return done / (time.perf_counter() - start)


def single(env, decisions: int = 20_000) -> float:
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    start = time.perf_counter()
    for i in range(decisions):
        allowed = np.flatnonzero(obs["mask"])
        obs, _, terminated, _, _ = env.step(allowed[int(rng.integers(allowed.size))])
        if terminated:
            obs, _ = env.reset(seed=i)
    return decisions / (time.perf_counter() - start)


def heuristics_eval(episodes: int = 250) -> float:
    start = time.perf_counter()
    for scale in (Scale(50, 5), Scale(100, 10), Scale(150, 15)):
        seeds = episode_seeds(0, scale.n_tasks, episodes, "dev")
        for policy in ("feas-rnd", "edf", "nearest"):
            evaluate_chunk(policy, scale, np.array(TALENTS, float), seeds)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="tiny sizes: checks that the script runs")
    args = parser.parse_args()
    if args.quick:
        sizes = {"decisions": 2000}
    else:
        sizes = {}
    make = lambda: gym.make("MRTAFlood-v0", n_tasks=50, n_uavs=5, talents=TALENTS)
    result = {
        "benchmark": "env_throughput",
        "batched_decisions_per_s": round(statistics.median(batched(**sizes) for _ in range(args.repeats))),
        "gym_decisions_per_s": round(statistics.median(single(make(), **sizes) for _ in range(args.repeats))),
        "gym_unwrapped_decisions_per_s": round(
            statistics.median(single(make().unwrapped, **sizes) for _ in range(args.repeats))),
        "heuristics_eval_s": round(statistics.median(
            heuristics_eval(10 if args.quick else 250) for _ in range(args.repeats)), 2),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
