"""Cost of one self-improvement round (codesign_core/learning/self_improvement.py); one JSON line.

A fresh fixed-talent policy (the full network, untrained: the cost does not depend on the weights beyond
the episodes' lengths) plays K rollouts of N instances at the training scale, keeps the best of each, replays
them and clones them, as a round after PPO does. Prints the round's record with the seconds of its two
phases (collect: the rollouts and the replay; clone: the cloning) and the decisions per second of each.

    python benchmarks/self_improvement_round.py [--instances 256 --rollouts 32 --epochs 4 --tasks 50 --uavs 5]
                                                [--network decision|peer-lead|peer-race]

The quick preset's rounds (256 x 32 at 50/5) took 22-25 s each, two trainings side by side
(docs/ablations.md).
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from codesign_core.config import TrainingConfig
from codesign_core.env.core import EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.learning.self_improvement import self_improvement_round
from codesign_core.learning.training import make_model

TALENTS = np.array([9.0, 32.0, 4.0])
#: --network: the network options each name sets (docs/training.md)
NETWORKS = {"decision": {}, "peer-lead": {"peer_arrival_feature": True},
            "peer-race": {"peer_arrival_feature": True, "peer_race_summary": True}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=256)
    parser.add_argument("--rollouts", type=int, default=32)
    parser.add_argument("--epochs", type=int, default=4)
    parser.add_argument("--tasks", type=int, default=50)
    parser.add_argument("--uavs", type=int, default=5)
    parser.add_argument("--network", choices=sorted(NETWORKS), default="decision",
                        help="the pointer's features: the decision features alone, with the peer lead (the quick "
                             "preset's team), or with the peer lead and the peer race summary")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    settings = TrainingConfig(n_tasks=args.tasks, n_uavs=args.uavs, network=NETWORKS[args.network],
                              execution={"device": "cpu"}, self_improvement={
                                  "instances": args.instances, "rollouts": args.rollouts, "epochs": args.epochs})
    model = make_model(settings, None, TALENTS, env_seed=0, seed=0)
    spec = EnvSpec(InstanceSpec(args.tasks, args.uavs))
    record = self_improvement_round(model.policy, spec, TALENTS, 0, settings, seed=0)
    clone_s = record["wall_s"] - record["collect_s"]
    episodes = args.instances * args.rollouts
    print(json.dumps({
        "benchmark": "self_improvement_round", "scale": f"{args.tasks}x{args.uavs}", "network": args.network,
        "instances": args.instances,
        "rollouts": args.rollouts, "epochs": args.epochs, "episodes_played": episodes,
        "kept_decisions": record["decisions"], "collect_s": round(record["collect_s"], 2),
        "clone_s": round(clone_s, 2), "wall_s": round(record["wall_s"], 2),
        "cloned_decisions_per_s": round(record["decisions"] * args.epochs / max(clone_s, 1e-9)),
        "greedy_completion": round(record["greedy_completion"], 3),
        "best_completion": round(record["best_completion"], 3),
    }))


if __name__ == "__main__":
    main()
