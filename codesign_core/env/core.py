"""Batched MRTA-Flood core: B independent episodes advanced in lock-step (docs/design.md §5).

One :meth:`BatchedMRTAFlood.step` applies one decision to every running episode, then advances each
episode's event clock to its next decision. The two transitions are compiled kernels
(:mod:`codesign_core.env.kernels`) that loop over the batch in machine code: no Python loop over
episodes, and a single episode costs microseconds. Everything else (reset, read-outs, checks) is numpy.

Rules (units km, h, km/h):

* Every UAV starts at the depot at t = 0, battery full, capacity full. The UAV whose current move ends
  first decides next (ties: lowest index); the clock jumps to that instant.
* Decision = next destination: 0 depot, 1..N task. Choosing a task claims it; on arrival it succeeds
  iff arrival <= deadline; range falls by the flown distance, capacity by one. No service time.
* Depot visit: capacity refills; the battery recharges linearly, ``charge_time_h x (1 - range/R)``
  (50 min from empty to full); the UAV decides again when charged.
* Feasibility mask of the deciding UAV at time t: a task is allowed iff it is unclaimed, not missed,
  capacity > 0, remaining range >= d(here, task) + d(task, depot), and t + d(here, task)/v <= deadline
  (the last test is dropped with ``allow_late_arrivals``, the authors' behaviour: a late arrival then
  fails). The depot is allowed whenever the UAV is away from it. A UAV at the depot with nothing
  allowed can never get a task again: it retires.
* Unclaimed tasks whose deadline passed are missed. At each decision instant arrivals up to that
  instant are booked first. The episode ends at the first instant when every task is completed or
  missed, or when every UAV has retired. Reward ``10 x successes / N_T`` at the end, 0 elsewhere (the
  paper's timing, ``reward_timing='episode_end'``); ``reward_timing='per_success'`` pays ``10 / N_T`` at
  the decision whose move books each success instead, the same return at gamma = 1 but earlier credit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codesign_core.env import kernels
from codesign_core.env.instance import Instances, InstanceSpec, apply_square_symmetry, generate_instances
from codesign_core.limits import check_talents

#: task outcomes
UNRESOLVED, SUCCESS, LATE, MISSED = kernels.UNRESOLVED, kernels.SUCCESS, kernels.LATE, kernels.MISSED
#: tolerance of the feasibility tests (km and h); floating-point sums of leg lengths must not flip them
EPS = kernels.EPS
REWARD_SCALE = 10.0
#: when the reward is paid: all at the episode's end (the paper) or 10 / N_T at each success
REWARD_TIMINGS = ("episode_end", "per_success")


@dataclass(frozen=True)
class EnvSpec:
    """Everything that defines the environment apart from the talents."""

    instance: InstanceSpec = InstanceSpec()
    horizon_h: float = 2.0
    charge_time_h: float = 50.0 / 60.0  # empty to full (paper: 50 min)
    allow_late_arrivals: bool = False
    reward_timing: str = "episode_end"

    def __post_init__(self) -> None:
        if not self.horizon_h > 0 or not self.charge_time_h >= 0:
            raise ValueError("horizon_h must be > 0 and charge_time_h >= 0")
        if self.reward_timing not in REWARD_TIMINGS:
            raise ValueError(f"reward_timing must be one of {', '.join(REWARD_TIMINGS)}")

    @property
    def n_tasks(self) -> int:
        return self.instance.n_tasks

    @property
    def n_uavs(self) -> int:
        return self.instance.n_uavs


def validate_talents(talents: np.ndarray) -> np.ndarray:
    """Talents (B, 3) = (range km, speed km/h, capacity packages) within :mod:`codesign_core.limits`:
    finite, positive, at most 1000 km, 500 km/h and 1000 packages, whole capacity."""
    talents = np.asarray(talents, dtype=float)
    if talents.ndim != 2 or talents.shape[1] != 3:
        raise ValueError(f"talents must have shape (B, 3) = (range_km, speed_kmh, capacity), got {talents.shape}")
    return check_talents(talents)


class InvariantViolation(AssertionError):
    """An environment invariant (docs/design.md §5) does not hold."""


def _require(condition, message: str) -> None:
    if not bool(condition):
        raise InvariantViolation(message)


class BatchedMRTAFlood:
    """B episodes of MRTA-Flood in lock-step.

    Public state after :meth:`reset` / :meth:`step` (read-only views; shapes use B episodes, N tasks,
    R UAVs): ``mask`` (B, N+1) bool, ``done`` (B,), ``time_h`` (B,), ``decider`` (B,), ``first_decision``
    (B,), ``talents`` (B, 3), ``instances``, per-UAV arrays ``uav_*`` (B, R) and ``task_outcome`` (B, N).
    """

    def __init__(self, spec: EnvSpec, batch_size: int):
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size <= 0:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        self.spec = spec
        self.batch_size = int(batch_size)
        b, n, r = self.batch_size, spec.n_tasks, spec.n_uavs
        self._rows = np.arange(b)
        self.talents = np.zeros((b, 3))
        self.instances: Instances | None = None
        self.task_depot_km = np.zeros((b, n))
        self.task_outcome = np.zeros((b, n), dtype=np.int8)
        self.task_claimed = np.zeros((b, n), dtype=bool)
        self.task_arrival_h = np.full((b, n), np.nan)
        self.uav_xy_km = np.zeros((b, r, 2))
        self.uav_at_depot = np.ones((b, r), dtype=bool)
        self.uav_free_h = np.zeros((b, r))
        self.uav_range_km = np.zeros((b, r))
        self.uav_capacity = np.zeros((b, r), dtype=np.int64)
        self.uav_retired = np.zeros((b, r), dtype=bool)
        self.uav_dest = np.zeros((b, r), dtype=np.int64)  # 0 depot, j + 1 task j
        self.uav_pending_task = np.full((b, r), -1, dtype=np.int64)
        self.time_h = np.zeros(b)
        self.decider = np.zeros(b, dtype=np.int64)
        self.first_decision = np.ones(b, dtype=bool)
        self.done = np.ones(b, dtype=bool)
        self.decisions = np.zeros(b, dtype=np.int64)
        self.mask = np.zeros((b, n + 1), dtype=bool)
        # episodes in which no UAV can reach any task: their only decision is a no-op 0 that ends them
        self.no_decision = np.zeros(b, dtype=bool)

    # ------------------------------------------------------------------ state (exact resume of training)
    #: arrays that, with the instances, make up the whole state of the B episodes
    STATE_ARRAYS = ("talents", "task_depot_km", "task_outcome", "task_claimed", "task_arrival_h", "uav_xy_km",
                    "uav_at_depot", "uav_free_h", "uav_range_km", "uav_capacity", "uav_retired", "uav_dest",
                    "uav_pending_task", "time_h", "decider", "first_decision", "done", "decisions", "mask",
                    "no_decision")
    INSTANCE_ARRAYS = ("seeds", "depot_xy_km", "task_xy_km", "deadline_h")

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of every episode array (instances under ``instance_*``): :meth:`set_state` restores them."""
        state = {name: getattr(self, name).copy() for name in self.STATE_ARRAYS}
        if self.instances is not None:
            state.update({f"instance_{name}": getattr(self.instances, name).copy() for name in self.INSTANCE_ARRAYS})
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a :meth:`get_state` of a batch of the same spec and size; ``ValueError`` (nothing changed)
        if it does not fit."""
        expected = {name: getattr(self, name) for name in self.STATE_ARRAYS}
        template = self.instances if self.instances is not None else generate_instances(
            np.zeros(self.batch_size, dtype=np.int64), self.spec.instance)
        expected.update({f"instance_{name}": getattr(template, name) for name in self.INSTANCE_ARRAYS})
        for name, target in expected.items():
            value = state.get(name) if isinstance(state, dict) else None
            value = None if value is None else np.asarray(value)
            if value is None or value.shape != target.shape or value.dtype != target.dtype:
                raise ValueError(f"environment state does not fit this batch: {name} "
                                 f"{'missing' if value is None else f'{value.dtype}{list(value.shape)}'}, "
                                 f"expected {target.dtype}{list(target.shape)}")
        for name in self.STATE_ARRAYS:
            getattr(self, name)[...] = state[name]
        self.instances = Instances(*(np.array(state[f"instance_{name}"]) for name in self.INSTANCE_ARRAYS))

    # ------------------------------------------------------------------ episode control
    def reset(self, seeds, talents, envs: np.ndarray | None = None, symmetries=None) -> None:
        """Start new episodes in ``envs`` (indices, default all) on instances ``seeds`` with ``talents``.

        ``talents`` is (3,) for all or (len(envs), 3). ``symmetries`` (len(envs),), optional: play each
        instance's image under that symmetry of the square (:func:`~codesign_core.env.instance.apply_square_symmetry`;
        0 = the instance itself). The episodes advance to their first decision.
        """
        envs = self._rows if envs is None else np.asarray(envs, dtype=np.int64).reshape(-1)
        if np.unique(envs).size != envs.size or (envs < 0).any() or (envs >= self.batch_size).any():
            raise ValueError("envs must be distinct episode indices in [0, batch_size)")
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.shape[0] != envs.shape[0]:
            raise ValueError(f"need one seed per reset episode: {seeds.shape[0]} seeds for {envs.shape[0]} episodes")
        talents = validate_talents(np.broadcast_to(np.asarray(talents, float), (envs.shape[0], 3)))
        new = generate_instances(seeds, self.spec.instance)
        if symmetries is not None:
            new = apply_square_symmetry(new, symmetries, self.spec.instance.area_km)
        if self.instances is None:
            self.instances = Instances(
                np.zeros(self.batch_size, dtype=np.int64),
                np.zeros((self.batch_size, 2)),
                np.zeros((self.batch_size, self.spec.n_tasks, 2)),
                np.zeros((self.batch_size, self.spec.n_tasks)),
            )
        inst = self.instances
        inst.seeds[envs] = new.seeds
        inst.depot_xy_km[envs] = new.depot_xy_km
        inst.task_xy_km[envs] = new.task_xy_km
        inst.deadline_h[envs] = new.deadline_h
        self.task_depot_km[envs] = np.linalg.norm(new.task_xy_km - new.depot_xy_km[:, None, :], axis=2)
        self.talents[envs] = talents
        self.task_outcome[envs] = UNRESOLVED
        self.task_claimed[envs] = False
        self.task_arrival_h[envs] = np.nan
        self.uav_xy_km[envs] = new.depot_xy_km[:, None, :]
        self.uav_at_depot[envs] = True
        self.uav_free_h[envs] = 0.0
        self.uav_range_km[envs] = talents[:, 0:1]
        self.uav_capacity[envs] = talents[:, 2:3].astype(np.int64)
        self.uav_retired[envs] = False
        self.uav_dest[envs] = 0
        self.uav_pending_task[envs] = -1
        self.time_h[envs] = 0.0
        self.first_decision[envs] = True
        self.done[envs] = False
        self.decisions[envs] = 0
        self._start(envs)

    def _start(self, envs: np.ndarray) -> None:
        """Advance fresh episodes to their first decision; one with nothing to decide gets the no-op."""
        self.no_decision[envs] = False
        ended = self._advance(envs)
        if ended.size:
            self.done[ended] = False
            self.no_decision[ended] = True
            self.mask[ended] = False
            self.mask[ended, 0] = True

    def set_talents(self, envs: np.ndarray, talents: np.ndarray) -> None:
        """Replace the talents of episodes that have not made their first decision (co-design, paper 2.C).

        The team is rebuilt (full range and capacity) and the first decision re-evaluated.
        """
        envs = np.asarray(envs, dtype=np.int64)
        if not self.first_decision[envs].all() or self.done[envs].any():
            raise ValueError("talents can only change before an episode's first decision")
        talents = validate_talents(np.broadcast_to(np.asarray(talents, float), (envs.shape[0], 3)))
        self.talents[envs] = talents
        self.uav_range_km[envs] = talents[:, 0:1]
        self.uav_capacity[envs] = talents[:, 2:3].astype(np.int64)
        self.uav_retired[envs] = False
        self._start(envs)

    def step(self, actions: np.ndarray, invalid_action: str = "raise",
             acting: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply one decision per episode; returns (reward (B,), terminated (B,), invalid (B,)).

        Episodes already done, and episodes outside ``acting`` (bool (B,), default all), ignore their
        action and return reward 0, terminated False. An action the mask forbids raises ``ValueError``
        (``invalid_action='raise'``) or ends that episode with the reward of the successes so far
        (``'terminate'``; with ``reward_timing='per_success'`` they were paid already).
        """
        actions = np.asarray(actions).reshape(-1)
        if actions.shape[0] != self.batch_size:
            raise ValueError(f"need {self.batch_size} actions, got {actions.shape[0]}")
        running = ~self.done if acting is None else ~self.done & np.asarray(acting, dtype=bool)
        n = self.spec.n_tasks
        in_range = (actions >= 0) & (actions <= n) & (actions == np.floor(actions))
        safe = np.where(in_range, actions, 0).astype(np.int64)
        valid = in_range & self.mask[self._rows, safe]
        invalid = running & ~valid
        if invalid.any() and invalid_action == "raise":
            b = int(np.flatnonzero(invalid)[0])
            raise ValueError(
                f"action {actions[b]!r} is not allowed in episode {b}: allowed are "
                f"{np.flatnonzero(self.mask[b]).tolist()} (0 = depot, j = task j)"
            )
        reward = np.zeros(self.batch_size)
        terminated = np.zeros(self.batch_size, dtype=bool)
        per_success = self.spec.reward_timing == "per_success"
        if invalid.any():
            reward[invalid] = 0.0 if per_success else self._final_reward(invalid)
            terminated[invalid] = True
            self.done[invalid] = True
            self.mask[invalid] = False
        empty = running & valid & self.no_decision
        if empty.any():  # the no-op of an episode without any reachable task
            terminated[empty] = True
            self.done[empty] = True
            self.mask[empty] = False
            self.no_decision[empty] = False
        act = running & valid & ~empty
        if act.any():
            envs = np.flatnonzero(act)
            before = self.n_success[envs] if per_success else None
            self._apply(envs, safe[envs])
            finished = self._advance(envs)
            if per_success:
                reward[envs] = REWARD_SCALE * (self.n_success[envs] - before) / self.spec.n_tasks
            elif finished.size:
                reward[finished] = self._final_reward(finished)
            terminated[finished] = True
        return reward, terminated, invalid

    # ------------------------------------------------------------------ transitions (compiled kernels)
    def _apply(self, envs: np.ndarray, actions: np.ndarray) -> None:
        """Fly the deciding UAV of each episode in ``envs`` to its chosen destination."""
        inst = self.instances
        kernels.apply_decisions(
            envs, actions.astype(np.int64), self.decider, self.talents, inst.task_xy_km, inst.depot_xy_km,
            self.time_h, self.uav_xy_km, self.uav_range_km, self.uav_free_h, self.uav_at_depot, self.uav_dest,
            self.uav_capacity, self.uav_pending_task, self.task_claimed, self.first_decision, self.decisions,
            float(self.spec.charge_time_h),
        )

    def _advance(self, envs: np.ndarray) -> np.ndarray:
        """Move each episode in ``envs`` to its next decision (or its end); returns the envs that ended."""
        envs = np.asarray(envs, dtype=np.int64)
        inst = self.instances
        ended = kernels.advance(
            envs, self.talents, inst.task_xy_km, self.task_depot_km, inst.deadline_h, self.time_h, self.decider,
            self.uav_xy_km, self.uav_range_km, self.uav_free_h, self.uav_at_depot, self.uav_capacity,
            self.uav_retired, self.uav_pending_task, self.task_claimed, self.task_outcome, self.task_arrival_h,
            self.mask, self.done, bool(self.spec.allow_late_arrivals),
        )
        return envs[ended]

    def _final_reward(self, envs) -> np.ndarray:
        return REWARD_SCALE * self.n_success[envs] / self.spec.n_tasks

    # ------------------------------------------------------------------ read-outs
    @property
    def n_success(self) -> np.ndarray:
        """Tasks completed on time so far, (B,)."""
        return (self.task_outcome == SUCCESS).sum(axis=1)

    def reachability_bound(self) -> np.ndarray:
        """Tasks a UAV could serve flying straight from the depot at t=0, on time, able to return, (B,).

        No policy can serve more (docs/design.md §8).
        """
        d = self.task_depot_km
        range_km, speed = self.talents[:, 0:1], self.talents[:, 1:2]
        ok = 2.0 * d <= range_km + EPS
        if not self.spec.allow_late_arrivals:
            ok &= d / speed <= self.instances.deadline_h + EPS
        return ok.sum(axis=1)

    def check_invariants(self) -> None:
        """Raise :class:`InvariantViolation` naming the first invariant of docs/design.md §5 that is broken
        (explicit checks, not ``assert``: they also hold under ``python -O``)."""
        _require((self.uav_range_km >= -EPS).all(), "range below 0")
        capacity = self.talents[:, 2:3]
        _require(((self.uav_capacity >= 0) & (self.uav_capacity <= capacity)).all(), "capacity outside [0, C]")
        served = (self.task_outcome == SUCCESS) | (self.task_outcome == LATE)
        _require(not (served & ~self.task_claimed).any(), "task served without being claimed")
        success = self.task_outcome == SUCCESS
        _require((self.task_arrival_h[success] <= self.instances.deadline_h[success] + EPS).all(), "late success")
        in_flight = self.uav_pending_task >= 0
        rows = np.repeat(self._rows[:, None], self.spec.n_uavs, axis=1)
        counts = np.zeros_like(self.task_claimed, dtype=np.int64)
        np.add.at(counts, (rows[in_flight], self.uav_pending_task[in_flight]), 1)
        _require((counts <= 1).all(), "a task is flown to by two UAVs")
        _require(not (served & (counts > 0)).any(), "a served task is flown to again")
        _require((self.task_claimed.sum(axis=1) <= self.decisions).all(), "more claims than decisions")
        if not self.spec.allow_late_arrivals:
            _require(not (self.task_outcome == LATE).any(), "late arrival under the feasibility-preserving mask")
        running = ~self.done
        _require(self.mask[running].any(axis=1).all(), "a running episode has an all-false mask")
