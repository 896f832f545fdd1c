"""Behaviour-cloning warm start (codesign_core/learning/imitation.py): demonstrations, cloning, the training option."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from codesign_core.env.codesign_vec_env import TalentVecEnv
from codesign_core.env.core import EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.learning.imitation import clone_behaviour, collect_demonstrations, episode_minibatches
from tests.helpers import BOUNDARY, make_model

SPEC = EnvSpec(InstanceSpec(12, 2))
TALENTS = (9.4, 33.0, 3)


@pytest.mark.parametrize("timing", ["episode_end", "per_success"])
def test_demonstrations_hold_complete_expert_episodes_and_their_returns_to_go(timing):
    env = TalentVecEnv(EnvSpec(InstanceSpec(12, 2), reward_timing=timing), 8, boundary=BOUNDARY, seed=1)
    demos = collect_demonstrations(env, 400, seed=2)
    ids = demos.observations["episode_id"][:, 0]
    design = demos.observations["first_decision"][:, 0] > 0
    assert demos.episodes == np.unique(ids).size > 0 and len(demos) >= 400 - 8 * 12
    assert design.sum() == demos.episodes  # one design step per kept episode: only whole episodes
    assert (demos.actions[design, 0] == 0).all()  # the design step's task part is the no-op
    y = demos.actions[design, 1:]
    assert ((y >= 0) & (y <= 1)).all() and y.std(axis=0).min() > 0.1  # talents spread over the boundary
    # every expert task is allowed by the observation's mask
    rows = np.arange(len(demos))
    assert demos.observations["mask"][rows, demos.actions[:, 0].astype(int)].all()
    # gamma = 1: the return-to-go at a design step is the whole episode's return, 10 x its completion
    assert np.isclose(demos.returns[design].mean() / 10.0, demos.expert_completion)
    if timing == "episode_end":  # nothing is paid before the end: every decision's return-to-go is the same
        for episode in np.unique(ids)[:5]:
            assert np.ptp(demos.returns[ids == episode]) == 0
    else:  # paid along the way: the return-to-go falls within an episode
        assert any(np.ptp(demos.returns[ids == episode]) > 0 for episode in np.unique(ids))


def test_minibatches_hold_whole_episodes_and_every_row_once():
    ids = np.repeat(np.arange(10), np.arange(1, 11))
    batches = episode_minibatches(ids, 7, np.random.default_rng(0))
    assert np.array_equal(np.sort(np.concatenate(batches)), np.arange(ids.size))
    for batch in batches:
        for episode in np.unique(ids[batch]):
            assert (ids[batch] == episode).sum() == (ids == episode).sum()


def test_cloning_teaches_the_policy_the_experts_choices():
    """Before cloning, the policy picks the expert's task about as often as chance; after, mostly."""
    torch.manual_seed(0)
    model = make_model(codesign=False)
    env = TalentVecEnv(SPEC, 16, pinned_talents=TALENTS, seed=3)
    demos = collect_demonstrations(env, 3000, seed=4)
    before = clone_behaviour(model.policy, demos, epochs=1, batch_size=256, learning_rate=0.0)
    after = clone_behaviour(model.policy, demos, epochs=15, batch_size=256, learning_rate=3e-3)
    assert before["task_accuracy"] < 0.5 < after["task_accuracy"]
    assert after["cross_entropy"] < before["cross_entropy"] and after["value_loss"] < before["value_loss"]
    assert not any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.policy.net.talents.parameters())


def test_training_with_a_warm_start_records_it_and_does_not_redo_it_on_resume(tmp_path):
    from codesign_core.config import resolve_config
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated(
        {"ppo": {"total_decisions": 2 * 512}, "imitation": {"decisions": 1024, "epochs": 2}})
    out = tmp_path / "warm"
    train(settings, out, boundary=BOUNDARY, seed=1)
    record = json.loads((out / "imitation.json").read_text())
    assert record["decisions"] > 0 and record["episodes"] > 0 and 0 < record["task_accuracy"] <= 1
    assert 0 < record["expert_completion"] <= 1
    stamp = (out / "imitation.json").stat().st_mtime_ns
    history = train(settings.updated({"ppo": {"total_decisions": 3 * 512}}), out, boundary=BOUNDARY, seed=1)
    assert history["update"].tolist() == [1, 2, 3]
    assert (out / "imitation.json").stat().st_mtime_ns == stamp  # resumed from the checkpoint, no second cloning


def test_the_ortools_teacher_replays_plans_at_least_as_good_as_nearest_feasible_on_the_same_instances():
    """With one env the instance stream does not depend on the teacher, so both play the same episodes; the
    planner never serves fewer tasks than nearest-feasible on an instance (its seed), and here serves more."""
    from codesign_core.learning.imitation import make_teacher

    spec = EnvSpec(InstanceSpec(20, 2))
    per_episode = {}
    for name in ("nearest", "ortools"):
        env = TalentVecEnv(spec, 1, pinned_talents=(6.0, 30.0, 3), seed=5)
        demos = collect_demonstrations(env, 200, seed=6, teacher=make_teacher(name, 1, 30))
        rows = demos.observations["mask"]
        assert rows[np.arange(len(demos)), demos.actions[:, 0].astype(int)].all()  # allowed by the mask
        ids = demos.observations["episode_id"][:, 0]
        per_episode[name] = np.array([demos.returns[ids == episode][0] for episode in np.unique(ids)])
    n = min(per_episode["nearest"].size, per_episode["ortools"].size)
    assert n >= 5
    assert (per_episode["ortools"][:n] >= per_episode["nearest"][:n]).all()
    assert per_episode["ortools"][:n].sum() > per_episode["nearest"][:n].sum()


def test_an_unknown_teacher_is_refused():
    from codesign_core.learning.imitation import make_teacher

    with pytest.raises(ValueError, match="unknown imitation teacher"):
        make_teacher("oracle", 4)
