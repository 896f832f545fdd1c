"""Decision latency and peak memory of an evaluation chunk per scale; prints one JSON line.

For each scale (``TASKSxUAVS``) and policy, one fresh subprocess plays one batch of ``--episodes``
episodes in lock-step on the batched core, as :func:`codesign_core.evaluation.harness.evaluate_chunk`
plays a chunk:

* ``nearest``: nearest-feasible (:mod:`codesign_core.evaluation.heuristics`);
* ``learned``: a freshly initialized policy network (``PolicyConfig()``: width 128, P = K = 3, two encoder
  layers, decision features; the network of the quick preset), played deterministically the way
  :class:`codesign_core.learning.trained_policy.TrainedPolicy` plays a checkpoint: the chunk's instances
  are encoded once (``encode_s``), then each step decodes one decision for every running episode in one
  batched call (arg-max). Latency does not depend on the weights, so no training is needed.

Per scale and policy: ``ms_per_decision`` (wall time of the steps / decisions made, median over
``--repeats``), ``step_ms`` (median wall time of one batched step, in which every running episode
decides once: what one decision waits), ``decisions`` (per episode, mean), ``encode_s`` (learned only),
``peak_mib`` (growth of the subprocess's peak resident memory, ``ru_maxrss``, while it plays its first
batch, after a warm-up at 10x2 that loads and compiles everything; MiB) and ``peak_mib_per_episode``.
The team flies mid-front talents (9.4 km, 33 km/h, 3 packages). One torch thread, as an evaluation.

    python benchmarks/scale_latency.py [--scales 50x5,150x15,500x50,1000x100] [--episodes 4] [--repeats 1]
                                       [--policies nearest,learned]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

TALENTS = (9.4, 33.0, 3.0)
POLICIES = ("nearest", "learned")
DEFAULT_SCALES = "50x5,150x15,500x50,1000x100"


def _nearest(core):
    from codesign_core.evaluation.heuristics import make_heuristic

    return make_heuristic("nearest"), None


def _learned(core):
    """A fresh network playing the core's batch: (act, encode seconds)."""
    import torch

    from codesign_core.env.observation import Observer
    from codesign_core.policy.network import ActorCritic, PolicyConfig

    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = ActorCritic(PolicyConfig()).eval()
    observer = Observer(core, include_adjacency=False)

    def tensors(obs):
        return {key: torch.as_tensor(value).float() for key, value in obs.items()}

    start = time.perf_counter()
    observer.refresh_static(np.arange(core.batch_size))
    with torch.no_grad():
        encoding = net.encode(tensors(observer.observe()))
    encode_s = time.perf_counter() - start

    def act(env):
        obs = tensors(observer.observe())
        obs["first_decision"] = torch.zeros_like(obs["first_decision"])  # task decisions (no design step)
        with torch.no_grad():
            logits = net.task_logits(encoding, obs)
        return logits.argmax(dim=-1).numpy()

    return act, encode_s


def play(policy: str, n_tasks: int, n_uavs: int, episodes: int) -> dict:
    """One batch of ``episodes`` episodes at ``n_tasks`` x ``n_uavs`` played by ``policy`` to the end."""
    from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
    from codesign_core.env.instance import InstanceSpec, episode_seeds

    core = BatchedMRTAFlood(EnvSpec(InstanceSpec(n_tasks, n_uavs)), episodes)
    core.reset(episode_seeds(0, n_tasks, episodes, "dev"), np.array(TALENTS))
    act, encode_s = (_learned if policy == "learned" else _nearest)(core)
    steps, decisions = [], 0
    start = time.perf_counter()
    while not core.done.all():
        tick = time.perf_counter()
        decisions += int((~core.done).sum())
        core.step(act(core))
        steps.append(time.perf_counter() - tick)
    wall = time.perf_counter() - start
    return {"wall_s": wall, "decisions": decisions, "step_ms": 1000 * statistics.median(steps), "encode_s": encode_s}


def measure(policy: str, n_tasks: int, n_uavs: int, episodes: int, repeats: int) -> dict:
    """In this (fresh) process: warm up at 10x2, then play; latency medians and the peak memory growth."""
    play(policy, 10, 2, 2)
    before_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    runs = [play(policy, n_tasks, n_uavs, episodes)]
    peak_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before_kib) / 1024  # the first batch's
    runs += [play(policy, n_tasks, n_uavs, episodes) for _ in range(repeats - 1)]
    result = {
        "ms_per_decision": round(statistics.median(1000 * r["wall_s"] / r["decisions"] for r in runs), 4),
        "step_ms": round(statistics.median(r["step_ms"] for r in runs), 3),
        "decisions": round(statistics.mean(r["decisions"] for r in runs) / episodes, 1),
        "peak_mib": round(peak_mib, 1),
        "peak_mib_per_episode": round(peak_mib / episodes, 2),
    }
    if policy == "learned":
        result["encode_s"] = round(statistics.median(r["encode_s"] for r in runs), 3)
    return result


def _scales(text: str) -> list[tuple[int, int]]:
    from codesign_core.vocabulary import parse_scales

    return [(s.n_tasks, s.n_uavs) for s in parse_scales(text)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default=DEFAULT_SCALES, help=f"TASKSxUAVS list (default {DEFAULT_SCALES})")
    parser.add_argument("--episodes", type=int, default=4, help="episodes per batch (a chunk; evaluations use 25)")
    parser.add_argument("--repeats", type=int, default=1, help="batches per scale and policy (medians)")
    parser.add_argument("--policies", default=",".join(POLICIES), help="comma-separated, of: nearest, learned")
    parser.add_argument("--worker", nargs=2, metavar=("POLICY", "SCALE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.episodes < 1 or args.repeats < 1:
        parser.error("--episodes and --repeats must be >= 1")
    try:
        scales = _scales(args.scales)
    except ValueError as exc:
        parser.error(str(exc))
    policies = [p.strip() for p in args.policies.split(",")]
    if not policies or not set(policies) <= set(POLICIES):
        parser.error(f"--policies: choose from {', '.join(POLICIES)}")
    if args.worker:  # one measurement, in this fresh process
        policy, (n_tasks, n_uavs) = args.worker[0], _scales(args.worker[1])[0]
        print(json.dumps(measure(policy, n_tasks, n_uavs, args.episodes, args.repeats)))
        return
    results: dict[str, dict] = {}
    for n_tasks, n_uavs in scales:
        label = f"{n_tasks}x{n_uavs}"
        for policy in policies:
            out = subprocess.run([sys.executable, __file__, "--worker", policy, label, "--episodes",
                                  str(args.episodes), "--repeats", str(args.repeats)],
                                 capture_output=True, text=True, check=True)
            results.setdefault(label, {})[policy] = json.loads(out.stdout.strip().splitlines()[-1])
    print(json.dumps({"benchmark": "scale_latency", "episodes": args.episodes, "repeats": args.repeats,
                      "talents": list(TALENTS), "scales": results}))


if __name__ == "__main__":
    main()
