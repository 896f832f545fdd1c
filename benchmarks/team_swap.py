"""Talents or policy, measured with the learned policies themselves: every trained policy flies every
trained team (its own and the others' talents) greedily on the same unseen instances.

The report's "Talents or policy" table splits the co-design's lead over a baseline with nearest-feasible
as the common pilot; this script swaps the teams between the learned policies instead. A row per
(policy, team, scale): the mean completion over the instances. Prints one JSON line per row.

    python benchmarks/team_swap.py runs/quick/mrta/seed-1/codesign \
        runs/quick/mrta/seed-1/baseline-more-capacity-more-speed [--episodes 200 --scales 50x5,100x10]
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from codesign_core.env import EnvSpec, InstanceSpec
from codesign_core.env.instance import episode_seeds
from codesign_core.learning.self_improvement import best_rollouts
from codesign_core.learning.trained_policy import TrainedPolicy
from codesign_core.vocabulary import parse_scales


def team_swap(folders: list[str], scales: str, episodes: int, seed: int = 0) -> list[dict]:
    """Each policy of ``folders`` flying each one's learned (or pinned) talents, greedy, on the first
    ``episodes`` evaluation instances of each scale (``episode_seeds(seed, ...)``, as the evaluation)."""
    import torch

    torch.set_num_threads(1)
    policies = {folder: TrainedPolicy(folder) for folder in folders}
    rows = []
    for scale in parse_scales(scales):
        spec = EnvSpec(InstanceSpec(scale.n_tasks, scale.n_uavs))
        seeds = episode_seeds(seed, scale.n_tasks, episodes, "dev")
        for folder, policy in policies.items():
            for team, flown in policies.items():
                played = best_rollouts(policy.net, spec, np.asarray(flown.talents), seeds, rollouts=1, seed=0)
                rows.append({"policy": folder, "team": team, "talents": [float(t) for t in flown.talents],
                             "n_tasks": scale.n_tasks, "n_uavs": scale.n_uavs, "episodes": int(seeds.size),
                             "completion": float(played.n_success.mean() / scale.n_tasks)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", help="training folders (a run's seed-<s>/codesign, baseline-*)")
    parser.add_argument("--scales", default="50x5,100x10", help="TASKSxUAVS, comma-separated")
    parser.add_argument("--episodes", type=int, default=200, help="instances per scale")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed (its evaluation instances)")
    args = parser.parse_args()
    for row in team_swap(args.folders, args.scales, args.episodes, args.seed):
        print(json.dumps(row))


if __name__ == "__main__":
    main()
