"""Policy evaluation on fixed instances (DESIGN sections 5, 8; paper section 4.C).

Every policy is scored on the same instances: the episode seeds of a scale are derived from the master
seed and the scale only (:func:`codesign_core.env.instance.episode_seeds`). Episodes run in chunks; a
chunk is one batched core advanced to the end, so a chunk is the unit of parallel work and of caching.

Rows of the evaluation table (:data:`EVALUATION_COLUMNS`): the policy and its talents, the scale, the
episode seed, successes, completion rate, the instance's reachability bound (tasks a UAV could serve
flying straight from the depot; no policy can exceed it), decisions and, for the OR-Tools planner, planned tasks, plan deviations and whether its search was stopped by the time cap
rather than its solution limit (only then is a plan machine-dependent). :func:`evaluate_chunk` also
returns ``wall_s``, the chunk's wall time shared equally by its episodes (lock-step episodes have no
separate times); it is written apart (:data:`TIMING_COLUMNS`), so that the results table of a
configuration and seed is the same bit for bit on every run and executor.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec, validate_talents
from codesign_core.env.instance import InstanceSpec
from codesign_core.heuristics import HEURISTICS, make_heuristic
from codesign_core.ortools_planner import PlannerConfig, PlanPolicy, plan_instance

ORTOOLS = "ortools"
POLICIES: tuple[str, ...] = (*HEURISTICS, ORTOOLS)
EVALUATION_COLUMNS: tuple[str, ...] = (
    "policy", "range_km", "speed_kmh", "capacity", "n_tasks", "n_uavs", "episode_seed", "n_success",
    "completion_rate", "reachability_bound", "decisions", "planned_tasks", "plan_deviations",
    "planner_time_capped",
)
#: the measured columns, kept apart from the results so that the results are reproducible bit for bit
TIMING_COLUMNS: tuple[str, ...] = ("policy", "n_tasks", "n_uavs", "episode_seed", "wall_s")


@dataclass(frozen=True, order=True)
class Scale:
    """A team/task scale: ``n_tasks`` tasks, ``n_uavs`` UAVs."""

    n_tasks: int
    n_uavs: int

    @property
    def label(self) -> str:
        return f"{self.n_tasks}x{self.n_uavs}"


def parse_scales(text: str) -> list[Scale]:
    """``"50x5,100x10"`` -> scales; raises ``ValueError`` naming the malformed entry."""
    scales = []
    for part in str(text).split(","):
        match = re.fullmatch(r"\s*(\d+)\s*x\s*(\d+)\s*", part)
        if not match or int(match[1]) < 1 or int(match[2]) < 1:
            raise ValueError(f"malformed scale '{part.strip()}': expected TASKSxUAVS with both >= 1, e.g. 50x5")
        scales.append(Scale(int(match[1]), int(match[2])))
    if len(set(scales)) != len(scales):
        raise ValueError(f"duplicate scale in '{text}'")
    return scales


def parse_talents(text: str) -> np.ndarray:
    """``"fixed:RANGE,SPEED,CAPACITY"`` (km, km/h, packages) -> (3,) array; ``ValueError`` if malformed."""
    match = re.fullmatch(r"fixed:([^,]+),([^,]+),([^,]+)", str(text).strip())
    if not match:
        raise ValueError(f"malformed talents '{text}': expected fixed:RANGE_KM,SPEED_KMH,CAPACITY, e.g. fixed:9.4,33,3")
    try:
        values = np.array([float(match[1]), float(match[2]), float(match[3])])
    except ValueError:
        raise ValueError(f"malformed talents '{text}': RANGE_KM, SPEED_KMH and CAPACITY must be numbers") from None
    try:
        return validate_talents(values[None, :])[0]
    except ValueError as exc:
        raise ValueError(f"talents '{text}': {exc}") from None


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
) -> pd.DataFrame:
    """Play one chunk of episodes (instance ``seeds``) with ``policy``; one row per episode."""
    trained = None
    if policy not in POLICIES:
        from codesign_core.trained_policy import TrainedPolicy

        trained = TrainedPolicy(policy)  # a checkpoint file or training folder (CorruptFileError if not)
        talents = trained.talents
    talents = validate_talents(np.asarray(talents, float)[None, :])[0]
    seeds = np.asarray(seeds, dtype=np.int64)
    spec = EnvSpec(InstanceSpec(scale.n_tasks, scale.n_uavs), allow_late_arrivals=allow_late_arrivals)
    start = time.perf_counter()
    core = BatchedMRTAFlood(spec, len(seeds))
    core.reset(seeds, talents)
    planned = np.zeros(len(seeds), dtype=np.int64)
    capped = np.zeros(len(seeds), dtype=bool)
    if trained is not None:
        act = trained
        torch_threads_one()
    elif policy == ORTOOLS:
        plans = [plan_instance(core.instances[i], spec, talents, planner) for i in range(len(seeds))]
        planned = np.array([plan.planned_tasks for plan in plans], dtype=np.int64)
        capped = np.array([plan.time_capped for plan in plans])
        act = PlanPolicy([plan.routes for plan in plans])
    else:
        act = make_heuristic(policy, seed)
    while not core.done.all():
        core.step(act(core))
    wall = time.perf_counter() - start
    n_success = core.n_success
    return pd.DataFrame({
        "policy": policy_label(policy),
        "range_km": talents[0],
        "speed_kmh": talents[1],
        "capacity": np.int64(talents[2]),
        "n_tasks": np.int64(scale.n_tasks),
        "n_uavs": np.int64(scale.n_uavs),
        "episode_seed": seeds,
        "n_success": n_success.astype(np.int64),
        "completion_rate": n_success / scale.n_tasks,
        "reachability_bound": core.reachability_bound().astype(np.int64),
        "decisions": core.decisions.copy(),
        "wall_s": wall / len(seeds),
        "planned_tasks": planned if policy == ORTOOLS else np.full(len(seeds), -1, dtype=np.int64),
        "plan_deviations": act.deviations.copy() if policy == ORTOOLS else np.zeros(len(seeds), dtype=np.int64),
        "planner_time_capped": capped,
    })[[*EVALUATION_COLUMNS, "wall_s"]]


def policy_label(policy: str) -> str:
    """Table label of a policy: its name, or for a checkpoint its training folder's name."""
    if policy in POLICIES:
        return policy
    from pathlib import Path

    path = Path(policy)
    folder = path if path.is_dir() else path.parent.parent if path.parent.name == "checkpoints" else path.parent
    return folder.name or str(path)


def torch_threads_one() -> None:
    import torch

    torch.set_num_threads(1)


def chunk_seeds(seeds: np.ndarray, chunk_size: int) -> list[np.ndarray]:
    """Split episode seeds into chunks of ``chunk_size`` (the last one may be shorter)."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    return [seeds[i : i + chunk_size] for i in range(0, len(seeds), chunk_size)]


def summarize(evaluation: pd.DataFrame, resamples: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Mean and median completion per (policy, scale) with a 95 % bootstrap interval of the mean."""
    rng = np.random.default_rng(seed)
    rows = []
    for (policy, n_tasks, n_uavs), group in evaluation.groupby(["policy", "n_tasks", "n_uavs"], sort=True):
        rates = group["completion_rate"].to_numpy()
        means = rng.choice(rates, size=(resamples, rates.size)).mean(axis=1)
        bound = (group["reachability_bound"] / group["n_tasks"]).mean()
        rows.append({
            "policy": policy, "n_tasks": n_tasks, "n_uavs": n_uavs, "episodes": rates.size,
            "mean": rates.mean(), "ci_low": np.quantile(means, 0.025), "ci_high": np.quantile(means, 0.975),
            "median": np.median(rates), "reachability_bound": bound,
        })
    return pd.DataFrame(rows)


def paired_difference(evaluation: pd.DataFrame, policy: str, reference: str, resamples: int = 2000,
                      seed: int = 0) -> pd.DataFrame:
    """Per scale: mean completion of ``policy`` minus ``reference`` on the same instances (paired by
    ``episode_seed``), with a 95 % bootstrap interval, and the episodes won / tied / lost."""
    rng = np.random.default_rng(seed)
    rows = []
    for (n_tasks, n_uavs), group in evaluation.groupby(["n_tasks", "n_uavs"], sort=True):
        pair = group.pivot_table(index="episode_seed", columns="policy", values="completion_rate")
        if policy not in pair or reference not in pair:
            continue
        delta = (pair[policy] - pair[reference]).dropna().to_numpy()
        if delta.size == 0:
            continue
        means = rng.choice(delta, size=(resamples, delta.size)).mean(axis=1)
        rows.append({"n_tasks": n_tasks, "n_uavs": n_uavs, "policy": policy, "reference": reference,
                     "episodes": delta.size, "mean_difference": delta.mean(),
                     "ci_low": np.quantile(means, 0.025), "ci_high": np.quantile(means, 0.975),
                     "wins": int((delta > 0).sum()), "ties": int((delta == 0).sum()), "losses": int((delta < 0).sum())})
    return pd.DataFrame(rows)
