"""MRTA-Flood environment (docs/design.md §5): API, checkers, rules, invariants, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import codesign_core  # noqa: F401  (registers MRTAFlood-v0)
from codesign_core.env.core import LATE, MISSED, SUCCESS, BatchedMRTAFlood, EnvSpec
from codesign_core.env.gym_env import MRTAFloodEnv
from codesign_core.env.instance import InstanceSpec, apply_square_symmetry, generate_instances
from codesign_core.env.vec_env import MRTAFloodVecEnv
from codesign_core.evaluation.heuristics import make_heuristic

MID = {"range_km": 9.4, "speed_kmh": 33.0, "capacity": 3}
SCALES = [(50, 5), (100, 10), (150, 15), (20, 1)]


def make_core(n_tasks=50, n_uavs=5, batch=8, late=False) -> BatchedMRTAFlood:
    return BatchedMRTAFlood(EnvSpec(InstanceSpec(n_tasks, n_uavs), allow_late_arrivals=late), batch)


def run_to_end(core: BatchedMRTAFlood, policy, check=True) -> np.ndarray:
    """Play every episode of ``core`` to its end; returns the final rewards (B,)."""
    rewards = np.zeros(core.batch_size)
    while not core.done.all():
        actions = policy(core)
        assert core.mask[np.arange(core.batch_size), actions][~core.done].all(), "policy chose a masked action"
        reward, terminated, _ = core.step(actions)
        rewards[terminated] = reward[terminated]
        if check:
            core.check_invariants()
    return rewards


# ------------------------------------------------------------------ API and checkers
def test_make_exposes_instance_mask_and_final_info():
    env = gym.make("MRTAFlood-v0", n_tasks=50, n_uavs=5, talents={"range_km": 10.0, "speed_kmh": 23.0, "capacity": 4})
    obs, _ = env.reset(seed=1)
    assert env.action_space == gym.spaces.Discrete(51) and obs["mask"].shape == (51,)
    assert obs["mask"][0] == 0, "the depot is not allowed while at the depot"
    inst = env.unwrapped.instance
    assert inst.task_xy_km.shape == (50, 2) and inst.depot_xy_km.shape == (2,) and inst.deadline_h.shape == (50,)
    terminated, rng = False, np.random.default_rng(0)
    while not terminated:
        obs, reward, terminated, _truncated, info = env.step(rng.choice(np.flatnonzero(obs["mask"])))
    assert {"n_success", "n_tasks", "completion_rate"} <= set(info)
    assert reward == pytest.approx(10 * info["n_success"] / 50) and info["completion_rate"] == info["n_success"] / 50


@pytest.mark.parametrize("n_tasks,n_uavs", [(10, 2), (8, 1)])
def test_gymnasium_and_sb3_checkers_pass(n_tasks, n_uavs):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = MRTAFloodEnv(n_tasks=n_tasks, n_uavs=n_uavs, talents=MID, invalid_action="terminate")
    gym_check(env, skip_render_check=True)
    with pytest.warns(UserWarning):  # SB3 recommends flat observations; the policy handles the graph
        sb3_check(env)


def test_the_registered_env_passes_gymnasiums_checker_as_made():
    """``gymnasium.make`` gives the mode the checkers expect: a random forbidden action ends the episode."""
    from gymnasium.utils.env_checker import check_env as gym_check

    env = gym.make("MRTAFlood-v0", talents=MID)
    gym_check(env.unwrapped, skip_render_check=True)
    env.reset(seed=3)
    forbidden = int(np.flatnonzero(env.unwrapped.action_masks() == 0)[0])
    _, _, terminated, _, info = env.step(forbidden)
    assert terminated and info["invalid_action"]
    with pytest.raises(ValueError):
        strict = gym.make("MRTAFlood-v0", talents=MID, invalid_action="raise")
        strict.reset(seed=3)
        strict.step(forbidden)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_tasks": 0}, {"n_uavs": -1}, {"n_tasks": 2.5}, {"talents": None},
        {"talents": {"range_km": -1, "speed_kmh": 20, "capacity": 3}},
        {"talents": {"range_km": 9, "speed_kmh": 0, "capacity": 3}},
        {"talents": {"range_km": 9, "speed_kmh": 20, "capacity": 2.5}},
        {"talents": {"range_km": 9, "speed_kmh": 20}}, {"talents": (9, "fast", 3)},
        {"invalid_action": "ignore"}, {"area_km": 0}, {"deadline_h": (2.0, 1.0)},
    ],
)
def test_bad_constructor_arguments_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        MRTAFloodEnv(**{"n_tasks": 10, "n_uavs": 2, "talents": MID, **kwargs})


def test_forbidden_action_raises_by_default_and_terminates_on_request():
    env = MRTAFloodEnv(n_tasks=10, n_uavs=2, talents=MID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not allowed"):
        env.step(0)  # depot while at the depot
    with pytest.raises(ValueError):
        env.step(11)
    env = MRTAFloodEnv(n_tasks=10, n_uavs=2, talents=MID, invalid_action="terminate")
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(int(np.flatnonzero(obs["mask"])[0]))
    assert not terminated
    obs, reward, terminated, _, info = env.step(99)
    assert terminated and info["invalid_action"] and reward == 10 * info["n_success"] / 10


# ------------------------------------------------------------------ rules
def test_depot_visit_recharges_linearly_and_refills():
    core = make_core(batch=1)
    core.reset([3], (9.4, 33.0, 3))
    r = core.decider[0]
    task = int(np.flatnonzero(core.mask[0, 1:])[0])
    core.step(np.array([task + 1]))
    # drive the same UAV home when it decides next
    while core.decider[0] != r:
        core.step(make_heuristic("nearest")(core))
    t, here = core.time_h[0], core.uav_xy_km[0, r].copy()
    leg = np.linalg.norm(core.instances.depot_xy_km[0] - here)
    remaining = core.uav_range_km[0, r] - leg
    core.step(np.array([0]))
    expected = t + leg / 33.0 + (50 / 60) * (1 - remaining / 9.4)
    assert core.uav_free_h[0, r] == pytest.approx(expected)
    assert core.uav_range_km[0, r] == 9.4 and core.uav_capacity[0, r] == 3


def test_late_arrivals_fail_when_allowed():
    slow = (30.0, 0.05, 5)  # 50 m/h: no task is reachable by its deadline
    strict = make_core(batch=1)
    strict.reset([0], slow)
    assert strict.reachability_bound()[0] == 0
    assert strict.no_decision[0], "nothing is reachable in time: no decision to make"
    late = make_core(batch=1, late=True)
    late.reset([0], slow)
    rewards = run_to_end(late, make_heuristic("nearest"))
    assert rewards[0] == 0 and (late.task_outcome[0] == LATE).any()
    assert set(np.unique(late.task_outcome[0])) <= {LATE, MISSED}


def test_episode_without_reachable_task_has_a_single_no_op():
    env = MRTAFloodEnv(n_tasks=10, n_uavs=2, talents={"range_km": 0.1, "speed_kmh": 30, "capacity": 2})
    obs, _ = env.reset(seed=0)
    assert obs["mask"].tolist() == [1] + [0] * 10
    _, reward, terminated, _, info = env.step(0)
    assert terminated and reward == 0 and info["n_success"] == 0 and info["decisions"] == 0


def test_ties_go_to_the_lowest_uav_and_start_at_the_depot():
    core = make_core(batch=2)
    core.reset([0, 1], (9.4, 33.0, 3))
    assert (core.decider == 0).all() and (core.time_h == 0).all() and core.first_decision.all()
    core.step(make_heuristic("edf")(core))
    assert (core.decider == 1).all() and (core.time_h == 0).all() and not core.first_decision.any()


# ------------------------------------------------------------------ invariants (property tests)
@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**40),
    scale=st.sampled_from(SCALES),
    range_km=st.floats(2.0, 30.0),
    speed=st.floats(10.0, 70.0),
    capacity=st.integers(1, 12),
    policy=st.sampled_from(["feas-rnd", "edf", "nearest"]),
    late=st.booleans(),
)
def test_invariants_hold_over_random_episodes(seed, scale, range_km, speed, capacity, policy, late):
    core = make_core(*scale, batch=4, late=late)
    core.reset(seed + np.arange(4), (range_km, speed, capacity))
    rewards = run_to_end(core, make_heuristic(policy, seed))
    n_success = core.n_success
    np.testing.assert_allclose(rewards, 10 * n_success / scale[0])  # reward = 10 x successes / N_T
    assert (n_success <= core.reachability_bound()).all()
    served = np.isin(core.task_outcome, [SUCCESS, LATE])
    assert (served.sum(axis=1) <= core.decisions).all()
    assert (core.task_outcome != 0).all(), "an ended episode leaves every task completed or missed"


def test_same_seed_gives_the_same_episode():
    def play(seed):
        core = make_core(batch=6)
        core.reset(np.arange(6) + 100, (9.4, 33.0, 3))
        policy, trace = make_heuristic("feas-rnd", seed), []
        while not core.done.all():
            actions = policy(core)
            trace.append((actions.copy(), core.mask.copy(), core.time_h.copy()))
            core.step(actions)
        return trace, core.task_outcome.copy()

    (a, oa), (b, ob) = play(5), play(5)
    assert np.array_equal(oa, ob) and len(a) == len(b)
    assert all(np.array_equal(x, y) for step_a, step_b in zip(a, b) for x, y in zip(step_a, step_b))
    assert not np.array_equal(generate_instances([1]).task_xy_km, generate_instances([2]).task_xy_km)


def test_the_symmetries_of_the_square_keep_every_distance_and_nearest_feasibles_outcome():
    spec = InstanceSpec(30, 3)
    base = generate_instances(np.full(8, 11), spec)
    images = apply_square_symmetry(base, np.arange(8), spec.area_km)
    assert np.array_equal(images.task_xy_km[0], base.task_xy_km[0])  # 0 is the identity, bit for bit
    assert len({images.task_xy_km[k].tobytes() for k in range(8)}) == 8  # eight different images
    points = np.concatenate([images.depot_xy_km[:, None], images.task_xy_km], axis=1)  # (8, N + 1, 2)
    distances = np.linalg.norm(points[:, :, None] - points[:, None], axis=-1)
    np.testing.assert_allclose(distances, np.broadcast_to(distances[0], distances.shape), atol=1e-12)
    assert ((points >= 0) & (points <= spec.area_km)).all()
    core = BatchedMRTAFlood(EnvSpec(spec), 8)  # nearest-feasible reads only distances: one outcome for all
    core.reset(np.full(8, 11), (9.4, 33.0, 3), symmetries=np.arange(8))
    rule = make_heuristic("nearest")
    while not core.done.all():
        core.step(rule(core))
    assert (core.n_success == core.n_success[0]).all()
    with pytest.raises(ValueError, match="one symmetry in 0..7"):
        apply_square_symmetry(base, np.full(8, 8), spec.area_km)


@pytest.mark.parametrize("n_tasks,n_uavs", SCALES)
def test_batched_core_and_gym_env_agree_decision_for_decision(n_tasks, n_uavs):
    seeds = [11, 12, 13]
    core = make_core(n_tasks, n_uavs, batch=3)
    core.reset(seeds, (9.4, 33.0, 3))
    policy, masks, actions = make_heuristic("feas-rnd", 1), [], []
    while not core.done.all():
        act = policy(core)
        masks.append(core.mask.copy())
        actions.append(act)
        core.step(act)
    for i, seed in enumerate(seeds):
        env = MRTAFloodEnv(n_tasks=n_tasks, n_uavs=n_uavs, talents=(9.4, 33.0, 3))
        obs, _ = env.reset(seed=seed)
        terminated = False
        for mask, act in zip(masks, actions):
            if terminated:
                break
            assert np.array_equal(obs["mask"].astype(bool), mask[i])
            obs, _reward, terminated, _, info = env.step(act[i])
        assert terminated and info["n_success"] == core.n_success[i]


@pytest.mark.parametrize("n_tasks,n_uavs", SCALES)
@pytest.mark.parametrize("late", [False, True])
@pytest.mark.parametrize("adjacency", [False, True])
def test_random_rollout_through_every_variant(n_tasks, n_uavs, late, adjacency):
    env = gym.make("MRTAFlood-v0", n_tasks=n_tasks, n_uavs=n_uavs, talents=MID, allow_late_arrivals=late,
                   include_adjacency=adjacency)
    rng = np.random.default_rng(n_tasks)
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        assert ("adjacency" in obs) == adjacency
        for _ in range(10 * n_tasks):
            assert env.observation_space.contains(obs)
            obs, _reward, terminated, truncated, info = env.step(rng.choice(np.flatnonzero(obs["mask"])))
            if terminated:
                break
        assert terminated and 0.0 <= info["completion_rate"] <= 1.0 and not truncated


def test_vec_env_auto_resets_with_terminal_observation():
    vec = MRTAFloodVecEnv(EnvSpec(InstanceSpec(20, 2)), 4, (9.4, 33.0, 3), seed=0)
    obs = vec.reset()
    assert obs["mask"].shape == (4, 21)
    rng, finished = np.random.default_rng(0), 0
    for _ in range(200):
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in obs["mask"]])
        obs, rewards, dones, infos = vec.step(actions)
        for i in np.flatnonzero(dones):
            finished += 1
            assert "terminal_observation" in infos[i] and rewards[i] == pytest.approx(10 * infos[i]["n_success"] / 20)
            assert obs["first_decision"][i, 0] == 1  # the next episode already started
    assert finished > 10


@pytest.mark.parametrize("codesign", [True, False])
def test_vec_env_state_restores_the_episodes_in_flight(codesign):
    """``get_state`` / ``set_state`` (exact resume of training): an env given another env's state steps on
    exactly as that one does, through episode ends and restarts; a state that does not fit changes nothing."""
    from codesign_core.env.codesign_vec_env import TalentVecEnv
    from tests.helpers import BOUNDARY

    spec = EnvSpec(InstanceSpec(12, 2))
    talents = {"boundary": BOUNDARY} if codesign else {"pinned_talents": (9.4, 33.0, 3)}

    def play(env, obs, rng, steps):
        out = []
        for _ in range(steps):
            tasks = [rng.choice(np.flatnonzero(m)) for m in obs["mask"]]
            obs, rewards, dones, infos = env.step(np.column_stack([tasks, rng.uniform(size=(3, 2))]))
            out.append((obs, rewards, dones, [info.get("n_success") for info in infos]))
        return obs, out

    env = TalentVecEnv(spec, 3, seed=4, **talents)
    obs, _ = play(env, env.reset(), np.random.default_rng(0), 9)
    state = env.get_state()
    _, expected = play(env, obs, np.random.default_rng(1), 60)
    other = TalentVecEnv(spec, 3, seed=99, **talents)
    other.reset()
    other.set_state(state)
    _, replayed = play(other, obs, np.random.default_rng(1), 60)
    assert sum(int(d.sum()) for _, _, d, _ in expected) > 3  # episodes ended and restarted on the way
    for (o1, r1, d1, s1), (o2, r2, d2, s2) in zip(expected, replayed):
        assert o1.keys() == o2.keys() and all(np.array_equal(o1[k], o2[k]) for k in o1)
        assert np.array_equal(r1, r2) and np.array_equal(d1, d2) and s1 == s2
    smaller = TalentVecEnv(spec, 2, seed=5, **talents)
    before = smaller.reset()
    with pytest.raises(ValueError, match="does not fit"):
        smaller.set_state(state)
    after = smaller._observe()
    assert all(np.array_equal(before[k], after[k]) for k in before)


def test_reward_per_success_pays_the_same_return_earlier():
    """reward_timing='per_success': 10/N_T at each success, summing to the episode-end reward, on the same
    episodes (the rules do not change); the default pays everything at the end."""
    nearest = make_heuristic("nearest")
    cores = {timing: BatchedMRTAFlood(EnvSpec(InstanceSpec(30, 3), reward_timing=timing), 6)
             for timing in ("episode_end", "per_success")}
    returns, paid_before_end = {}, {}
    for timing, core in cores.items():
        core.reset(np.arange(6), np.array([9.4, 33.0, 3.0]))
        total, early = np.zeros(6), np.zeros(6)
        while not core.done.all():
            running = ~core.done
            reward, terminated, _ = core.step(nearest(core))
            total += reward
            early += np.where(running & ~terminated, reward, 0.0)
        returns[timing], paid_before_end[timing] = total, early
    np.testing.assert_allclose(returns["per_success"], returns["episode_end"])
    np.testing.assert_allclose(returns["episode_end"], 10.0 * cores["episode_end"].n_success / 30)
    assert (paid_before_end["episode_end"] == 0).all() and (paid_before_end["per_success"] > 0).all()
    with pytest.raises(ValueError, match="reward_timing"):
        EnvSpec(InstanceSpec(30, 3), reward_timing="sometimes")
