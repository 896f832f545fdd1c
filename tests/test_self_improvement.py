"""Self-improvement after PPO (codesign_core/learning/self_improvement.py): best rollouts, their replay, the
cloning, and the training option's record and resume."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from codesign_core.config import TrainingConfig
from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.learning.checkpoint import MEASURED_KEYS
from codesign_core.learning.imitation import clone_behaviour
from codesign_core.learning.self_improvement import (
    best_rollouts,
    keep_planner_plans,
    planner_rollouts,
    replay_demonstrations,
    round_seeds,
    round_teams,
    self_improvement_round,
)
from codesign_core.learning.trained_policy import TrainedPolicy
from tests.helpers import BOUNDARY, make_model

SPEC = EnvSpec(InstanceSpec(12, 2))
TALENTS = np.array([9.4, 33.0, 3.0])
SEEDS = np.arange(100, 116)


@pytest.fixture(scope="module")
def played():
    """An untrained fixed-talent policy and its best of 6 rollouts on SEEDS."""
    torch.manual_seed(0)
    model = make_model(codesign=False)
    return model, best_rollouts(model.policy.net, SPEC, TALENTS, SEEDS, rollouts=6, seed=3)


def test_the_kept_rollout_is_never_worse_than_the_greedy_one_and_its_replay_reproduces_it(played):
    model, best = played
    assert (best.n_success >= best.greedy_success).all() and (best.n_success > best.greedy_success).any()
    # the greedy rollout is the policy's own arg-max play of the instance
    core = BatchedMRTAFlood(SPEC, SEEDS.size)
    core.reset(SEEDS, TALENTS)
    greedy = TrainedPolicy.from_network(model.policy.net, TALENTS)
    with torch.no_grad():
        while not core.done.all():
            core.step(greedy(core))
    assert np.array_equal(core.n_success, best.greedy_success)

    demos = replay_demonstrations(SPEC, TALENTS, best)  # raises if a replay misses its rollout's successes
    ids = demos.observations["episode_id"][:, 0].astype(int)
    assert len(demos) == sum(d.size for d in best.decisions) and demos.episodes == SEEDS.size
    assert np.array_equal(np.bincount(ids), [d.size for d in best.decisions])
    for i in (0, 7, 15):  # each episode's rows in decision order, with the kept decisions, allowed by the mask
        assert np.array_equal(demos.actions[ids == i, 0], best.decisions[i])
    assert demos.observations["mask"][np.arange(len(demos)), demos.actions[:, 0].astype(int)].all()
    first = np.flatnonzero(np.diff(ids, prepend=-1))  # gamma = 1, paid at the end: 10 x completion everywhere
    assert np.allclose(demos.returns[first], 10.0 * best.n_success / SPEC.instance.n_tasks)


def test_best_rollouts_are_deterministic_for_a_seed_and_differ_between_seeds(played):
    model, a = played
    b, c = (best_rollouts(model.policy.net, SPEC, TALENTS, SEEDS, rollouts=6, seed=s) for s in (3, 4))
    assert all(np.array_equal(x, y) for x, y in zip(a.decisions, b.decisions))
    assert not all(np.array_equal(x, y) for x, y in zip(a.decisions, c.decisions))


def test_rollouts_over_the_symmetries_of_the_square_keep_the_best_image_and_replay_it_there(played):
    """S = 8, K = 8: one arg-max rollout on each image of each instance; the kept one is replayed (and so
    cloned) on its image, the greedy column stays the instance's own arg-max play."""
    model, six = played
    net = model.policy.net
    with torch.no_grad():
        best = best_rollouts(net, SPEC, TALENTS, SEEDS, rollouts=8, seed=3, symmetries=8)
        again = best_rollouts(net, SPEC, TALENTS, SEEDS, rollouts=8, seed=99, symmetries=8)  # no sampling
    assert np.array_equal(best.greedy_success, six.greedy_success)
    assert (best.n_success >= best.greedy_success).all() and (best.symmetries > 0).any()
    assert ((best.symmetries >= 0) & (best.symmetries < 8)).all()
    assert all(np.array_equal(x, y) for x, y in zip(best.decisions, again.decisions))
    replay_demonstrations(SPEC, TALENTS, best)  # raises if an image's replay misses its successes
    with pytest.raises(ValueError, match="divide the rollouts"):
        best_rollouts(net, SPEC, TALENTS, SEEDS, rollouts=6, seed=3, symmetries=4)


def test_cloning_the_kept_rollouts_makes_them_more_likely(played):
    _, best = played
    torch.manual_seed(1)
    policy = make_model(codesign=False).policy  # a copy of its own: the fixture's policy stays untrained
    policy.load_state_dict(played[0].policy.state_dict())
    demos = replay_demonstrations(SPEC, TALENTS, best)
    before = clone_behaviour(policy, demos, epochs=1, batch_size=128, learning_rate=0.0)
    after = clone_behaviour(policy, demos, epochs=5, batch_size=128, learning_rate=3e-3)
    assert after["cross_entropy"] < before["cross_entropy"] and after["task_accuracy"] > before["task_accuracy"]


def test_a_round_records_the_greedy_and_the_kept_completion():
    torch.manual_seed(0)
    model = make_model(codesign=True)
    rounds = TrainingConfig(ppo={"batch_size": 128, "learning_rate": 1e-3},
                            self_improvement={"instances": 16, "rollouts": 4, "epochs": 1})
    record = self_improvement_round(model.policy, SPEC, TALENTS, 0, rounds, seed=2)
    assert record["learning_rate"] == 1e-3
    assert record["round"] == 1 and record["instances"] == 16 and record["rollouts"] == 4
    assert 0 <= record["greedy_completion"] <= record["best_completion"] <= 1
    assert record["decisions"] > 0 and 0 <= record["task_accuracy"] <= 1
    assert not any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.policy.net.talents.parameters())


@pytest.mark.parametrize(("codesign", "window"), [(True, 1), (False, 1), (True, 2)])
def test_training_with_self_improvement_records_each_round_and_resumes_after_the_last(tmp_path, codesign, window):
    """Two rounds in one go, or one round and then a rerun asking for two: the same weights (with a window of
    two rounds, the second round clones the first's stored rollouts too, in both)."""
    from codesign_core.config import resolve_config
    from codesign_core.learning.checkpoint import latest_checkpoint, load_checkpoint
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({
        "ppo": {"total_decisions": 512},
        "self_improvement": {"instances": 8, "rollouts": 4, "epochs": 1, "window": window}})
    talents = {"boundary": BOUNDARY} if codesign else {"pinned_talents": (9.4, 33.0, 3)}
    whole, split = tmp_path / "whole", tmp_path / "split"
    train(settings.updated({"self_improvement": {"rounds": 2}}), whole, seed=1, **talents)
    train(settings.updated({"self_improvement": {"rounds": 1}}), split, seed=1, **talents)
    assert len(json.loads((split / "self_improvement.json").read_text())) == 1
    history = train(settings.updated({"self_improvement": {"rounds": 2}}), split, seed=1, **talents)
    assert history["update"].tolist() == [1]  # no PPO update was added by the rounds
    records = json.loads((whole / "self_improvement.json").read_text())
    assert [r["round"] for r in records] == [1, 2]
    assert [r["window_rounds"] for r in records] == [1, min(window, 2)]
    if window == 2:  # the second round cloned both rounds' kept rollouts; only its own file is still needed
        assert records[1]["decisions"] > records[0]["decisions"]
        for folder in (whole, split):
            assert sorted(p.name for p in (folder / "kept_rollouts").iterdir()) == ["round_0002.npz"]
    assert records == [{**r, **{key: records[i][key] for key in MEASURED_KEYS if key in r}}
                       for i, r in enumerate(json.loads((split / "self_improvement.json").read_text()))]
    a, b = (load_checkpoint(latest_checkpoint(folder)) for folder in (whole, split))
    assert a["updates"] == b["updates"] == 1 and len(a["self_improvement"]) == 2
    assert all(torch.equal(a["policy"][key], b["policy"][key]) for key in a["policy"])
    stamp = latest_checkpoint(whole).stat().st_mtime_ns
    train(settings.updated({"self_improvement": {"rounds": 2}}), whole, seed=1, **talents)
    assert latest_checkpoint(whole).stat().st_mtime_ns == stamp  # finished: nothing is redone


def test_a_continuing_variant_takes_over_the_defaults_ppo_and_differs_from_it_only_after(tmp_path):
    from codesign_core.config import resolve_config
    from codesign_core.learning.ablation import DEFAULT, VARIANTS, continue_training
    from codesign_core.learning.checkpoint import latest_checkpoint, load_checkpoint
    from codesign_core.learning.training import train

    assert VARIANTS["self-improvement"].continues == DEFAULT and VARIANTS["gae-0.95"].continues is None
    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 512}})
    default, variant = tmp_path / "default" / "codesign", tmp_path / "variant" / "self-improvement"
    with pytest.raises(ValueError, match="no checkpoint"):
        continue_training(default, variant)
    train(settings, default, boundary=BOUNDARY, seed=1)
    assert continue_training(default, variant) and not continue_training(default, variant)
    rounds = settings.updated({"self_improvement": {"rounds": 1, "instances": 8, "rollouts": 4, "epochs": 1}})
    seen = []
    history = train(rounds, variant, boundary=BOUNDARY, seed=1, on_round=seen.append)
    assert history["update"].tolist() == [1] and [r["round"] for r in seen] == [1]
    before, after = (load_checkpoint(latest_checkpoint(f)) for f in (default, variant))
    assert before["num_timesteps"] == after["num_timesteps"] and "self_improvement" not in before
    assert not all(torch.equal(before["policy"][key], after["policy"][key]) for key in before["policy"])
    # the talent network is the default's: the rounds train the task policy and the critic only
    assert all(torch.equal(before["policy"][key], after["policy"][key]) for key in before["policy"]
               if key.startswith("net.talents."))
    # a default that self-improved itself is continued from its PPO checkpoint, before its rounds
    again = tmp_path / "again" / "self-improvement"
    assert continue_training(variant, again)
    kept = load_checkpoint(latest_checkpoint(again))
    assert "self_improvement" not in kept and all(torch.equal(before["policy"][key], kept["policy"][key])
                                                  for key in before["policy"])


def test_the_static_parts_of_k_rollouts_are_computed_once_per_instance_and_equal_computing_them_all():
    from codesign_core.env.observation import Observer

    core = BatchedMRTAFlood(SPEC, 5 * 3)
    core.reset(np.repeat(np.arange(5), 3), TALENTS)
    every, shared = Observer(core, include_adjacency=True), Observer(core, include_adjacency=True)
    every.refresh_static(np.arange(core.batch_size))
    shared.refresh_static_of_rollouts(3)
    a, b = every.observe(), shared.observe()
    assert all(np.array_equal(a[key], b[key]) for key in a)


def test_the_report_says_when_the_policies_self_improved():
    from codesign_core.config import deep_merge, resolve_config
    from codesign_core.reporting.report_sections import network_statement

    quick = resolve_config("standard").training.model_dump(mode="json")  # the levers' own budgets
    assert "self-improved for 32 rounds, cloning its best of 64" in network_statement(quick)
    assert "self-improved" not in network_statement(deep_merge(quick, {"self_improvement": {"rounds": 0}}))
    # the quick preset's team flies its rounds one package lighter; rounds on the team itself say nothing of it
    assert "instances per round, flown by its team with 1 package less (not" in network_statement(quick)
    assert "package" not in network_statement(deep_merge(quick, {"self_improvement": {"capacity_offsets": [0]}}))
    mixed = network_statement(deep_merge(quick, {"self_improvement": {"capacity_offsets": [-1, 0]}}))
    assert "128 training instances per round, split evenly over its team with 1 package less and its own team" in mixed
    lighter = network_statement(deep_merge(quick, {"self_improvement": {"capacity_offsets": [-2]}}))
    assert "instances per round, flown by its team with 2 packages less (not" in lighter


def test_the_report_reads_a_trainings_rounds_and_refuses_a_corrupt_record(tmp_path):
    from codesign_core.reporting.report_sections import self_improvement_text
    from codesign_core.reporting.run_results import ReportInputError, self_improvement_records, training_folder

    folder = training_folder(tmp_path, "mrta", 0, "codesign")
    assert folder == tmp_path / "mrta" / "seed-0" / "codesign" and self_improvement_records(folder) == []
    folder.mkdir(parents=True)
    rounds = [{"round": r, "greedy_completion": 0.85 + r / 100, "best_completion": 0.9, "rollouts": 32, "wall_s": 20.0}
              for r in (1, 2)]
    (folder / "self_improvement.json").write_text(json.dumps(rounds))
    assert self_improvement_records(folder) == rounds
    assert "2 rounds" in self_improvement_text(rounds) and "0.860 to 0.870" in self_improvement_text(rounds)
    team = {"talents_before": [9.0, 31.0, 3], "talents": [9.0, 31.0, 3], "talent_candidates": 24, "instances": 128}
    searched = [{**r, **team, "search_episodes": 24 * 32} for r in rounds]
    assert "(24 candidates a round on 32 of its 128 instances)" in self_improvement_text(searched)
    everywhere = [{**r, **team, "search_episodes": 24 * 128} for r in rounds]
    assert "(24 candidates a round) moved the team in 0 of them" in self_improvement_text(everywhere)
    for bad in ("{", "[1, 2]", '[{"round": 1}]'):
        (folder / "self_improvement.json").write_text(bad)
        with pytest.raises(ReportInputError, match="self_improvement.json"):
            self_improvement_records(folder)


def test_the_cost_table_counts_a_training_from_its_own_records_warm_start_included(tmp_path):
    """A training's cost row is its warm start plus PPO plus its rounds, from its folder (a resumed run's train
    stage times only its own reloading); a corrupt warm-start record is a report input error."""
    import pandas as pd

    from codesign_core.reporting.run_results import ReportInputError, training_folder
    from codesign_core.reporting.tables import cost_table

    folder = training_folder(tmp_path, "mrta", 0, "codesign")
    folder.mkdir(parents=True)
    history = pd.DataFrame({"decisions": [1024, 2048], "wall_s": [5.0, 10.0]})
    costs = pd.DataFrame({"case": ["mrta"], "stage": ["train"], "wall_s": [3.0]})
    (folder / "self_improvement.json").write_text(json.dumps(
        [{"round": 1, "greedy_completion": 0.8, "best_completion": 0.9, "wall_s": 20.0}]))
    (folder / "imitation.json").write_text(json.dumps({"teacher": "ortools", "decisions": 512, "wall_s": 30.0}))
    rows = cost_table(costs, {"mrta": {(0, "codesign"): history}}, tmp_path).set_index("stage")
    assert rows.loc["train", "wall_s"] == 3.0
    training = rows.loc["  training mrta/seed-0/codesign"]
    assert training["wall_s"] == 60.0  # 30 s warm start + 10 s PPO + 20 s of rounds
    assert training["detail"] == ("warm start cloning ortools in 30 s, then PPO: 2,048 decisions, 205 decisions/s, "
                                  "then 1 self-improvement round in 20 s")
    (folder / "imitation.json").write_text("[1]")
    with pytest.raises(ReportInputError, match="imitation.json"):
        cost_table(costs, {"mrta": {(0, "codesign"): history}}, tmp_path)


def test_codesign_train_adds_rounds_to_a_finished_training_with_a_warm_start(prefect_api, tmp_path):
    """The train command owns the records a warm start and the rounds write, so a rerun with more rounds
    continues the folder instead of refusing it."""
    import yaml

    from codesign_cli.app import main

    out, config = tmp_path / "policy", tmp_path / "more.yaml"
    imitation = {"decisions": 1024, "epochs": 1}
    for rounds in (1, 2):
        config.write_text(yaml.safe_dump({"training": {"imitation": imitation, "self_improvement": {
            "rounds": rounds, "instances": 4, "rollouts": 2, "epochs": 1}}}))
        assert main(["train", "--preset", "smoke", "--out", str(out), "--config", str(config)]) == 0
        assert len(json.loads((out / "self_improvement.json").read_text())) == rounds
    assert (out / "imitation.json").is_file()


def test_the_single_robot_may_train_with_settings_of_its_own_and_the_report_says_so():
    from codesign_core.config import resolve_config
    from codesign_core.reporting.report_sections import single_robot_training

    cfg = resolve_config("smoke", overrides={"srta": {"training": {"n_uavs": 4, "self_improvement": {"rounds": 3}}}})
    srta, mrta = cfg.for_case("srta").training, cfg.for_case("mrta").training
    assert (srta.self_improvement.rounds, srta.n_uavs) == (3, 1) and mrta.self_improvement.rounds == 0
    assert "`self_improvement.rounds: 3`" in single_robot_training(cfg.model_dump(mode="json"))
    assert single_robot_training(resolve_config("smoke").model_dump(mode="json")) == ""


def test_the_talent_mean_can_be_set_exactly_and_nothing_else_moves():
    from codesign_core.policy.talent_net import TalentNetwork

    torch.manual_seed(0)
    net = TalentNetwork()
    before = {name: p.clone() for name, p in net.named_parameters()}
    net.set_mean([0.25, 0.9])
    assert torch.allclose(net.mean(), torch.tensor([0.25, 0.9]), atol=1e-6)
    assert all(torch.equal(before[name], p) for name, p in net.named_parameters() if name != "output.bias")


def test_a_talent_search_flies_the_candidates_and_keeps_the_best_team(tmp_path):
    from codesign_core.config import resolve_config
    from codesign_core.learning.self_improvement import talent_search
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 512}})
    train(settings, tmp_path / "codesign", boundary=BOUNDARY, seed=1)
    spec, seeds = EnvSpec(InstanceSpec(settings.n_tasks, settings.n_uavs)), np.arange(6)

    def search():
        policy = TrainedPolicy(tmp_path / "codesign")
        return policy, talent_search(policy.net, spec, BOUNDARY, seeds, 6, 0.3, seed=3)

    policy, found = search()
    assert found == search()[1]  # deterministic
    assert found["talent_greedy_best"] >= found["talent_greedy_before"]
    assert np.allclose(policy.net.talents.mean().detach().numpy(), found["talent_y"], atol=1e-5)
    greedy = best_rollouts(policy.net, spec, np.asarray(found["talents"]), seeds, 1, 0)
    assert np.isclose(greedy.n_success.mean() / spec.instance.n_tasks, found["talent_greedy_best"])
    with pytest.raises(ValueError, match="at least 2"):
        talent_search(policy.net, spec, BOUNDARY, seeds, 1, 0.3, seed=3)


def test_front_candidates_are_pareto_designs_the_envelope_decodes_exactly_and_the_search_flies_them(tmp_path):
    """With a front-envelope boundary the search may jump to the nearest Pareto designs, which the local
    draws around the mean cannot reach across a notch of the front's capacity staircase."""
    import dataclasses

    from codesign_core.config import resolve_config
    from codesign_core.learning.self_improvement import front_candidates, talent_search
    from codesign_core.learning.training import train

    # four Pareto designs inside the hand-made boundary's band (speed 40 - 1.2 R .. 50 - 1.8 R)
    designs = [(7.0, 36.0, 6), (8.0, 33.0, 5), (9.0, 32.0, 4), (11.0, 28.0, 3)]
    envelope = dataclasses.replace(BOUNDARY, capacity_envelope=tuple(designs))
    mean = envelope.encode(np.array([9.0]), np.array([31.5]))[0]
    ys = front_candidates(envelope, mean, 2)
    decoded = envelope.decode(ys)
    assert decoded["capacity"].tolist() == [4, 5]  # the two designs nearest the mean, nearest first
    np.testing.assert_allclose(decoded["range_km"], [9.0, 8.0], atol=1e-3)
    np.testing.assert_allclose(decoded["speed_kmh"], [32.0, 33.0], atol=1e-3)
    assert (decoded["range_km"] < [9.0, 8.0]).all()  # just inside each corner, where the design's packages hold
    assert len(front_candidates(envelope, mean, 10)) == 4
    with pytest.raises(ValueError, match="front-envelope"):
        front_candidates(BOUNDARY, mean, 2)

    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 512}})
    train(settings, tmp_path / "codesign", boundary=envelope, seed=1)
    spec, seeds = EnvSpec(InstanceSpec(settings.n_tasks, settings.n_uavs)), np.arange(6)
    local = talent_search(TrainedPolicy(tmp_path / "codesign").net, spec, envelope, seeds, 4, 0.05, seed=3)
    policy = TrainedPolicy(tmp_path / "codesign")
    found = talent_search(policy.net, spec, envelope, seeds, 4, 0.05, seed=3, front=4)
    assert found["talent_candidates"] == 8 and found["talent_greedy_best"] >= local["talent_greedy_best"]
    greedy = best_rollouts(policy.net, spec, np.asarray(found["talents"]), seeds, 1, 0)
    assert np.isclose(greedy.n_success.mean() / spec.instance.n_tasks, found["talent_greedy_best"])
    # against the floored surface there are no Pareto designs to fly: refused before any work, and so is a
    # run configuration that asks for them on a case decoded by the surface
    searching = settings.updated({"self_improvement": {"rounds": 1, "talent_candidates": 4, "front_candidates": 4}})
    with pytest.raises(ValueError, match="front-envelope boundary"):
        train(searching, tmp_path / "refused", boundary=BOUNDARY, seed=1)
    assert not (tmp_path / "refused").exists()
    from codesign_core.config import ConfigError

    # the quick preset's team searches them on its envelope; on the floored surface it is refused, and so is the
    # single robot (decoded by the surface) asking for them
    assert resolve_config("quick").case_training("mrta").self_improvement.front_candidates == 8
    with pytest.raises(ConfigError, match="needs mrta.capacity_model: front_envelope"):
        resolve_config("quick", None, {"mrta": {"capacity_model": "surface"}})
    with pytest.raises(ConfigError, match="srta.training.self_improvement.front_candidates needs srta.capacity_model"):
        resolve_config("quick", None, {"srta": {"training": {"self_improvement": {"front_candidates": 8}}}})


def test_rounds_with_a_talent_search_leave_the_policy_on_the_team_they_found(tmp_path):
    from codesign_core.config import TrainingConfig, resolve_config
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({
        "ppo": {"total_decisions": 512}, "self_improvement": {"rounds": 2, "instances": 6, "rollouts": 2, "epochs": 1,
                                                             "talent_candidates": 4, "talent_spread": 0.3}})
    train(settings, tmp_path / "codesign", boundary=BOUNDARY, seed=1)
    records = json.loads((tmp_path / "codesign" / "self_improvement.json").read_text())
    assert [r["talent_candidates"] for r in records] == [4, 4]
    # each round starts where the last one ended (to float32's rounding of the talent network's mean)
    assert np.allclose(records[1]["talents_before"], records[0]["talents"], atol=1e-3)
    assert np.allclose(TrainedPolicy(tmp_path / "codesign").talents, records[-1]["talents"], atol=1e-3)
    with pytest.raises(ValueError, match="current team alone"):
        TrainingConfig(self_improvement={"talent_candidates": 1})
    assert [r["search_episodes"] for r in records] == [4 * 6, 4 * 6]  # every candidate on every instance


def test_a_talent_search_on_part_of_the_rounds_instances_flies_the_first_ones():
    """``talent_search_instances`` N: the search flies its candidates on the round's first N instances
    (the same search as on those instances alone), and the round then plays all of them on its team."""
    import copy

    from codesign_core.learning.self_improvement import round_seeds, talent_search

    torch.manual_seed(0)
    model = make_model(codesign=True)
    rounds = TrainingConfig(ppo={"batch_size": 128}, self_improvement={
        "instances": 6, "rollouts": 2, "epochs": 1, "talent_candidates": 4, "talent_spread": 0.3,
        "talent_search_instances": 2})
    seeds, sampling_seed = round_seeds(2, 0, 6)
    alone = talent_search(copy.deepcopy(model.policy.net), SPEC, BOUNDARY, seeds[:2], 4, 0.3, sampling_seed)
    record = self_improvement_round(model.policy, SPEC, TALENTS, 0, rounds, seed=2, boundary=BOUNDARY)
    assert record["search_episodes"] == 4 * 2 and record["instances"] == 6 and record["rollout_episodes"] == 12
    assert record["talents"] == alone["talents"] and record["talent_greedy_best"] == alone["talent_greedy_best"]
    with pytest.raises(ValueError, match="talent_search_instances 7 must not exceed instances 6"):
        TrainingConfig(self_improvement={"instances": 6, "talent_search_instances": 7})


def test_the_planners_plans_replace_the_kept_rollouts_they_beat_and_replay_exactly(played):
    _, best = played
    decisions, planned = planner_rollouts(SPEC, TALENTS, SEEDS[:8], solutions=20)
    # each plan, replayed in the core, serves what the planner's own replay counts
    for i in (0, 5):
        core = BatchedMRTAFlood(SPEC, 1)
        core.reset(SEEDS[i:i + 1], TALENTS)
        for action in decisions[i]:
            core.step(np.array([action]))
        assert core.done.all() and core.n_success[0] == planned[i]
    mixed = keep_planner_plans(best, decisions, planned)
    beaten = planned > best.n_success[:8]
    assert beaten.any(), "an untrained policy's best of 6 should lose to the solver somewhere"
    assert np.array_equal(mixed.n_success[:8], np.maximum(best.n_success[:8], planned))
    assert np.array_equal(mixed.n_success[8:], best.n_success[8:])  # the instances it did not plan
    assert all(np.array_equal(mixed.decisions[i], decisions[i] if beaten[i] else best.decisions[i])
               for i in range(8))
    assert (mixed.symmetries[:8][beaten] == 0).all()
    demos = replay_demonstrations(SPEC, TALENTS, mixed)  # raises if a plan does not replay to its successes
    assert demos.episodes == SEEDS.size


def test_a_round_with_the_planner_records_what_it_kept():
    torch.manual_seed(0)
    model = make_model(codesign=False)
    rounds = TrainingConfig(ppo={"batch_size": 64, "learning_rate": 1e-4}, self_improvement={
        "instances": 8, "rollouts": 4, "epochs": 1, "planner_instances": 4, "planner_solutions": 20})
    record = self_improvement_round(model.policy, SPEC, TALENTS, 0, rounds, seed=1)
    assert record["planner_instances"] == 4 and 0 <= record["planner_kept"] <= 4
    assert record["planner_completion"] >= 0 and record["planner_s"] >= 0
    assert record["best_completion"] >= record["greedy_completion"]


def test_a_round_over_capacity_offsets_flies_each_group_of_instances_on_its_own_team():
    torch.manual_seed(0)
    model = make_model(codesign=False)
    rounds = TrainingConfig(ppo={"batch_size": 128, "learning_rate": 1e-3}, self_improvement={
        "instances": 16, "rollouts": 4, "epochs": 1, "capacity_offsets": [-1, 0]})
    seeds, sampling_seed = round_seeds(2, 0, 16)
    with torch.no_grad():  # what each group should keep, played before the round's cloning moves the policy
        lighter = best_rollouts(model.policy.net, SPEC, [9.4, 33.0, 2.0], seeds[:8], 4, sampling_seed)
        own = best_rollouts(model.policy.net, SPEC, TALENTS, seeds[8:], 4, sampling_seed + 8)
    record = self_improvement_round(model.policy, SPEC, TALENTS, 0, rounds, seed=2)
    assert record["capacity_offsets"] == [-1, 0] and record["teams"] == [[9.4, 33.0, 2.0], [9.4, 33.0, 3.0]]
    by_team = [np.mean(kept.greedy_success / 12) for kept in (lighter, own)]
    assert record["greedy_completion_by_team"] == pytest.approx(by_team)
    assert record["greedy_completion"] == pytest.approx(np.mean(by_team))
    assert record["best_completion"] == pytest.approx(np.mean(np.concatenate([lighter.n_success, own.n_success]) / 12))
    assert record["decisions"] == sum(d.size for d in lighter.decisions + own.decisions)


def test_round_teams_keep_range_and_speed_and_at_least_one_package():
    teams = round_teams(np.array([9.4, 33.0, 2.0]), (-2, -1, 0, 1))
    assert teams.tolist() == [[9.4, 33.0, 1.0], [9.4, 33.0, 1.0], [9.4, 33.0, 2.0], [9.4, 33.0, 3.0]]


def test_capacity_offsets_must_be_distinct_and_cannot_share_a_window():
    from pydantic import ValidationError

    from codesign_core.config import TrainingConfig

    assert TrainingConfig(self_improvement={"rounds": 2}).self_improvement.capacity_offsets == [0]
    assert TrainingConfig(self_improvement={"rounds": 2, "capacity_offsets": [-1, 0]})
    with pytest.raises(ValidationError, match="must be distinct"):
        TrainingConfig(self_improvement={"rounds": 2, "capacity_offsets": [0, 0]})
    with pytest.raises(ValidationError, match="need window 1"):
        TrainingConfig(self_improvement={"rounds": 2, "capacity_offsets": [-1, 0], "window": 2})
    with pytest.raises(ValidationError):
        TrainingConfig(self_improvement={"rounds": 2, "capacity_offsets": []})
    assert "self_improvement.capacity_offsets" in TrainingConfig().inert_settings()
    # the quick preset: the team's rounds and the single robot's one package lighter
    from codesign_core.config import resolve_config

    quick = resolve_config("quick")
    assert quick.case_training("mrta").self_improvement.capacity_offsets == [-1]
    assert quick.case_training("srta").self_improvement.capacity_offsets == [-1]


def test_the_rounds_planner_cannot_plan_more_instances_than_a_round_has():
    from pydantic import ValidationError

    from codesign_core.config import TrainingConfig

    with pytest.raises(ValidationError, match="planner_instances 9 must not exceed instances 8"):
        TrainingConfig(self_improvement={"rounds": 2, "instances": 8, "planner_instances": 9})
    inert = TrainingConfig(self_improvement={"rounds": 2}).inert_settings()
    assert "self_improvement.planner_solutions" in inert and "self_improvement.planner_instances" not in inert


def test_a_rounds_kept_rollouts_are_stored_read_back_and_a_corrupt_file_is_named(played, tmp_path):
    from codesign_core.io import CorruptFileError
    from codesign_core.learning.imitation import concatenate_demonstrations
    from codesign_core.learning.self_improvement import kept_rollouts_path, load_kept_rollouts, save_kept_rollouts

    _, best = played
    path = kept_rollouts_path(tmp_path, 3)
    save_kept_rollouts(path, best, TALENTS)
    back, team = load_kept_rollouts(path, SPEC.instance.n_tasks)
    assert np.array_equal(team, TALENTS) and np.array_equal(back.n_success, best.n_success)
    assert all(np.array_equal(a, b) for a, b in zip(back.decisions, best.decisions))
    one = replay_demonstrations(SPEC, TALENTS, back)
    both = concatenate_demonstrations([one, one])  # two rounds' data: the second's episodes get ids of their own
    ids = both.observations["episode_id"][:, 0]
    assert len(both) == 2 * len(one) and both.episodes == 2 * SEEDS.size
    assert np.array_equal(np.unique(ids), np.arange(2 * SEEDS.size))
    with pytest.raises(CorruptFileError, match="is missing"):
        load_kept_rollouts(kept_rollouts_path(tmp_path, 4), SPEC.instance.n_tasks)
    decisions = np.concatenate(best.decisions)
    decisions[0] = SPEC.instance.n_tasks + 5  # an action no instance has
    np.savez(path, seeds=best.seeds, n_success=best.n_success, greedy_success=best.greedy_success,
             symmetries=best.symmetries, lengths=[d.size for d in best.decisions], decisions=decisions,
             talents=TALENTS)
    with pytest.raises(CorruptFileError, match="not a round's kept rollouts"):
        load_kept_rollouts(path, SPEC.instance.n_tasks)
    path.write_bytes(b"not a zip")
    with pytest.raises(CorruptFileError, match="not a round's kept rollouts"):
        load_kept_rollouts(path, SPEC.instance.n_tasks)
