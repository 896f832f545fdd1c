"""Stable-Baselines3 ``VecEnv`` that drives the batched core directly (not B copies of the gym env).

Finished episodes restart at once on the next instance seed of the env's seed stream (SB3's
auto-reset); the last observation of a finished episode is in ``infos[i]["terminal_observation"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from codesign_core.env.core import REWARD_SCALE, BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import TRAINING_SEED_LIMIT
from codesign_core.env.observation import Observer, observation_space


class MRTAFloodVecEnv(VecEnv):
    """``num_envs`` MRTA-Flood episodes in lock-step, all with the same talents (3,) = (R km, v km/h, C)."""

    def __init__(self, spec: EnvSpec, num_envs: int, talents, seed: int = 0, include_adjacency: bool = True,
                 invalid_action: str = "raise"):
        self.core = BatchedMRTAFlood(spec, num_envs)
        self.observer = Observer(self.core, include_adjacency)
        self.talents = np.asarray(talents, dtype=float)
        self.invalid_action = invalid_action
        self._seed_rng = np.random.default_rng(seed)
        self._actions = np.zeros(num_envs, dtype=np.int64)
        self.render_mode = None
        super().__init__(num_envs, observation_space(spec, include_adjacency), spaces.Discrete(spec.n_tasks + 1))

    def _next_instances(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The next ``k`` episodes' instance seeds (k,) and their symmetries of the square (k,), or None for
        the instances themselves. A subclass that scripts its instances overrides this."""
        return self._seed_rng.integers(0, TRAINING_SEED_LIMIT, size=k), None

    def _restart(self, envs: np.ndarray) -> None:
        seeds, symmetries = self._next_instances(envs.size)
        self.core.reset(seeds, self.talents, envs, symmetries=symmetries)
        self.observer.refresh_static(envs)

    def seed(self, seed: int | None = None):
        self._seed_rng = np.random.default_rng(seed)
        return [seed] * self.num_envs

    def reset(self):
        self._restart(np.arange(self.num_envs))
        return self.observer.observe()

    def get_state(self) -> dict[str, Any]:
        """Everything the next steps depend on: the episodes, the cached static parts of their observations
        and the instance-seed stream (numpy arrays and plain Python values; :meth:`set_state` restores it)."""
        observer = self.observer
        static = {"task_features": observer.task_features.copy(), "depot": observer.depot.copy()}
        if observer.adjacency is not None:
            static["adjacency"] = observer.adjacency.copy()
        return {"core": self.core.get_state(), "observer": static, "seed_rng": self._seed_rng.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`get_state` of an env of the same spec and size; ``ValueError`` (nothing changed)
        if it does not fit."""
        try:
            rng_state = state["seed_rng"]
            rng = np.random.Generator(getattr(np.random, rng_state["bit_generator"])())
            rng.bit_generator.state = rng_state
            static = {key: np.asarray(value) for key, value in state["observer"].items()}
            core = state["core"]
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            raise ValueError(f"environment state does not fit this env ({type(exc).__name__}: {exc})") from None
        observer = self.observer
        targets = {"task_features": observer.task_features, "depot": observer.depot}
        if observer.adjacency is not None:
            targets["adjacency"] = observer.adjacency
        for key, target in targets.items():
            if key not in static or static[key].shape != target.shape or static[key].dtype != target.dtype:
                raise ValueError(f"environment state does not fit this env: observer {key}")
        self.core.set_state(core)  # checks before it changes anything
        for key, target in targets.items():
            target[...] = static[key]
        self._seed_rng = rng

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs)

    def step_wait(self):
        rewards, terminated, invalid = self.core.step(self._actions, self.invalid_action)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        done = np.flatnonzero(terminated)
        if done.size:
            final = self.observer.observe()
            n_success = self.core.n_success
            for i in done:
                infos[i] = {
                    "terminal_observation": {key: value[i] for key, value in final.items()},
                    "n_success": int(n_success[i]),
                    "completion_rate": float(n_success[i] / self.core.spec.n_tasks),
                    "invalid_action": bool(invalid[i]),
                    "episode": {"r": REWARD_SCALE * float(n_success[i] / self.core.spec.n_tasks),
                                "l": int(self.core.decisions[i])},
                }
            self._restart(done)
        return self.observer.observe(), rewards.astype(np.float32), terminated.copy(), infos

    def action_masks(self) -> np.ndarray:
        return self.core.mask.copy()

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name == "action_masks":  # masked-action learners (MaskablePPO) ask every sub-env for its mask
            masks = self.action_masks()
            return [masks[i] for i in self._get_indices(indices)]
        return [getattr(self, method_name)(*method_args, **method_kwargs)] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))
