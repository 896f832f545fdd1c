"""VecEnv for talent-infused training: a *design step*, then the task decisions (paper section 2.C).

Every episode opens with one design decision: the action's talent part ``y = (y1, y2)`` in [0, 1]^2 is
decoded by the talent boundary (paper eq. 7-8) and the team is built from it; the task part is ignored
and the observation's mask allows only the no-op 0. Then the episode proceeds as in MRTA-Flood with the
talents fixed. This factorizes the paper's first step as pi(talents) x pi(task | state, talents), which is
what a feasibility mask that depends on the talents requires.

Actions are ``Box`` vectors ``[task index, y1, y2]``; ``first_decision`` in the observation is 1 at the
design step. With ``pinned_talents`` (fixed-talent baselines) there is no design step and ``y`` is
ignored: the same policy and algorithm with the talent network out of the loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from codesign_core.env.core import REWARD_SCALE, EnvSpec
from codesign_core.env.vec_env import MRTAFloodVecEnv
from codesign_core.talents.boundary import TalentBoundary
from codesign_core.vocabulary import talent_array

EPISODE_ID_MODULUS = 2**24


class TalentVecEnv(MRTAFloodVecEnv):
    def __init__(self, spec: EnvSpec, num_envs: int, boundary: TalentBoundary | None = None,
                 pinned_talents=None, seed: int = 0):
        if (boundary is None) == (pinned_talents is None):
            raise ValueError("give exactly one of boundary (co-design) or pinned_talents (fixed talents)")
        self.boundary = boundary
        placeholder = pinned_talents if pinned_talents is not None else self._decode(np.array([[0.5, 0.5]]))[0]
        super().__init__(spec, num_envs, placeholder, seed=seed, include_adjacency=False)
        n = spec.n_tasks
        self.action_space = spaces.Box(low=np.array([0.0, 0.0, 0.0], dtype=np.float32),
                                       high=np.array([float(n), 1.0, 1.0], dtype=np.float32))
        self.design_pending = np.zeros(num_envs, dtype=bool)
        # episode ids let the learner encode each instance once (docs/design.md §7); float32-exact below 2**24
        self.observation_space = spaces.Dict({**self.observation_space.spaces, "episode_id": spaces.Box(
            0.0, float(EPISODE_ID_MODULUS), shape=(1,), dtype=np.float32)})
        self.episode_id = np.zeros(num_envs, dtype=np.int64)
        self._next_episode_id = 0

    @property
    def codesign(self) -> bool:
        return self.boundary is not None

    def _decode(self, y: np.ndarray) -> np.ndarray:
        return talent_array(self.boundary.decode(y))

    def _restart(self, envs: np.ndarray) -> None:
        super()._restart(envs)
        self.design_pending[envs] = self.codesign
        ids = self._next_episode_id + np.arange(envs.size)
        self.episode_id[envs] = ids % EPISODE_ID_MODULUS
        self._next_episode_id += envs.size

    def _observe(self) -> dict[str, np.ndarray]:
        obs = self.observer.observe()
        obs["episode_id"] = self.episode_id.astype(np.float32)[:, None]
        if self.design_pending.any():
            obs["mask"][self.design_pending] = 0
            obs["mask"][self.design_pending, 0] = 1
            obs["first_decision"][:, 0] = self.design_pending
        else:
            obs["first_decision"][:, 0] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def reset(self):
        self._restart(np.arange(self.num_envs))
        return self._observe()

    def get_state(self) -> dict[str, Any]:
        """The batched state (:meth:`MRTAFloodVecEnv.get_state`), pending design steps and episode ids."""
        return {**super().get_state(), "design_pending": self.design_pending.copy(),
                "episode_id": self.episode_id.copy(), "next_episode_id": int(self._next_episode_id)}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`get_state`; ``ValueError`` (nothing changed) if it does not fit this env."""
        try:
            design = np.asarray(state["design_pending"])
            ids = np.asarray(state["episode_id"])
            next_id = int(state["next_episode_id"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"environment state does not fit this env ({type(exc).__name__}: {exc})") from None
        if (design.shape != self.design_pending.shape or design.dtype != bool
                or ids.shape != self.episode_id.shape or ids.dtype != self.episode_id.dtype):
            raise ValueError("environment state does not fit this env: design_pending / episode_id")
        if design.any() and not self.codesign:
            raise ValueError("environment state of a co-design env given to a fixed-talent env")
        super().set_state(state)
        self.design_pending[...] = design
        self.episode_id[...] = ids
        self._next_episode_id = next_id

    def step_wait(self):
        actions = np.asarray(self._actions, dtype=np.float64).reshape(self.num_envs, 3)
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        terminated = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        design = np.flatnonzero(self.design_pending)
        if design.size:
            talents = self._decode(np.clip(actions[design, 1:3], 0.0, 1.0))
            self.core.set_talents(design, talents)
            self.design_pending[design] = False
        acting = np.ones(self.num_envs, dtype=bool)
        acting[design] = False
        tasks = np.rint(np.clip(actions[:, 0], 0, self.core.spec.n_tasks)).astype(np.int64)
        reward, done, invalid = self.core.step(tasks, self.invalid_action, acting=acting)
        rewards[:] = reward
        terminated[:] = done
        finished = np.flatnonzero(terminated)
        if finished.size:
            final = self._observe()
            n_success, n_tasks = self.core.n_success, self.core.spec.n_tasks
            for i in finished:
                infos[i] = {
                    "terminal_observation": {key: value[i] for key, value in final.items()},
                    "n_success": int(n_success[i]),
                    "completion_rate": float(n_success[i] / n_tasks),
                    "talents": self.core.talents[i].copy(),
                    "invalid_action": bool(invalid[i]),
                    # the episode's return under either reward timing
                    "episode": {"r": REWARD_SCALE * float(n_success[i] / n_tasks),
                                "l": int(self.core.decisions[i]) + int(self.codesign)},
                }
            self._restart(finished)
        return self._observe(), rewards, terminated, infos
