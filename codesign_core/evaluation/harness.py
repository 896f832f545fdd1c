"""Policy evaluation on fixed instances (docs/design.md §5, §8; paper section 4.C).

Every policy is scored on the same instances: the episode seeds of a scale are derived from the master
seed and the scale only (:func:`codesign_core.env.instance.episode_seeds`). Episodes run in chunks; a
chunk is one batched core advanced to the end, so a chunk is the unit of parallel work and of caching.

Rows of the evaluation table (:data:`EVALUATION_COLUMNS`): the policy, its kind (heuristic, planner, codesign
or fixed-talent: :mod:`codesign_core.evaluation.policies`) and its talents, the scale, the
episode seed and the instance's digest (:func:`codesign_core.env.instance.instance_digest`: the same
task count gives the same instances at every team size, so single- and multi-robot rows pair), successes,
completion rate, the instance's reachability bound (tasks a UAV could serve flying straight from the depot;
no policy can exceed it), decisions and, for the OR-Tools planner, planned tasks, plan deviations and
whether its search was stopped by the time cap rather than its solution limit (only then is a plan
machine-dependent). :func:`evaluate_chunk` also
returns ``wall_s``, the chunk's wall time shared equally by its episodes, and ``planner_search_s``, OR-Tools'
search time per instance (NaN for other policies) (lock-step episodes have no
separate times); it is written apart (:data:`TIMING_COLUMNS`), so that the results table of a
configuration and seed is the same bit for bit on every run and executor.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, generate_instances, instance_digest, rollout_symmetries
from codesign_core.evaluation.ortools_planner import PlannerConfig
from codesign_core.evaluation.policies import build_actor, resolve_policy
from codesign_core.evaluation.statistics import bootstrap_mean_ci, group_generator
from codesign_core.vocabulary import Scale

EVALUATION_COLUMNS: tuple[str, ...] = (
    "policy", "policy_kind", "range_km", "speed_kmh", "capacity", "n_tasks", "n_uavs", "episode_seed",
    "instance_digest", "n_success", "completion_rate", "reachability_bound", "decisions", "planned_tasks",
    "plan_deviations", "planner_time_capped",
)
#: the measured columns, kept apart from the results so that the results are reproducible bit for bit
TIMING_COLUMNS: tuple[str, ...] = ("policy", "n_tasks", "n_uavs", "episode_seed", "wall_s", "planner_search_s")


def policy_seed(master_seed: int, scale: Scale, chunk: int) -> int:
    """Seed of a stochastic policy (Feas-RND) in one chunk: fixed by the run, not by the executor."""
    state = np.random.SeedSequence([int(master_seed), scale.n_tasks, scale.n_uavs, int(chunk), 7]).generate_state(1)
    return int(state[0])


def evaluate_chunk(
    policy: str,
    scale: Scale,
    talents: np.ndarray,
    seeds: np.ndarray,
    *,
    seed: int = 0,
    allow_late_arrivals: bool = False,
    planner: PlannerConfig = PlannerConfig(),
    device: str = "cpu",
) -> pd.DataFrame:
    """Play one chunk of episodes (instance ``seeds``) with ``policy``; one row per episode.

    ``seeds``: a non-empty 1-d sequence of non-negative integers (instance seeds); ``seed``: a
    non-negative integer (the stochastic policy's). Floats, bools and strings raise ``ValueError``, as do
    talents outside :func:`codesign_core.limits.check_talents`' limits. ``device``: where a trained policy
    infers (``auto``, ``cpu``, ``cuda``; the results do not depend on it beyond floating-point rounding).
    A ``@best-of-K`` policy plays K rollouts of every instance and its row is the rollout with the most
    successes (its ``decisions`` too); ``wall_s`` covers all K. An ``@aug-S`` policy plays its greedy rollout
    on S images of every instance (symmetries of the square) and keeps the best the same way; its row's
    ``instance_digest`` is the instance's own.
    """
    seeds = _integer_seeds(seeds)
    if not _is_integer(seed) or int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    spec = resolve_policy(policy, fingerprint=False)  # the checkpoint is read once, here
    env_spec = EnvSpec(InstanceSpec(scale.n_tasks, scale.n_uavs), allow_late_arrivals=allow_late_arrivals)
    start = time.perf_counter()
    if spec.learned:
        torch_threads_one()
    # the planner plans every instance before the episodes start (the same instances the core generates)
    instances = generate_instances(seeds, env_spec.instance) if spec.kind == "planner" else []
    actor = build_actor(spec, env_spec, talents, instances, seed=seed, planner=planner, device=device)
    talents, act, plans = actor.talents, actor.act, actor.plans or []
    k = spec.rollouts  # best-of-K / aug-S: K (S) consecutive episodes per instance, the best one is kept
    core = BatchedMRTAFlood(env_spec, len(seeds) * k)
    # aug-S: episode b plays the instance's image under symmetry b % S (each image's episodes consecutive)
    images = rollout_symmetries(len(seeds), k, spec.symmetries)
    core.reset(np.repeat(seeds, k), talents, symmetries=images)
    planned = np.array([plan.planned_tasks for plan in plans], dtype=np.int64) if plans else \
        np.full(len(seeds), -1, dtype=np.int64)
    capped = np.array([plan.time_capped for plan in plans]) if plans else np.zeros(len(seeds), dtype=bool)
    # OR-Tools' search wall time per instance (a measurement); NaN for the other policies
    search_s = np.array([plan.search_s for plan in plans], dtype=float) if plans else np.full(len(seeds), np.nan)
    while not core.done.all():
        core.step(act(core))
    wall = time.perf_counter() - start
    # per instance, its rollout with the most successes (the first such: rollout 0, the greedy one, wins ties)
    kept = np.arange(len(seeds)) * k + core.n_success.reshape(len(seeds), k).argmax(axis=1)
    n_success = core.n_success[kept]
    return pd.DataFrame({
        "policy": spec.label,
        "policy_kind": spec.kind,
        "range_km": talents[0],
        "speed_kmh": talents[1],
        "capacity": np.int64(talents[2]),
        "n_tasks": np.int64(scale.n_tasks),
        "n_uavs": np.int64(scale.n_uavs),
        "episode_seed": seeds,
        "instance_digest": [instance_digest(core.instances[i]) for i in kept] if images is None else
                           [instance_digest(instance) for instance in generate_instances(seeds, env_spec.instance)],
        "n_success": n_success.astype(np.int64),
        "completion_rate": n_success / scale.n_tasks,
        "reachability_bound": core.reachability_bound()[kept].astype(np.int64),
        "decisions": core.decisions[kept],
        "wall_s": wall / len(seeds),
        "planned_tasks": planned,
        "plan_deviations": act.deviations.copy() if plans else np.zeros(len(seeds), dtype=np.int64),
        "planner_time_capped": capped,
        "planner_search_s": search_s,
    })[[*EVALUATION_COLUMNS, "wall_s", "planner_search_s"]]


def _is_integer(value) -> bool:
    """A Python or numpy integer, or a 0-d integer array; not a bool, float or string."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _integer_seeds(seeds) -> np.ndarray:
    """Episode seeds as int64, refusing floats (no silent truncation), bools, strings and negatives."""
    values = np.asarray(seeds)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"seeds must be a non-empty 1-d sequence of integers, got shape {values.shape}")
    if values.dtype == object:
        if not all(_is_integer(x) for x in values):
            raise ValueError("seeds must be integers, got " + repr(next(x for x in values if not _is_integer(x))))
        if any(not 0 <= int(x) < 2**63 for x in values):
            raise ValueError("seeds must be integers in [0, 2**63)")
        return values.astype(np.int64)
    if values.dtype == bool or not np.issubdtype(values.dtype, np.integer):
        raise ValueError(f"seeds must be integers, got {values.dtype} values such as {values[0]!r}")
    if (values < 0).any() or (values.dtype == np.uint64 and (values >= 2**63).any()):
        raise ValueError("seeds must be integers in [0, 2**63)")
    return values.astype(np.int64)


def torch_threads_one() -> None:
    import torch

    torch.set_num_threads(1)


def chunk_seeds(seeds: np.ndarray, chunk_size: int) -> list[np.ndarray]:
    """Split episode seeds into chunks of ``chunk_size`` (the last one may be shorter)."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    return [seeds[i : i + chunk_size] for i in range(0, len(seeds), chunk_size)]


def summarize(evaluation: pd.DataFrame, resamples: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Mean and median completion per (policy, scale) with a 95 % bootstrap interval of the mean
    (percentile interval over episodes, :func:`codesign_core.evaluation.statistics.bootstrap_mean_ci`; each
    group draws from its own generator, :func:`~codesign_core.evaluation.statistics.group_generator`, so
    adding a policy to a table moves no other policy's interval)."""
    rows = []
    for (policy, n_tasks, n_uavs), group in evaluation.groupby(["policy", "n_tasks", "n_uavs"], sort=True):
        rates = group["completion_rate"].to_numpy()
        low, high = bootstrap_mean_ci(rates, resamples, 0.95, group_generator(seed, policy, n_tasks, n_uavs))
        bound = (group["reachability_bound"] / group["n_tasks"]).mean()
        rows.append({
            "policy": policy, "n_tasks": n_tasks, "n_uavs": n_uavs, "episodes": rates.size,
            "mean": rates.mean(), "ci_low": low, "ci_high": high,
            "median": np.median(rates), "reachability_bound": bound,
        })
    return pd.DataFrame(rows)


def paired_difference(evaluation: pd.DataFrame, policy: str, reference: str, resamples: int = 2000,
                      seed: int = 0) -> pd.DataFrame:
    """Per scale: mean completion of ``policy`` minus ``reference`` on the same instances (paired by
    ``episode_seed``, and by ``training_seed`` where the table has one: each training seed's policy
    against the reference of the same seed), with a 95 % bootstrap interval of the mean over the pairs
    (:func:`codesign_core.evaluation.statistics.bootstrap_mean_ci`, a generator per scale and pair of
    policies), and the pairs won / tied / lost."""
    rows = []
    index = ["training_seed", "episode_seed"] if "training_seed" in evaluation else "episode_seed"
    for (n_tasks, n_uavs), group in evaluation.groupby(["n_tasks", "n_uavs"], sort=True):
        pair = group.pivot_table(index=index, columns="policy", values="completion_rate")
        if policy not in pair or reference not in pair:
            continue
        delta = (pair[policy] - pair[reference]).dropna().to_numpy()
        if delta.size == 0:
            continue
        low, high = bootstrap_mean_ci(delta, resamples, 0.95, group_generator(seed, n_tasks, n_uavs, policy, reference))
        rows.append({"n_tasks": n_tasks, "n_uavs": n_uavs, "policy": policy, "reference": reference,
                     "episodes": delta.size, "mean_difference": delta.mean(), "ci_low": low, "ci_high": high,
                     "wins": int((delta > 0).sum()), "ties": int((delta == 0).sum()), "losses": int((delta < 0).sum())})
    return pd.DataFrame(rows)
