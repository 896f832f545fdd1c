"""Rollout buffer whose minibatches hold whole episodes (docs/design.md §7).

Every decision carries its episode id (``obs["episode_id"]``). :meth:`InstanceRolloutBuffer.get` shuffles
the *episodes* of the buffer and packs all decisions of each episode into the same minibatch, so the
policy encodes each instance once per minibatch and decodes all of its decisions from that encoding.
PPO's objective is unchanged: every decision is used once per epoch, as with decision-level shuffling.
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.type_aliases import DictRolloutBufferSamples


class InstanceRolloutBuffer(DictRolloutBuffer):
    def get(self, batch_size: int | None = None) -> Generator[DictRolloutBufferSamples, None, None]:
        assert self.full, "the rollout buffer is not full"
        if not self.generator_ready:  # flatten (n_steps, n_envs, ...) -> (n_steps * n_envs, ...) once
            for _ in super().get(batch_size=None):
                break
        ids = self.observations["episode_id"][:, 0].astype(np.int64)
        order = np.argsort(ids, kind="stable")
        boundaries = np.flatnonzero(np.diff(ids[order])) + 1
        episodes = np.split(order, boundaries)
        permutation = np.random.permutation(len(episodes))
        target = batch_size or self.buffer_size * self.n_envs
        batch: list[np.ndarray] = []
        size = 0
        for k in permutation:
            batch.append(episodes[k])
            size += episodes[k].size
            if size >= target:
                yield self._get_samples(np.concatenate(batch))
                batch, size = [], 0
        if batch:
            yield self._get_samples(np.concatenate(batch))
