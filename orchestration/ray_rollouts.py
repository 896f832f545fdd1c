"""Ray rollout workers: a VecEnv whose episodes live in Ray actors, each holding a batch of environments.

For many-core machines or a cluster: each actor steps its own :class:`TalentVecEnv` (the batched core), the
driver runs the policy on the stacked observations. One Ray round trip per step and actor, so on a
single small machine the in-process VecEnv is faster (``benchmarks/train_throughput.py --rollout ray``
measures both); the default is in-process. Like the in-process env it hands its whole state to training's
checkpoints (:meth:`RayTalentVecEnv.get_state`), so a resumed training replays the same episodes.

It lives with the orchestration code (``codesign_core`` never imports Ray); training takes it through
``codesign_core.learning.training.train(env_factory=...)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import EnvSpec
from codesign_core.talents.boundary import TalentBoundary


class _Worker:
    """Body of one rollout actor: a TalentVecEnv of ``n_envs`` episodes."""

    def __init__(self, spec: EnvSpec, n_envs: int, boundary: dict | None, pinned_talents, seed: int, offset: int):
        import os

        os.environ.setdefault("OMP_NUM_THREADS", "1")
        fitted = TalentBoundary.from_dict(boundary) if boundary else None
        self.env = TalentVecEnv(spec, n_envs, boundary=fitted, pinned_talents=pinned_talents, seed=seed)
        self.env._next_episode_id = offset  # disjoint episode ids across workers

    def reset(self):
        return self.env.reset()

    def step(self, actions):
        return self.env.step(actions)

    def get_state(self):
        return self.env.get_state()

    def set_state(self, state):
        self.env.set_state(state)


class RayTalentVecEnv(VecEnv):
    """``num_envs`` episodes split over ``workers`` Ray actors (address: an existing cluster or local)."""

    def __init__(self, spec: EnvSpec, num_envs: int, workers: int, boundary: TalentBoundary | None = None,
                 pinned_talents=None, seed: int = 0, ray_address: str | None = None):
        import ray

        if workers < 1 or num_envs % workers:
            raise ValueError("num_envs must be a positive multiple of workers")
        if not ray.is_initialized():
            from orchestration.ray_cluster import ray_init_arguments

            address, kwargs = ray_init_arguments(workers, ray_address)
            ray.init(**({"address": address} if address else {}), **kwargs)
        self._ray = ray
        per = num_envs // workers
        actor = ray.remote(num_cpus=1)(_Worker)
        seeds = np.random.SeedSequence(seed).generate_state(workers)
        self.workers = [actor.remote(spec, per, boundary.to_dict() if boundary else None, pinned_talents,
                                     int(seeds[i]), i * (2**24 // workers)) for i in range(workers)]
        self.per = per
        self.spec, self.boundary, self.pinned_talents = spec, boundary, pinned_talents
        probe = TalentVecEnv(spec, 1, boundary=boundary, pinned_talents=pinned_talents, seed=0)
        self.render_mode = None  # before VecEnv.__init__, which reads it (else SB3 warns that it is missing)
        super().__init__(num_envs, probe.observation_space, probe.action_space)
        self._actions = None

    @staticmethod
    def _stack(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}

    def reset(self):
        return self._stack(self._ray.get([w.reset.remote() for w in self.workers]))

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def get_state(self) -> dict[str, Any]:
        """Every actor's :meth:`TalentVecEnv.get_state` (exact resume of training, as in process)."""
        return {"workers": self._ray.get([w.get_state.remote() for w in self.workers])}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`get_state` of the same number of actors and envs; ``ValueError`` if it does not fit
        (then no actor is changed)."""
        parts = state.get("workers") if isinstance(state, dict) else None
        if not isinstance(parts, list) or len(parts) != len(self.workers):
            raise ValueError(f"environment state does not fit these {len(self.workers)} rollout actors")
        checks = [TalentVecEnv(self.spec, self.per, boundary=self.boundary, pinned_talents=self.pinned_talents)
                  for _ in parts]
        for check, part in zip(checks, parts):
            check.set_state(part)  # raises before any actor is touched
        self._ray.get([w.set_state.remote(part) for w, part in zip(self.workers, parts)])

    def step_wait(self):
        chunks = [self._actions[i * self.per:(i + 1) * self.per] for i in range(len(self.workers))]
        results = self._ray.get([w.step.remote(c) for w, c in zip(self.workers, chunks)])
        obs = self._stack([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return obs, rewards, dones, infos

    def close(self) -> None:
        for worker in self.workers:
            self._ray.kill(worker)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def ray_env_factory(workers: int, ray_address: str | None = None):
    """An ``env_factory`` for :func:`codesign_core.learning.training.train` that puts the episodes on Ray actors."""

    def factory(spec, n_envs, boundary, pinned_talents, seed):
        return RayTalentVecEnv(spec, n_envs, workers, boundary=boundary, pinned_talents=pinned_talents, seed=seed,
                               ray_address=ray_address)

    return factory
