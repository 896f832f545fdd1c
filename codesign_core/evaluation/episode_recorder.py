"""Record one MRTA-Flood episode, and the state of a recording at any clock time (the data of an animation).

* :func:`record_episode` plays one episode on a :class:`~codesign_core.env.core.BatchedMRTAFlood` of batch
  size 1 and keeps, in numpy arrays, the state at every decision instant and every decision's flight leg
  (:class:`EpisodeRecording`).
* :func:`frame_times` and :func:`interpolate` turn a recording into the state at any clock time: between
  decision instants a UAV flies in a straight line at its cruise speed from where it decided to its
  destination; a UAV charging at the depot stays there (:class:`FrameState`).
* :func:`make_actor` and :func:`play_episode` resolve a policy as ``codesign evaluate`` does and record it.

``codesign_core.reporting.render`` draws and writes the animation. Units: km, hours (h), km/h. Shapes: K
decisions, R UAVs, N tasks, F frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from codesign_core.env.core import LATE, MISSED, SUCCESS, BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, episode_seeds, generate_instances
from codesign_core.errors import InputError
from codesign_core.evaluation.ortools_planner import PlannerConfig
from codesign_core.limits import check_talents
from codesign_core.vocabulary import Scale, parse_talents

#: display states of a task (the values of ``task_state`` arrays)
OPEN, CLAIMED, SERVED, LATE_ARRIVAL, EXPIRED = 0, 1, 2, 3, 4
TASK_STATES: tuple[str, ...] = ("open", "claimed", "served", "late", "missed")
#: most frames of an animation
MAX_FRAMES = 2000

Actor = Callable[[BatchedMRTAFlood], np.ndarray]


# ------------------------------------------------------------------------------------------------ recording
@dataclass(frozen=True)
class EpisodeRecording:
    """One episode, as played. K = decisions, R = UAVs, N = tasks; km, h, km/h.

    Instance and team: ``instance_seed``, ``depot_xy_km`` (2,), ``task_xy_km`` (N, 2), ``deadline_h`` (N,),
    ``talents`` (3,) = (range km, speed km/h, capacity packages), ``charge_time_h`` (empty to full),
    ``area_km`` (side of the square map).

    Decision k (one per decision instant; the state is the one the policy saw, before its decision):

    * ``time_h`` (K,): the clock; ``decider`` (K,): the deciding UAV; ``action`` (K,): 0 depot, j task j - 1.
    * ``uav_xy_km`` (K, R, 2): where each UAV is at that instant (in flight: on its current leg).
    * ``uav_dest`` (K, R): destination of each UAV's current move (0 depot, j task j - 1, as the core holds
      it); ``uav_dest_xy_km`` (K, R, 2): its position (the core's ``uav_xy_km``, which moves a UAV to its
      destination when it decides); ``uav_arrive_h`` (K, R): when the UAV gets there; ``uav_free_h`` (K, R):
      when it decides next (arrival, or after charging at the depot).
    * ``uav_range_km`` (K, R), ``uav_capacity`` (K, R): range and packages as the core books them (at the
      decision: the range left on arrival, the packages left after the claimed delivery).
    * ``uav_at_depot`` (K, R), ``uav_charging`` (K, R): at (or bound for) the depot; at the depot and
      recharging at that instant.
    * ``task_state`` (K, N): :data:`TASK_STATES` codes as the core holds them; ``completion_rate`` (K,):
      tasks served on time so far / N.

    The leg flown after decision k (the decider's): ``depart_xy_km`` (K, 2) to ``dest_xy_km`` (K, 2),
    ``arrive_h`` (K,), ``free_after_h`` (K,) (arrival, plus the charging time at the depot),
    ``range_before_km`` / ``range_arrival_km`` (K,) (range at departure and on arrival, before charging),
    ``load_before`` / ``load_after`` (K,) (packages aboard at departure, and after arrival: one delivered,
    or refilled at the depot).

    Tasks at the end: ``task_claim_h`` (N,) (when claimed, NaN if never), ``task_arrival_h`` (N,) (NaN if
    never reached), ``task_outcome`` (N,) (the core's UNRESOLVED / SUCCESS / LATE / MISSED).
    ``end_h``: the instant the episode ended; ``n_success``; ``completion`` = ``n_success / N``.
    """

    instance_seed: int
    depot_xy_km: np.ndarray
    task_xy_km: np.ndarray
    deadline_h: np.ndarray
    talents: np.ndarray
    charge_time_h: float
    area_km: float
    time_h: np.ndarray
    decider: np.ndarray
    action: np.ndarray
    uav_xy_km: np.ndarray
    uav_dest: np.ndarray
    uav_dest_xy_km: np.ndarray
    uav_arrive_h: np.ndarray
    uav_free_h: np.ndarray
    uav_range_km: np.ndarray
    uav_capacity: np.ndarray
    uav_at_depot: np.ndarray
    uav_charging: np.ndarray
    task_state: np.ndarray
    completion_rate: np.ndarray
    depart_xy_km: np.ndarray
    dest_xy_km: np.ndarray
    arrive_h: np.ndarray
    free_after_h: np.ndarray
    range_before_km: np.ndarray
    range_arrival_km: np.ndarray
    load_before: np.ndarray
    load_after: np.ndarray
    task_claim_h: np.ndarray
    task_arrival_h: np.ndarray
    task_outcome: np.ndarray
    end_h: float
    n_success: int

    @property
    def n_tasks(self) -> int:
        return int(self.task_xy_km.shape[0])

    @property
    def n_uavs(self) -> int:
        return int(self.uav_xy_km.shape[1])

    @property
    def n_decisions(self) -> int:
        return int(self.time_h.shape[0])

    @property
    def completion(self) -> float:
        return self.n_success / self.n_tasks

    @property
    def last_h(self) -> float:
        """The last clock time worth showing: the episode's end, or the last landing if later (a UAV flying
        home when the last task is resolved)."""
        return float(max(self.end_h, self.arrive_h.max(initial=0.0)))


def _core_task_state(core: BatchedMRTAFlood) -> np.ndarray:
    outcome = core.task_outcome[0]
    state = np.where(core.task_claimed[0], CLAIMED, OPEN).astype(np.int8)
    state[outcome == SUCCESS] = SERVED
    state[outcome == LATE] = LATE_ARRIVAL
    state[outcome == MISSED] = EXPIRED
    return state


def record_episode(act: Actor, spec: EnvSpec, talents, instance_seed: int) -> EpisodeRecording:
    """Play instance ``instance_seed`` with ``act`` (``act(core) -> actions (1,)``, as evaluation policies
    are called) and team ``talents`` (3,) = (range km, speed km/h, capacity); see :class:`EpisodeRecording`.

    A forbidden action raises ``ValueError`` (the core's message). An instance where no UAV can reach any
    task records no decision (K = 0).
    """
    talents = check_talents(np.asarray(talents, dtype=float))
    if talents.shape != (3,):
        raise InputError(f"talents must be (range_km, speed_kmh, capacity), got shape {talents.shape}")
    core = BatchedMRTAFlood(spec, 1)
    core.reset(np.array([instance_seed], dtype=np.int64), talents)
    inst = core.instances[0]
    n, r_count = spec.n_tasks, spec.n_uavs
    speed, capacity = float(talents[1]), int(talents[2])
    depot = inst.depot_xy_km.copy()
    rows: dict[str, list] = {key: [] for key in (
        "time_h", "decider", "action", "uav_xy_km", "uav_dest", "uav_dest_xy_km", "uav_arrive_h", "uav_free_h",
        "uav_range_km", "uav_capacity", "uav_at_depot", "uav_charging", "task_state", "completion_rate",
        "depart_xy_km", "dest_xy_km", "arrive_h", "free_after_h", "range_before_km", "range_arrival_km",
        "load_before", "load_after")}
    claim_h = np.full(n, np.nan)
    # each UAV's current leg: departure point and time, arrival time, free time, destination (0 depot)
    leg_from = np.repeat(depot[None, :], r_count, axis=0)
    leg_depart = np.zeros(r_count)
    leg_arrive = np.zeros(r_count)
    leg_free = np.zeros(r_count)
    leg_dest = np.zeros(r_count, dtype=np.int64)
    while not core.done[0]:
        if core.no_decision[0]:  # nothing reachable: the only decision is the no-op that ends the episode
            core.step(np.zeros(1, dtype=np.int64))
            break
        t, r = float(core.time_h[0]), int(core.decider[0])
        dest_xy = core.uav_xy_km[0].copy()
        span = leg_arrive - leg_depart
        fraction = np.where(span > 0, np.clip((t - leg_depart) / np.where(span > 0, span, 1.0), 0.0, 1.0), 1.0)
        here = leg_from + fraction[:, None] * (dest_xy - leg_from)
        at_depot = core.uav_at_depot[0].copy()
        rows["time_h"].append(t)
        rows["decider"].append(r)
        rows["uav_xy_km"].append(here)
        rows["uav_dest"].append(core.uav_dest[0].copy())
        rows["uav_dest_xy_km"].append(dest_xy)
        rows["uav_arrive_h"].append(leg_arrive.copy())
        rows["uav_free_h"].append(core.uav_free_h[0].copy())
        rows["uav_range_km"].append(core.uav_range_km[0].copy())
        rows["uav_capacity"].append(core.uav_capacity[0].copy())
        rows["uav_at_depot"].append(at_depot)
        rows["uav_charging"].append(at_depot & (leg_dest == 0) & (leg_arrive <= t) & (t < leg_free))
        rows["task_state"].append(_core_task_state(core))
        rows["completion_rate"].append(float(core.n_success[0]) / n)
        start = core.uav_xy_km[0, r].copy()
        range_before, load_before = float(core.uav_range_km[0, r]), int(core.uav_capacity[0, r])
        actions = np.asarray(act(core)).reshape(-1)
        a = int(actions[0])
        core.step(actions)  # raises ValueError on a forbidden action
        target = depot if a == 0 else inst.task_xy_km[a - 1]
        dx, dy = float(target[0] - start[0]), float(target[1] - start[1])
        distance = float(np.sqrt(dx * dx + dy * dy))  # the kernel's arithmetic: equal arrival times
        arrive = t + distance / speed
        free = float(core.uav_free_h[0, r])
        if a > 0:
            claim_h[a - 1] = t
            load_after = load_before - 1
        else:
            load_after = capacity
        rows["action"].append(a)
        rows["depart_xy_km"].append(start)
        rows["dest_xy_km"].append(np.asarray(target, dtype=float).copy())
        rows["arrive_h"].append(arrive)
        rows["free_after_h"].append(free)
        rows["range_before_km"].append(range_before)
        rows["range_arrival_km"].append(max(range_before - distance, 0.0))
        rows["load_before"].append(load_before)
        rows["load_after"].append(load_after)
        leg_from[r], leg_depart[r], leg_arrive[r], leg_free[r], leg_dest[r] = start, t, arrive, free, a
    retired = core.uav_retired[0]
    free_now = core.uav_free_h[0]
    # the kernel ends an episode at the next decider's free time, or (every UAV retired) at the last retirement
    end_h = float(free_now[~retired].min()) if (~retired).any() else float(free_now.max())
    k_shapes = {"uav_xy_km": (0, r_count, 2), "uav_dest_xy_km": (0, r_count, 2), "depart_xy_km": (0, 2),
                "dest_xy_km": (0, 2), "task_state": (0, n)}
    dtypes = {"decider": np.int64, "action": np.int64, "uav_dest": np.int64, "uav_capacity": np.int64,
              "uav_at_depot": bool, "uav_charging": bool, "task_state": np.int8, "load_before": np.int64,
              "load_after": np.int64}
    arrays = {}
    for key, values in rows.items():
        shape = k_shapes.get(key, (0, r_count) if key.startswith("uav_") else (0,))
        dtype = dtypes.get(key, float)
        arrays[key] = np.array(values, dtype=dtype) if values else np.zeros(shape, dtype=dtype)
    return EpisodeRecording(
        instance_seed=int(instance_seed), depot_xy_km=depot, task_xy_km=inst.task_xy_km.copy(),
        deadline_h=inst.deadline_h.copy(), talents=talents.copy(), charge_time_h=float(spec.charge_time_h),
        area_km=float(spec.instance.area_km), **arrays, task_claim_h=claim_h,
        task_arrival_h=core.task_arrival_h[0].copy(), task_outcome=core.task_outcome[0].copy(), end_h=end_h,
        n_success=int(core.n_success[0]),
    )


# ------------------------------------------------------------------------------------------------ interpolation
@dataclass(frozen=True)
class FrameState:
    """The episode at F clock times (km, h). ``time_h`` (F,); per UAV (F, R): ``uav_xy_km`` (F, R, 2),
    ``uav_target_xy_km`` (F, R, 2) (the destination while flying, else the position), ``uav_flying``,
    ``uav_at_depot``, ``uav_charging`` (bool), ``uav_range_km`` (falls along a leg at 1 km per km flown,
    rises linearly while charging), ``uav_load`` (packages aboard; one leaves on arrival at its task);
    per task (F, N): ``task_state`` (:data:`TASK_STATES` codes; an unclaimed task is missed from its
    deadline on), ``minutes_left`` (to the deadline, >= 0); ``n_served`` (F,) tasks served on time,
    ``completion_rate`` (F,) = ``n_served / N``."""

    time_h: np.ndarray
    uav_xy_km: np.ndarray
    uav_target_xy_km: np.ndarray
    uav_flying: np.ndarray
    uav_at_depot: np.ndarray
    uav_charging: np.ndarray
    uav_range_km: np.ndarray
    uav_load: np.ndarray
    task_state: np.ndarray
    minutes_left: np.ndarray
    n_served: np.ndarray
    completion_rate: np.ndarray


def frame_times(recording: EpisodeRecording, n_frames: int) -> np.ndarray:
    """``n_frames`` (>= 2) evenly spaced clock times (h), from 0 to :attr:`EpisodeRecording.last_h`."""
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or not 2 <= n_frames <= MAX_FRAMES:
        raise InputError(f"n_frames must be an integer in [2, {MAX_FRAMES}], got {n_frames!r}")
    return np.linspace(0.0, recording.last_h, int(n_frames))


def interpolate(recording: EpisodeRecording, times) -> FrameState:
    """The state at clock ``times`` (h, shape (F,)); see :class:`FrameState`. Before its first decision a
    UAV is at the depot, full; after its last leg it stays where that leg ended."""
    rec = recording
    times = np.atleast_1d(np.asarray(times, dtype=float))
    f, r_count, n = times.shape[0], rec.n_uavs, rec.n_tasks
    full_range, speed, capacity = float(rec.talents[0]), float(rec.talents[1]), int(rec.talents[2])
    xy = np.broadcast_to(rec.depot_xy_km, (f, r_count, 2)).copy()
    target = xy.copy()
    flying = np.zeros((f, r_count), dtype=bool)
    at_depot = np.ones((f, r_count), dtype=bool)
    charging = np.zeros((f, r_count), dtype=bool)
    range_km = np.full((f, r_count), full_range)
    load = np.full((f, r_count), capacity, dtype=np.int64)
    for u in range(r_count):
        legs = np.flatnonzero(rec.decider == u)
        if legs.size == 0:
            continue
        current = np.searchsorted(rec.time_h[legs], times, side="right") - 1  # last leg begun by t
        started = current >= 0
        k = legs[np.maximum(current, 0)]
        depart, arrive = rec.time_h[k], rec.arrive_h[k]
        span = arrive - depart
        fraction = np.where(span > 0, np.clip((times - depart) / np.where(span > 0, span, 1.0), 0.0, 1.0), 1.0)
        on_leg = rec.depart_xy_km[k] + fraction[:, None] * (rec.dest_xy_km[k] - rec.depart_xy_km[k])
        in_flight = started & (times < arrive)
        to_depot = rec.action[k] == 0
        free = rec.free_after_h[k]
        charge_span = free - arrive
        charge_fraction = np.where(charge_span > 0, np.clip((times - arrive) / np.where(charge_span > 0, charge_span,
                                                                                       1.0), 0.0, 1.0), 1.0)
        leg_range = np.where(
            in_flight, np.maximum(rec.range_before_km[k] - (times - depart) * speed, rec.range_arrival_km[k]),
            np.where(to_depot, rec.range_arrival_km[k] + charge_fraction * (full_range - rec.range_arrival_km[k]),
                     rec.range_arrival_km[k]))
        xy[started, u] = on_leg[started]
        target[started, u] = np.where(in_flight[started, None], rec.dest_xy_km[k][started], on_leg[started])
        flying[:, u] = in_flight
        at_depot[started, u] = (to_depot & ~in_flight)[started]
        charging[:, u] = started & to_depot & ~in_flight & (times < free)
        range_km[started, u] = leg_range[started]
        load[started, u] = np.where(in_flight, rec.load_before[k], rec.load_after[k])[started]
    t = times[:, None]
    arrived = rec.task_arrival_h[None, :] <= t  # NaN compares False
    claimed = rec.task_claim_h[None, :] <= t
    state = np.full((f, n), OPEN, dtype=np.int8)
    state[np.isnan(rec.task_claim_h)[None, :] & (rec.deadline_h[None, :] < t)] = EXPIRED
    state[claimed & ~arrived] = CLAIMED
    state[arrived & (rec.task_outcome == SUCCESS)[None, :]] = SERVED
    state[arrived & (rec.task_outcome == LATE)[None, :]] = LATE_ARRIVAL
    served = (state == SERVED).sum(axis=1)
    minutes_left = np.maximum(rec.deadline_h[None, :] - t, 0.0) * 60.0
    return FrameState(times, xy, target, flying, at_depot, charging, range_km, load, state, minutes_left, served,
                      served / n)


# ------------------------------------------------------------------------------------------------ policies
def episode_instance_seed(seed: int, scale: Scale) -> int:
    """The instance ``codesign render --seed N`` shows: the first evaluation episode of a run with master
    seed N at this task count, on the dev split (``episode_seeds(N, n_tasks, episodes, "dev")[0]`` for any number
    of episodes)."""
    return int(episode_seeds(int(seed), scale.n_tasks, 1, "dev")[0])


def make_actor(policy: str, spec: EnvSpec, talents, instance_seed: int, *, seed: int = 0,
               planner: PlannerConfig = PlannerConfig()) -> tuple[Actor, np.ndarray, str]:
    """``(act, talents, label)`` for ``policy`` as the evaluation harness builds it
    (:func:`codesign_core.evaluation.policies.build_actor`): a heuristic name (``nearest``, ``edf``,
    ``feas-rnd``, seeded by ``seed``), ``ortools`` (planned for instance ``instance_seed`` with
    ``planner``), or a trained checkpoint or training folder, which flies its own talents (``talents`` is
    then ignored and may be None). ``label`` is the evaluation table's."""
    from codesign_core.evaluation.policies import build_actor, resolve_policy

    resolved = resolve_policy(str(policy), fingerprint=False)
    if isinstance(talents, str):
        talents = parse_talents(talents)
    instances = generate_instances(np.array([instance_seed], dtype=np.int64), spec.instance) \
        if resolved.kind == "planner" else []
    actor = build_actor(resolved, spec, talents, instances, seed=seed, planner=planner)
    return actor.act, actor.talents, resolved.label


def play_episode(policy: str, talents, scale: Scale, instance_seed: int, seed: int, allow_late_arrivals: bool,
                 planner: PlannerConfig) -> tuple[EpisodeRecording, str]:
    """Play instance ``instance_seed`` at ``scale`` with ``policy`` (:func:`make_actor`; ``seed`` seeds a random
    policy as the evaluation harness does); returns the recording and the policy's label."""
    from codesign_core.evaluation.harness import policy_seed

    spec = EnvSpec(InstanceSpec(scale.n_tasks, scale.n_uavs), allow_late_arrivals=allow_late_arrivals)
    act, team, label = make_actor(policy, spec, talents, instance_seed, seed=policy_seed(seed, scale, 0),
                                  planner=planner)
    return record_episode(act, spec, team, instance_seed), label


