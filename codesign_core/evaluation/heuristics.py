"""Heuristic task-allocation policies on the batched core (docs/design.md §8), vectorized over episodes.

Each policy maps the core's current state to one action per episode; every action is allowed by the
mask. ``feas-rnd`` picks uniformly among allowed actions (the literature's Feas-RND); ``edf`` takes the
allowed task with the earliest deadline, ``nearest`` the allowed task nearest to the deciding UAV; both
return to the depot only when no task is allowed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from codesign_core.env.core import BatchedMRTAFlood

Policy = Callable[[BatchedMRTAFlood], np.ndarray]


class FeasibleRandom:
    """Uniform among allowed actions (depot included when the UAV is away), seeded."""

    name = "feas-rnd"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def __call__(self, env: BatchedMRTAFlood) -> np.ndarray:
        keys = self.rng.random(env.mask.shape)
        return np.where(env.mask, keys, -1.0).argmax(axis=1)


def _best_task(env: BatchedMRTAFlood, score: np.ndarray) -> np.ndarray:
    """Allowed task with the lowest score, else the depot (0). ``score`` is (B, N)."""
    allowed = env.mask[:, 1:]
    masked = np.where(allowed, score, np.inf)
    best = masked.argmin(axis=1) + 1
    return np.where(allowed.any(axis=1), best, 0)


class EarliestDeadlineFirst:
    name = "edf"

    def __call__(self, env: BatchedMRTAFlood) -> np.ndarray:
        return _best_task(env, env.instances.deadline_h)


class NearestFeasible:
    name = "nearest"

    def __call__(self, env: BatchedMRTAFlood) -> np.ndarray:
        here = env.uav_xy_km[np.arange(env.batch_size), env.decider]
        distance = np.linalg.norm(env.instances.task_xy_km - here[:, None, :], axis=2)
        return _best_task(env, distance)


HEURISTICS: dict[str, type] = {
    FeasibleRandom.name: FeasibleRandom,
    EarliestDeadlineFirst.name: EarliestDeadlineFirst,
    NearestFeasible.name: NearestFeasible,
}


def make_heuristic(name: str, seed: int = 0) -> Policy:
    """A heuristic policy by name (``feas-rnd``, ``edf``, ``nearest``)."""
    if name not in HEURISTICS:
        raise ValueError(f"unknown heuristic '{name}' (choose from {', '.join(HEURISTICS)})")
    cls = HEURISTICS[name]
    return cls(seed) if cls is FeasibleRandom else cls()
