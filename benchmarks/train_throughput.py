"""Training throughput of talent-infused PPO at 50 tasks / 5 UAVs with the full policy; one JSON line.

Measures decisions/s of the rollout phase and of the update phase separately and overall, and the
single-decision inference latency at 150 tasks / 15 UAVs (cached encoding, as in a rollout). Goals
(issue 4): overall >= 560 decisions/s; latency <= 1 ms.

    python benchmarks/train_throughput.py [--n-envs 16 --n-steps 128 --batch-size 512 --epochs 10 --updates 2]
                                          [--device auto|cpu|cuda]

``--device`` (default cpu, the figures in docs/training.md) is where the network runs; on a GPU, pass
large batches (e.g. ``--n-envs 256 --batch-size 4096``). The JSON names the device (the card's name on CUDA).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger

from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.policy.buffer import InstanceRolloutBuffer
from codesign_core.policy.device import DEVICES, resolve_device
from codesign_core.policy.sb3_policy import TalentInfusedPolicy
from codesign_core.talents.boundary import TalentBoundary

BOUNDARY = TalentBoundary(
    range_min_km=6.7, range_max_km=12.2, speed_quantiles=(0.05, 0.95), speed_degree=1,
    speed_lower_coef=(40.0, -1.2), speed_upper_coef=(50.0, -1.8),
    capacity_coef=(13.0, -0.9, 0.0, 0.0, 0.0, 0.0), capacity_r2=1.0, capacity_min=2, capacity_max=7,
)


class PhaseTimer(BaseCallback):
    """Wall time of rollouts (between rollout start and end) vs everything else (the updates)."""

    def __init__(self):
        super().__init__()
        self.rollout_s, self._start = 0.0, 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.rollout_s += time.perf_counter() - self._start

    def _on_step(self) -> bool:
        return True


def latency_ms(n_tasks=150, n_uavs=15, repeats=200, device: str = "cpu") -> float:
    env = TalentVecEnv(EnvSpec(InstanceSpec(n_tasks, n_uavs)), 1, boundary=BOUNDARY, seed=0)
    model = PPO(TalentInfusedPolicy, env, n_steps=8, batch_size=8, verbose=0,
                rollout_buffer_class=InstanceRolloutBuffer, device=device)
    obs = env.reset()
    obs, *_ = env.step(np.array([[0.0, 0.5, 0.5]]))  # past the design step
    tensors = {k: torch.as_tensor(v, device=device) for k, v in obs.items()}
    with torch.no_grad():
        model.policy(tensors)  # fills the encoding cache, as the episode's first decision does
        start = time.perf_counter()
        for _ in range(repeats):
            model.policy(tensors)
    return (time.perf_counter() - start) / repeats * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--n-steps", type=int, default=128)
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--updates", type=int, default=2)
    parser.add_argument("--rollout", choices=["inprocess", "ray"], default="inprocess",
                        help="where the episodes live: this process, or Ray actors (orchestration.ray_rollouts)")
    parser.add_argument("--workers", type=int, default=2, help="Ray rollout actors (with --rollout ray)")
    parser.add_argument("--device", choices=DEVICES, default="cpu", help="where the network runs")
    args = parser.parse_args()
    try:
        device = resolve_device(args.device)
    except ValueError as exc:
        parser.exit(2, f"error: --device {args.device}: {exc}\n")
    torch.set_num_threads(1)
    spec = EnvSpec(InstanceSpec(50, 5))
    if args.rollout == "ray":
        from orchestration.ray_rollouts import RayTalentVecEnv

        env = RayTalentVecEnv(spec, args.n_envs, args.workers, boundary=BOUNDARY, seed=0)
    else:
        env = TalentVecEnv(spec, args.n_envs, boundary=BOUNDARY, seed=0)
    model = PPO(TalentInfusedPolicy, env, n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.epochs,
                gamma=1.0, learning_rate=5e-5, verbose=0, seed=0, rollout_buffer_class=InstanceRolloutBuffer,
                device=device)
    model.set_logger(Logger(None, []))  # silent, and no SB3 log folder in /tmp
    timer = PhaseTimer()
    decisions = args.n_envs * args.n_steps * args.updates
    start = time.perf_counter()
    model.learn(decisions, callback=timer)
    total = time.perf_counter() - start
    update_s = total - timer.rollout_s
    print(json.dumps({
        "benchmark": "train_throughput", "device": device,
        "device_name": torch.cuda.get_device_name() if device == "cuda" else "cpu",
        "rollout": args.rollout, "n_tasks": 50, "n_uavs": 5, "n_envs": args.n_envs,
        "n_steps": args.n_steps, "batch_size": args.batch_size, "epochs": args.epochs, "decisions": decisions,
        "rollout_decisions_per_s": round(decisions / timer.rollout_s, 1),
        "update_decisions_per_s": round(decisions / update_s, 1),
        "overall_decisions_per_s": round(decisions / total, 1),
        "latency_ms_150x15": round(latency_ms(device=device), 3),
    }))


if __name__ == "__main__":
    main()
