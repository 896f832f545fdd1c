"""The gymnasium face of MRTA-Flood: ``MRTAFlood-v0``, one episode over the batched core (B = 1)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec, validate_talents
from codesign_core.env.instance import TRAINING_SEED_LIMIT, Instance, InstanceSpec
from codesign_core.env.observation import Observer, observation_space
from codesign_core.limits import check_scale, check_talents

INVALID_ACTION_MODES = ("raise", "terminate")


def talents_array(talents) -> np.ndarray:
    """Talents as a (3,) array from a mapping {range_km, speed_kmh, capacity} or a 3-sequence.

    Range in (0, 1000] km, speed in (0, 500] km/h, capacity a whole number in [1, 1000]
    (:func:`codesign_core.limits.check_talents`); ``ValueError`` otherwise.
    """
    if isinstance(talents, Mapping):
        missing = {"range_km", "speed_kmh", "capacity"} - set(talents)
        if missing:
            raise ValueError(f"talents miss {', '.join(sorted(missing))}")
        talents = (talents["range_km"], talents["speed_kmh"], talents["capacity"])
    if not isinstance(talents, (Sequence, np.ndarray)) or len(talents) != 3:
        raise ValueError("talents must be a mapping {range_km, speed_kmh, capacity} or three numbers")
    try:
        values = np.asarray(talents, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"talents must be numbers, got {talents!r}") from None
    return validate_talents(check_talents(values)[None, :])[0]


def action_index(action, n_tasks: int) -> int:
    """A step's action as an int: a Python or numpy integer, or a 0-d integer array.

    Floats (even 3.0), strings, bools and anything else raise ``ValueError`` (no silent truncation).
    Whether the index is allowed ([0, n_tasks] and the mask) is the core's to judge (``invalid_action``);
    an integer beyond int64 is passed on as -1, which the core treats as any other forbidden action.
    """
    value = action
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"action must be an integer in [0, {n_tasks}], got {action!r}")  # noqa: TRY004 - gymnasium's contract
    value = int(value)
    return value if -2**63 <= value < 2**63 else -1


class MRTAFloodEnv(gym.Env):
    """Decentralized, asynchronous multi-UAV flood-response delivery (docs/design.md §5).

    Args:
        n_tasks, n_uavs: sizes, whole numbers in [1, 10,000] tasks and [1, 1,000] UAVs.
        talents: {"range_km", "speed_kmh", "capacity"} of every UAV: range in (0, 1000] km, speed in
            (0, 500] km/h, capacity a whole number in [1, 1000] packages.
        area_km, deadline_h, horizon_h: instance square side, deadline range (h), mission horizon (h).
        allow_late_arrivals: drop the on-time test from the mask (the authors' code); late = failure.
        invalid_action: "raise" (default) raises ``ValueError`` on a forbidden action; "terminate" ends
            the episode with the reward earned so far and ``info["invalid_action"] = True``.
        include_adjacency: put the (N, N) weighted adjacency in the observation.

    ``reset(seed=s)`` plays instance ``s`` (a pure function of s and the sizes); without a seed the
    instance seed is drawn from the env's generator. ``reset(options={"talents": ...})`` changes talents.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(
        self,
        n_tasks: int = 50,
        n_uavs: int = 5,
        talents=None,
        area_km: float = 5.0,
        deadline_h: tuple[float, float] = (1.4, 2.0),
        horizon_h: float = 2.0,
        allow_late_arrivals: bool = False,
        invalid_action: str = "raise",
        include_adjacency: bool = True,
    ):
        if talents is None:
            raise ValueError("talents are required: {'range_km': ..., 'speed_kmh': ..., 'capacity': ...}")
        if invalid_action not in INVALID_ACTION_MODES:
            raise ValueError(f"invalid_action must be one of {INVALID_ACTION_MODES}, got {invalid_action!r}")
        if len(deadline_h) != 2:
            raise ValueError("deadline_h must be (min, max) in hours")
        instance = InstanceSpec(n_tasks, n_uavs, float(area_km), float(deadline_h[0]), float(deadline_h[1]))
        check_scale(n_tasks, n_uavs)
        self.spec_env = EnvSpec(instance, float(horizon_h), allow_late_arrivals=bool(allow_late_arrivals))
        self.talents = talents_array(talents)
        self.invalid_action = invalid_action
        self.core = BatchedMRTAFlood(self.spec_env, 1)
        self.observer = Observer(self.core, include_adjacency)
        self.observation_space = observation_space(self.spec_env, include_adjacency)
        self.action_space = spaces.Discrete(n_tasks + 1)
        self._started = False

    @property
    def instance(self) -> Instance:
        """The current instance: ``task_xy_km`` (N, 2), ``depot_xy_km`` (2,), ``deadline_h`` (N,)."""
        if not self._started:
            raise RuntimeError("call reset() first")
        return self.core.instances[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "talents" in options:
            self.talents = talents_array(options["talents"])
        instance_seed = seed if seed is not None else int(self.np_random.integers(0, TRAINING_SEED_LIMIT))
        if isinstance(instance_seed, bool) or int(instance_seed) < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.core.reset([int(instance_seed)], self.talents)
        self.observer.refresh_static(np.array([0]))
        self._started = True
        return self._obs(), {"instance_seed": int(instance_seed)}

    def step(self, action):
        if not self._started or self.core.done[0]:
            raise RuntimeError("the episode is over: call reset()")
        action = action_index(action, self.spec_env.n_tasks)
        reward, terminated, invalid = self.core.step(np.array([action]), self.invalid_action)
        info = {}
        if terminated[0]:
            info = self._final_info()
            info["invalid_action"] = bool(invalid[0])
        return self._obs(), float(reward[0]), bool(terminated[0]), False, info

    def action_masks(self) -> np.ndarray:
        """Allowed actions (the ``action_masks`` convention of masked-action learners such as MaskablePPO)."""
        return self.core.mask[0].copy()

    def _obs(self) -> dict[str, np.ndarray]:
        return {key: value[0] for key, value in self.observer.observe().items()}

    def _final_info(self) -> dict:
        n_success = int(self.core.n_success[0])
        n_tasks = self.spec_env.n_tasks
        return {
            "n_success": n_success,
            "n_tasks": n_tasks,
            "completion_rate": n_success / n_tasks,
            "decisions": int(self.core.decisions[0]),
            "reachability_bound": int(self.core.reachability_bound()[0]),
        }
