"""Evaluation harness, heuristics and the OR-Tools reference planner."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec, episode_seeds
from codesign_core.evaluation.harness import EVALUATION_COLUMNS, evaluate_chunk, summarize
from codesign_core.evaluation.heuristics import make_heuristic
from codesign_core.vocabulary import Scale, parse_scales, parse_talents

TALENTS = np.array([9.4, 33.0, 3.0])


def test_parse_scales_and_talents():
    assert parse_scales("50x5, 100x10") == [Scale(50, 5), Scale(100, 10)]
    for bad in ["50x0", "fifty", "", "50x5,50x5", "50 5", "0x3"]:
        with pytest.raises(ValueError):
            parse_scales(bad)
    np.testing.assert_allclose(parse_talents("fixed:9.4,33,3"), TALENTS)
    for bad in ["9.4,33,3", "fixed:9.4,33", "fixed:a,b,c", "fixed:9.4,33,2.5", "fixed:-1,33,3"]:
        with pytest.raises(ValueError):
            parse_talents(bad)


@pytest.mark.parametrize("policy", ["feas-rnd", "edf", "nearest"])
def test_heuristics_choose_allowed_actions_by_their_rule(policy):
    core = BatchedMRTAFlood(EnvSpec(InstanceSpec(30, 3)), 16)
    core.reset(np.arange(16), TALENTS)
    act = make_heuristic(policy, 0)
    while not core.done.all():
        actions = act(core)
        running = ~core.done
        assert core.mask[np.arange(16), actions][running].all()
        tasks_allowed = core.mask[:, 1:].any(axis=1)
        if policy != "feas-rnd":
            assert (actions[running & tasks_allowed] > 0).all(), "depot chosen while a task is allowed"
            b = int(np.flatnonzero(running & tasks_allowed)[0]) if (running & tasks_allowed).any() else None
            if b is not None:
                allowed = np.flatnonzero(core.mask[b, 1:])
                if policy == "edf":
                    score = core.instances.deadline_h[b, allowed]
                else:
                    here = core.uav_xy_km[b, core.decider[b]]
                    score = np.linalg.norm(core.instances.task_xy_km[b, allowed] - here, axis=1)
                assert actions[b] - 1 == allowed[np.argmin(score)]
        core.step(actions)


def test_best_of_k_names_are_parsed_and_refused_where_meaningless():
    from codesign_core.config import EvaluationConfig
    from codesign_core.evaluation.policies import policy_label, resolve_policy, split_rollouts

    assert split_rollouts("runs/a/codesign@best-of-64") == ("runs/a/codesign", 64)
    assert split_rollouts("nearest") == ("nearest", 1)
    assert policy_label("feas-rnd@best-of-16") == "feas-rnd@best-of-16"
    spec = resolve_policy("feas-rnd@best-of-16")
    assert (spec.kind, spec.name, spec.rollouts) == ("heuristic", "feas-rnd", 16)
    for bad in ["nearest@best-of-4", "edf@best-of-4", "ortools@best-of-4", "feas-rnd@best-of-1",
                "feas-rnd@best-of-5000", "missing/folder@best-of-4"]:
        with pytest.raises(ValueError):
            resolve_policy(bad)
    assert split_rollouts("runs/a/codesign@aug-8") == ("runs/a/codesign", 8)
    for bad in ["nearest@aug-8", "feas-rnd@aug-4", "runs/a/codesign@aug-9", "runs/a/codesign@aug-1"]:
        with pytest.raises(ValueError, match="aug-S"):
            resolve_policy(bad)
    with pytest.raises(ValueError, match="best_of_rollouts 1"):
        EvaluationConfig(best_of_rollouts=1)


def test_best_of_k_random_rollouts_keep_each_instance_s_best():
    seeds = episode_seeds(3, 20, 4, "dev")
    one = evaluate_chunk("feas-rnd", Scale(20, 2), TALENTS, seeds, seed=1)
    best = evaluate_chunk("feas-rnd@best-of-32", Scale(20, 2), TALENTS, seeds, seed=1)
    assert (best["policy"] == "feas-rnd@best-of-32").all() and len(best) == len(seeds)
    assert (best["instance_digest"] == one["instance_digest"]).all()
    assert best["n_success"].mean() > one["n_success"].mean(), "32 random rollouts never beat one"
    assert (best["n_success"] <= best["reachability_bound"]).all()


def test_every_policy_plays_the_same_instances_and_respects_the_bound():
    seeds = episode_seeds(3, 20, 4, "dev")
    tables = {p: evaluate_chunk(p, Scale(20, 2), TALENTS, seeds, seed=1) for p in ["feas-rnd", "edf", "nearest"]}
    for table in tables.values():
        assert list(table.columns) == [*EVALUATION_COLUMNS, "wall_s", "planner_search_s"]
        assert table["episode_seed"].tolist() == seeds.tolist()
        assert (table["n_success"] <= table["reachability_bound"]).all()
    assert np.array_equal(episode_seeds(3, 20, 4, "dev"), seeds)
    assert not np.array_equal(episode_seeds(4, 20, 4, "dev"), seeds)


def test_ortools_plan_is_feasible_when_replayed():
    seeds = episode_seeds(0, 20, 3, "dev")
    from codesign_core.evaluation.ortools_planner import PlannerConfig

    table = evaluate_chunk("ortools", Scale(20, 2), TALENTS, seeds, planner=PlannerConfig(solution_limit=20))
    # the planner's approximations are conservative: every planned task succeeds in the environment
    assert (table["planned_tasks"] > 0).all()
    assert (table["n_success"] >= table["planned_tasks"]).all()
    assert (table["n_success"] <= table["reachability_bound"]).all()


def test_summary_has_bootstrap_intervals():
    table = evaluate_chunk("nearest", Scale(20, 2), TALENTS, episode_seeds(0, 20, 12, "dev"))
    row = summarize(table).iloc[0]
    assert row["ci_low"] <= row["mean"] <= row["ci_high"] and row["episodes"] == 12


def test_ortools_plans_are_deterministic_under_a_solution_limit():
    from codesign_core.evaluation.ortools_planner import PlannerConfig

    seeds = episode_seeds(5, 30, 2, "dev")
    runs = [evaluate_chunk("ortools", Scale(30, 3), TALENTS, seeds, planner=PlannerConfig(solution_limit=30))
            for _ in range(2)]
    assert not runs[0]["planner_time_capped"].any()
    timing = ["wall_s", "planner_search_s"]  # measurements, apart from the results
    assert runs[0].drop(columns=timing).equals(runs[1].drop(columns=timing))
    assert (runs[0]["planner_search_s"] > 0).all()  # the search time of each instance is recorded
    # a search stopped by the time cap is flagged: tests/test_ortools_planner.py


def test_the_same_task_count_plays_the_same_instances_at_every_team_size():
    from codesign_core.env.instance import generate_instances, instance_digest

    seeds = episode_seeds(0, 50, 6, "dev")
    assert np.array_equal(seeds, episode_seeds(0, 50, 6, "dev"))
    assert not np.array_equal(seeds, episode_seeds(0, 100, 6, "dev"))
    multi, single = (evaluate_chunk("nearest", Scale(50, uavs), TALENTS, seeds) for uavs in (5, 1))
    assert multi["instance_digest"].tolist() == single["instance_digest"].tolist()
    assert multi["instance_digest"].nunique() == 6
    other = generate_instances(seeds, InstanceSpec(100, 5))
    assert instance_digest(other[0]) != multi["instance_digest"].iloc[0]


def test_a_worker_plays_checkpoints_by_absolute_path_and_words_as_they_are(tmp_path, monkeypatch):
    from pathlib import Path

    from codesign_core.evaluation.policies import PolicySpec
    from flows.evaluate import playable_policy

    monkeypatch.chdir(tmp_path)  # a Ray worker elsewhere would not find "runs/x/codesign"
    learned = PolicySpec("codesign", "runs/x/codesign", "codesign@best-of-64", "digest", rollouts=64)
    played = playable_policy("runs/x/codesign@best-of-64", learned)
    assert played == f"{Path.cwd() / 'runs' / 'x' / 'codesign'}@best-of-64" and Path(played.split("@")[0]).is_absolute()
    augmented = PolicySpec("codesign", "runs/x/codesign", "codesign@aug-8", "digest", rollouts=8, symmetries=8)
    assert playable_policy("runs/x/codesign@aug-8", augmented).endswith("/runs/x/codesign@aug-8")
    assert playable_policy("feas-rnd@best-of-64", PolicySpec("heuristic", "feas-rnd", "feas-rnd@best-of-64",
                                                             rollouts=64)) == "feas-rnd@best-of-64"
