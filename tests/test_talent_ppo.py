"""Talent-infused PPO pieces (docs/design.md §7): design step, hybrid distribution, SB3 policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import EnvSpec
from codesign_core.env.instance import InstanceSpec
from tests.helpers import BOUNDARY, make_model


def test_rollout_log_probs_equal_re_evaluated_ones_before_an_update():
    torch.manual_seed(0)
    model = make_model()
    _, callback = model._setup_learn(total_timesteps=model.n_steps * model.n_envs, callback=None)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    for data in model.rollout_buffer.get(batch_size=None):
        with torch.no_grad():
            _, log_prob, _ = model.policy.evaluate_actions(data.observations, data.actions)
        torch.testing.assert_close(log_prob, data.old_log_prob, rtol=1e-5, atol=1e-5)  # PPO ratio = 1
        design = data.observations["first_decision"][:, 0] > 0
        assert design.any() and (~design).any()


@pytest.mark.parametrize("codesign", [True, False])
def test_rollout_log_probs_equal_re_evaluated_ones_after_updates(codesign):
    """PPO stays on-policy: episodes running across ``train()`` are re-encoded with the new parameters, so
    every stored log-prob equals the one PPO's first epoch re-evaluates (gradient path, before its step)."""
    torch.manual_seed(0)
    model = make_model(codesign=codesign)
    _, callback = model._setup_learn(total_timesteps=4 * model.n_steps * model.n_envs, callback=None)
    previous: set[float] = set()
    for update in range(4):
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
        ids = set(model.rollout_buffer.observations["episode_id"].reshape(-1).tolist())
        assert update == 0 or ids & previous, "no episode ran across the update: nothing tested"
        previous = ids
        model.policy.set_training_mode(True)
        for data in model.rollout_buffer.get(batch_size=model.batch_size):
            _, log_prob, _ = model.policy.evaluate_actions(data.observations, data.actions)
            assert log_prob.requires_grad
            torch.testing.assert_close(log_prob.detach(), data.old_log_prob, rtol=0, atol=1e-5,
                                       msg=lambda m, k=update: f"after {k} updates: PPO ratio != 1\n{m}")
        model.train()


def test_policy_drops_cached_encodings_when_its_parameters_change():
    torch.manual_seed(0)
    model = make_model(codesign=False)  # task decisions from the first observation on
    policy = model.policy
    obs = {k: torch.as_tensor(v) for k, v in model.env.reset().items()}

    def rollout_and_fresh(actions):
        with torch.no_grad():  # the rollout path (cached encodings)
            cached = policy.evaluate_actions(obs, actions)[1]
        return cached, policy.evaluate_actions(obs, actions)[1].detach()  # gradient path (fresh encodings)

    with torch.no_grad():
        actions = policy(obs)[0]
    before, _ = rollout_and_fresh(actions)
    with torch.no_grad():
        for p in policy.net.encoder.parameters():  # an in-place change, as an optimizer step makes
            p.mul_(1.5)
    cached, fresh = rollout_and_fresh(actions)
    torch.testing.assert_close(cached, fresh, rtol=0, atol=1e-5)
    assert not torch.allclose(before, cached)
    policy.load_state_dict(make_model(codesign=False, seed=1).policy.state_dict())
    cached, fresh = rollout_and_fresh(actions)
    torch.testing.assert_close(cached, fresh, rtol=0, atol=1e-5)


def test_talents_are_constant_within_an_episode_and_decoded_from_y():
    env = TalentVecEnv(EnvSpec(InstanceSpec(12, 2)), 3, boundary=BOUNDARY, seed=1)
    obs = env.reset()
    rng = np.random.default_rng(0)
    assert (obs["first_decision"][:, 0] == 1).all() and (obs["mask"][:, 1:] == 0).all()
    y = rng.uniform(size=(3, 2))
    obs, _, dones, _ = env.step(np.column_stack([np.zeros(3), y]))
    expected = BOUNDARY.decode(y)
    np.testing.assert_allclose(env.core.talents[:, 0], expected["range_km"])
    np.testing.assert_allclose(env.core.talents[:, 2], expected["capacity"])
    team = env.core.talents.copy()
    for _ in range(200):
        tasks = [rng.choice(np.flatnonzero(m)) for m in obs["mask"]]
        obs, _, dones, infos = env.step(np.column_stack([tasks, rng.uniform(size=(3, 2))]))
        for i in range(3):
            if dones[i]:
                np.testing.assert_allclose(infos[i]["talents"], team[i])  # fixed for the whole episode
                team[i] = np.nan
            elif obs["first_decision"][i, 0] == 0 and not np.isnan(team[i]).any():
                np.testing.assert_allclose(env.core.talents[i], team[i])
        for i in np.flatnonzero(obs["first_decision"][:, 0] == 0):
            if np.isnan(team[i]).any():
                team[i] = env.core.talents[i]


def _talent_grad(model, design: bool) -> float:
    env = model.env
    obs = env.reset()
    if not design:
        obs, *_ = env.step(np.column_stack([np.zeros(env.num_envs), np.full((env.num_envs, 2), 0.5)]))
    tensors = {k: torch.as_tensor(v) for k, v in obs.items()}
    model.policy.zero_grad()
    _actions, _, log_prob = model.policy(tensors)
    log_prob.sum().backward()
    grads = [p.grad for p in model.policy.net.talents.parameters()]
    return sum(float(g.abs().sum()) for g in grads if g is not None)


def test_talent_parameters_learn_only_from_design_steps_by_default():
    torch.manual_seed(0)
    paper = make_model()
    assert _talent_grad(paper, design=True) > 0
    assert _talent_grad(paper, design=False) == 0.0
    authors = make_model(every=True)
    assert _talent_grad(authors, design=False) > 0  # the authors' code: every decision


def test_fixed_talent_policy_keeps_the_talent_network_out_of_training():
    model = make_model(codesign=False)
    optimized = {id(p) for group in model.policy.optimizer.param_groups for p in group["params"]}
    assert not any(id(p) in optimized for p in model.policy.net.talents.parameters())
    obs = model.env.reset()
    assert (obs["first_decision"] == 0).all() and obs["mask"][:, 1:].any()
    model.learn(model.n_steps * model.n_envs)
    np.testing.assert_allclose(model.env.core.talents[:, 0], 9.4)


def test_deterministic_mode_uses_gaussian_mean_and_argmax():
    torch.manual_seed(0)
    model = make_model()
    obs = {k: torch.as_tensor(v) for k, v in model.env.reset().items()}
    with torch.no_grad():
        actions = model.policy._predict(obs, deterministic=True)
    torch.testing.assert_close(actions[:, 1:3], model.policy.learned_talents_y().expand(4, -1))


@pytest.mark.parametrize("codesign", [True, False])
def test_smoke_training_runs(codesign):
    model = make_model(codesign=codesign)
    model.learn(2 * model.n_steps * model.n_envs)
    mean = model.policy.learned_talents_y()
    assert ((mean >= 0) & (mean <= 1)).all()


def test_episode_grouped_minibatches_and_cached_encodings_change_nothing():
    torch.manual_seed(0)
    model = make_model()
    _, callback = model._setup_learn(total_timesteps=model.n_steps * model.n_envs, callback=None)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
    batches = list(model.rollout_buffer.get(batch_size=40))
    ids = [set(b.observations["episode_id"][:, 0].tolist()) for b in batches]
    assert all(not (a & b) for i, a in enumerate(ids) for b in ids[i + 1:]), "an episode split across minibatches"
    assert sum(len(b.actions) for b in batches) == model.n_steps * model.n_envs
    data = batches[0]
    with torch.no_grad():
        grouped = model.policy.evaluate_actions(data.observations, data.actions)
        plain_obs = {k: v for k, v in data.observations.items() if k != "episode_id"}
        plain = model.policy.evaluate_actions(plain_obs, data.actions)
    for a, b in zip(grouped, plain):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
