"""Observation of the deciding UAV (docs/design.md §5), built for a batch of episodes at once.

Everything is normalized to [0, 1]: positions by the area side, times by the mission horizon, remaining
range and capacity by the UAV's own talents, talents by :data:`TALENT_SCALE`. Keys and shapes (N tasks,
R UAVs), with a leading batch dimension in :func:`observe`:

=================  ========  ==============================================================================
key                shape     content
=================  ========  ==============================================================================
task_features      (N, 3)    static per episode: x, y, deadline (the paper's node features, Table I)
adjacency          (N, N)    static per episode: w_ij = 1 / (1 + ||(x, y, tau)_i - (x, y, tau)_j||)
depot              (2,)      depot location
uav                (4,)      deciding UAV: x, y, remaining range / R, capacity / C
peers              (R, 7)    every UAV: destination x, y, range / R, capacity / C, time its move ends,
                             is a peer (0 for the deciding UAV itself), active (not retired)
time               (1,)      mission time
talents            (3,)      range, speed, capacity of the team, / TALENT_SCALE
counts             (4,)      shares of tasks: succeeded, in flight, failed (missed or late), unresolved but
                             not allowed to the deciding UAV
mask               (N + 1,)  allowed actions, 0 = depot
first_decision     (1,)      1 at the episode's first decision
=================  ========  ==============================================================================
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from numba import njit

from codesign_core.env.core import SUCCESS, UNRESOLVED, BatchedMRTAFlood, EnvSpec

#: talent normalization: range km, speed km/h, capacity packages (covers the MRTA and SRTA fronts)
TALENT_SCALE = np.array([40.0, 80.0, 30.0])


def observation_space(spec: EnvSpec, include_adjacency: bool = True) -> spaces.Dict:
    n, r = spec.n_tasks, spec.n_uavs

    def box(*shape):
        return spaces.Box(0.0, 1.0, shape=shape, dtype=np.float32)

    parts = {
        "task_features": box(n, 3),
        "depot": box(2),
        "uav": box(4),
        "peers": box(r, 7),
        "time": box(1),
        "talents": box(3),
        "counts": box(4),
        "mask": spaces.MultiBinary(n + 1),
        "first_decision": spaces.MultiBinary(1),
    }
    if include_adjacency:
        parts["adjacency"] = box(n, n)
    return spaces.Dict(parts)


def static_features(env: BatchedMRTAFlood, envs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(task_features (k, N, 3), adjacency (k, N, N)) of episodes ``envs``, float32."""
    inst, spec = env.instances, env.spec
    features = np.concatenate(
        [inst.task_xy_km[envs] / spec.instance.area_km, inst.deadline_h[envs][..., None] / spec.horizon_h], axis=2
    )
    diff = features[:, :, None, :] - features[:, None, :, :]
    adjacency = 1.0 / (1.0 + np.sqrt((diff * diff).sum(axis=3)))
    return np.clip(features, 0.0, 1.0).astype(np.float32), adjacency.astype(np.float32)


@njit(cache=True)
def _fill_dynamic(talents, uav_xy, uav_range, uav_capacity, uav_free, uav_retired, decider, time_h, task_outcome,
                  task_claimed, mask, inv_area, inv_horizon, peers, uav, clock, counts):
    """Fill the per-decision parts of the observation (float32 buffers) for every episode."""
    batch, n_uavs = uav_free.shape
    n_tasks = task_outcome.shape[1]
    for b in range(batch):
        r = decider[b]
        for u in range(n_uavs):
            peers[b, u, 0] = uav_xy[b, u, 0] * inv_area
            peers[b, u, 1] = uav_xy[b, u, 1] * inv_area
            peers[b, u, 2] = uav_range[b, u] / talents[b, 0]
            peers[b, u, 3] = uav_capacity[b, u] / talents[b, 2]
            peers[b, u, 4] = min(uav_free[b, u] * inv_horizon, 1.0)
            peers[b, u, 5] = 0.0 if u == r else 1.0
            peers[b, u, 6] = 0.0 if uav_retired[b, u] else 1.0
        for i in range(4):
            uav[b, i] = peers[b, r, i]
        clock[b, 0] = min(time_h[b] * inv_horizon, 1.0)
        success = in_flight = failed = blocked = 0
        for j in range(n_tasks):
            outcome = task_outcome[b, j]
            if outcome == SUCCESS:
                success += 1
            elif outcome != UNRESOLVED:
                failed += 1
            elif task_claimed[b, j]:
                in_flight += 1
            elif not mask[b, j + 1]:
                blocked += 1
        counts[b, 0] = success / n_tasks
        counts[b, 1] = in_flight / n_tasks
        counts[b, 2] = failed / n_tasks
        counts[b, 3] = blocked / n_tasks


class Observer:
    """Builds observations of a :class:`BatchedMRTAFlood`; caches the static parts per episode."""

    def __init__(self, env: BatchedMRTAFlood, include_adjacency: bool = True):
        self.env = env
        self.include_adjacency = include_adjacency
        b, n = env.batch_size, env.spec.n_tasks
        self.task_features = np.zeros((b, n, 3), dtype=np.float32)
        self.adjacency = np.zeros((b, n, n), dtype=np.float32) if include_adjacency else None
        self.depot = np.zeros((b, 2), dtype=np.float32)

    def refresh_static(self, envs: np.ndarray) -> None:
        """Recompute the instance-dependent parts of episodes that were just reset."""
        env = self.env
        features, adjacency = static_features(env, envs)
        self.task_features[envs] = features
        if self.include_adjacency:
            self.adjacency[envs] = adjacency
        self.depot[envs] = env.instances.depot_xy_km[envs] / env.spec.instance.area_km

    def refresh_static_of_rollouts(self, rollouts: int) -> None:
        """Recompute the static parts of every episode of a batch just reset with ``rollouts`` (K) consecutive
        copies of each instance (episode b plays instance b // K): once per instance, then copied."""
        k = int(rollouts)
        first = np.arange(0, self.env.batch_size, k)
        self.refresh_static(first)
        self.task_features[...] = np.repeat(self.task_features[first], k, axis=0)
        self.depot[...] = np.repeat(self.depot[first], k, axis=0)
        if self.include_adjacency:
            self.adjacency[...] = np.repeat(self.adjacency[first], k, axis=0)

    def observe(self) -> dict[str, np.ndarray]:
        """Observation of every episode (batch dimension first); arrays are fresh copies."""
        env, spec = self.env, self.env.spec
        b = env.batch_size
        peers = np.empty((b, spec.n_uavs, 7), dtype=np.float32)
        uav = np.empty((b, 4), dtype=np.float32)
        clock = np.empty((b, 1), dtype=np.float32)
        counts = np.empty((b, 4), dtype=np.float32)
        _fill_dynamic(env.talents, env.uav_xy_km, env.uav_range_km, env.uav_capacity, env.uav_free_h,
                      env.uav_retired, env.decider, env.time_h, env.task_outcome, env.task_claimed, env.mask,
                      1.0 / spec.instance.area_km, 1.0 / spec.horizon_h, peers, uav, clock, counts)
        obs = {
            "task_features": self.task_features.copy(),
            "depot": self.depot.copy(),
            "uav": uav,
            "peers": peers,
            "time": clock,
            "talents": np.minimum(env.talents / TALENT_SCALE, 1.0).astype(np.float32),  # may change before
            # the first decision (co-design), so never cached
            "counts": counts,
            "mask": env.mask.astype(np.int8),
            "first_decision": env.first_decision.astype(np.int8)[:, None],
        }
        if self.include_adjacency:
            obs["adjacency"] = self.adjacency.copy()
        return obs
