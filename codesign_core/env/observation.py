"""Observation of the deciding UAV (DESIGN section 5), built for a batch of episodes at once.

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

from codesign_core.env.core import LATE, MISSED, SUCCESS, UNRESOLVED, BatchedMRTAFlood, EnvSpec

assert MISSED > LATE  # counts uses outcome >= LATE for 'failed'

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


class Observer:
    """Builds observations of a :class:`BatchedMRTAFlood`; caches the static parts per episode."""

    def __init__(self, env: BatchedMRTAFlood, include_adjacency: bool = True):
        self.env = env
        self.include_adjacency = include_adjacency
        b, n = env.batch_size, env.spec.n_tasks
        self.task_features = np.zeros((b, n, 3), dtype=np.float32)
        self.adjacency = np.zeros((b, n, n), dtype=np.float32) if include_adjacency else None

    def refresh_static(self, envs: np.ndarray) -> None:
        """Recompute the static features of episodes that were just reset."""
        features, adjacency = static_features(self.env, envs)
        self.task_features[envs] = features
        if self.include_adjacency:
            self.adjacency[envs] = adjacency

    def observe(self) -> dict[str, np.ndarray]:
        """Observation of every episode (batch dimension first); arrays are fresh copies."""
        env, spec = self.env, self.env.spec
        rows, r = np.arange(env.batch_size), env.decider
        inv_area, inv_horizon = 1.0 / spec.instance.area_km, 1.0 / spec.horizon_h
        b, n_uavs = env.batch_size, spec.n_uavs
        peers = np.empty((b, n_uavs, 7), dtype=np.float32)
        peers[..., 0:2] = env.uav_xy_km * inv_area
        peers[..., 2] = env.uav_range_km / env.talents[:, 0:1]
        peers[..., 3] = env.uav_capacity / env.talents[:, 2:3]
        np.minimum(env.uav_free_h * inv_horizon, 1.0, out=peers[..., 4])
        peers[..., 5] = 1.0
        peers[rows, r, 5] = 0.0
        peers[..., 6] = ~env.uav_retired
        outcome, claimed, n = env.task_outcome, env.task_claimed, spec.n_tasks
        unresolved = outcome == UNRESOLVED
        counts = np.empty((b, 4), dtype=np.float32)
        counts[:, 0] = (outcome == SUCCESS).sum(1)
        counts[:, 1] = (claimed & unresolved).sum(1)
        counts[:, 2] = (outcome >= LATE).sum(1)  # LATE or MISSED
        counts[:, 3] = (unresolved & ~claimed & ~env.mask[:, 1:]).sum(1)
        counts *= 1.0 / n
        obs = {
            "task_features": self.task_features.copy(),
            "depot": (env.instances.depot_xy_km * inv_area).astype(np.float32),
            "uav": peers[rows, r, 0:4],
            "peers": peers,
            "time": np.minimum(env.time_h * inv_horizon, 1.0).astype(np.float32)[:, None],
            "talents": np.minimum(env.talents / TALENT_SCALE, 1.0).astype(np.float32),
            "counts": counts,
            "mask": env.mask.astype(np.int8),
            "first_decision": env.first_decision.astype(np.int8)[:, None],
        }
        if self.include_adjacency:
            obs["adjacency"] = self.adjacency.copy()
        return obs
