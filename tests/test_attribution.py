"""What co-design adds (codesign_core/reporting/attribution.py), the sequential designer's pick, the PPO-only
checkpoint as a policy of its own, and the ceiling check of the solver (codesign_core/reporting/tables.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign_core.reporting.attribution import attribution_sentence, attribution_table
from codesign_core.reporting.tables import ceiling_table
from codesign_core.talents.baselines import sequential_design

TEAMS = {"codesign": (9.0, 31.0, 4), "codesign-ppo": (8.0, 33.0, 3), "baseline-same-talents": (9.0, 31.0, 4),
         "baseline-sequential": (9.5, 30.0, 4), "nearest": (9.0, 31.0, 4)}


def _rows(policy: str, completion: dict[int, float], team=None, instances: int = 40, talents_of: str | None = None):
    """Rows of ``policy`` per training seed (seed -> mean completion, plus a per-instance wiggle)."""
    r, v, c = team or TEAMS.get(policy, TEAMS["codesign"])
    wiggle = np.sin(np.arange(instances)) * 0.05
    rows = [{"case": "mrta", "policy": policy, "policy_kind": "heuristic", "training_seed": seed, "n_tasks": 50,
             "n_uavs": 5, "episode_seed": 100 + i, "completion_rate": mean + wiggle[i], "range_km": r,
             "speed_kmh": v, "capacity": c, "reachability_bound": 50}
            for seed, mean in completion.items() for i in range(instances)]
    frame = pd.DataFrame(rows)
    return frame.assign(talents_of=talents_of) if talents_of else frame


def test_every_step_is_measured_against_its_own_greedy_team_and_against_the_codesign():
    seeds = {0: 0.80, 1: 0.82, 2: 0.81}
    evaluation = pd.concat([
        _rows("codesign", seeds), _rows("codesign-ppo", {s: m - 0.05 for s, m in seeds.items()}),
        _rows("baseline-same-talents", {s: m - 0.002 for s, m in seeds.items()}),
        _rows("baseline-sequential", {0: 0.70, 1: 0.90, 2: 0.80}), _rows("nearest", {s: 0.75 for s in seeds})])
    teams = pd.concat([_rows("nearest", {s: 0.74 for s in seeds}, TEAMS["codesign-ppo"], talents_of="codesign-ppo"),
                       _rows("nearest", {s: 0.76 for s in seeds}, TEAMS["baseline-sequential"],
                             talents_of="baseline-sequential")])
    table = attribution_table(evaluation, teams, "mrta").set_index("step")
    assert list(table.index) == ["ppo", "codesign", "same-talents", "sequential"]
    assert table.loc["codesign", "minus_nearest"] == pytest.approx(0.81 - 0.75, abs=1e-9)
    assert table.loc["ppo", "minus_nearest"] == pytest.approx(0.76 - 0.74, abs=1e-9)
    assert table.loc["ppo", "codesign_minus"] == pytest.approx(0.05)
    assert table.loc["ppo", "codesign_minus_low"] > 0 and table.loc["ppo", "runs_codesign"] == 3
    assert table.loc["ppo", ["range_km", "speed_kmh", "capacity"]].tolist() == [8.0, 33.0, 3.0]
    assert np.isnan(table.loc["same-talents", "minus_nearest"])  # no greedy flight of that team in ``teams``
    # the sequential design's seeds spread +-0.10: its mean equals the co-design's, its interval spans 0
    sequential = table.loc["sequential"]
    assert sequential["codesign_minus_low"] < 0 < sequential["codesign_minus_high"]
    sentence = attribution_sentence(table.reset_index(), "mrta")
    assert "ahead against codesign-ppo" in sentence and "level (the interval spans 0) against baseline-sequential" \
        in sentence and "the best completion is" in sentence


def test_the_sequential_designer_keeps_the_best_team_over_the_scales():
    scores = pd.DataFrame({"range_km": [9.0, 9.0, 8.0, 8.0], "speed_kmh": [30.0, 30.0, 35.0, 35.0],
                           "capacity": [4, 4, 3, 3], "source": ["front", "front", "grid", "grid"],
                           "n_tasks": [50, 100, 50, 100], "n_uavs": [5, 10, 5, 10],
                           "completion": [0.9, 0.5, 0.8, 0.7]})
    pick = sequential_design(scores)
    assert pick == {"talents": [8.0, 35.0, 3.0], "completion": pytest.approx(0.75), "source": "grid",
                    "candidates": 2}
    with pytest.raises(ValueError):
        sequential_design(scores.iloc[:0])


def test_the_ppo_checkpoint_is_labelled_apart_from_the_final_policy(tmp_path):
    from codesign_core.evaluation.policies import policy_label
    from codesign_core.learning.checkpoint import PPO_CHECKPOINT

    assert policy_label(str(tmp_path / "codesign" / "checkpoints" / PPO_CHECKPOINT)) == "codesign-ppo"
    assert policy_label(str(tmp_path / "codesign" / "checkpoints" / "update_000004.pt")) == "codesign"


def test_a_run_plays_the_ppo_checkpoint_and_flies_its_team_greedily(tmp_path):
    """Where the co-design had rounds, the run's evaluation plays its PPO checkpoint too, and nearest-feasible
    flies that checkpoint's talents."""
    from codesign_core.config import resolve_config
    from codesign_core.learning.checkpoint import ppo_checkpoint
    from codesign_core.learning.training import train
    from flows.reproduce import evaluation_jobs
    from tests.helpers import BOUNDARY

    cfg = resolve_config("smoke")
    folder = tmp_path / "mrta" / "seed-1000"
    settings = cfg.training.updated({"ppo": {"total_decisions": 512},
                                     "self_improvement": {"rounds": 1, "instances": 4, "rollouts": 2}})
    train(settings, folder / "codesign", boundary=BOUNDARY, seed=1000)
    assert ppo_checkpoint(folder / "codesign") is not None
    record = {"case": "mrta", "training_seed": 1000, "talents": [9.0, 31.0, 4.0], "baselines": {}}
    jobs = evaluation_jobs({"mrta": cfg.for_case("mrta")}, tmp_path, [record])
    evaluation = next(job for name, _, job in jobs if name == "evaluation")
    assert str(ppo_checkpoint(folder / "codesign")) in evaluation.policies
    teams = [(rec["talents_of"], job) for name, rec, job in jobs if name == "teams"]
    assert [label for label, _ in teams] == ["codesign-ppo"] and teams[0][1].policies == ["nearest"]


def test_the_gap_closed_is_dropped_where_the_solver_is_no_ceiling():
    seeds = {0: 0.0, 1: 0.0}
    rows = pd.concat([
        _rows("nearest", {s: 0.70 for s in seeds}), _rows("codesign", {s: 0.78 for s in seeds}),
        _rows("ortools", {s: 0.80 for s in seeds}), _rows("codesign@best-of-64", {s: 0.79 for s in seeds})])
    rows["policy_kind"] = rows["policy"].map({"nearest": "heuristic", "codesign": "codesign",
                                              "ortools": "planner", "codesign@best-of-64": "codesign"})
    ceiling = ceiling_table(rows, "mrta").set_index("policy")
    assert bool(ceiling.loc["codesign", "is_ceiling"])
    assert ceiling.loc["codesign", "gap_closed"] == pytest.approx(0.8)
    low, high = ceiling.loc["codesign", ["gap_closed_low", "gap_closed_high"]]
    assert low <= 0.8 <= high
    beaten = rows.assign(completion_rate=np.where(rows["policy"] == "codesign@best-of-64", 0.85,
                                                  rows["completion_rate"]))
    ceiling = ceiling_table(beaten, "mrta").set_index("policy")
    assert not ceiling.loc["codesign", "is_ceiling"] and np.isnan(ceiling.loc["codesign", "gap_closed"])
    assert ceiling.loc["codesign", "best_other"] == "codesign@best-of-64"


def test_a_baseline_of_a_team_already_trained_is_a_copy_of_that_training(tmp_path):
    """Same settings, seed and team: the same training, so the run copies it instead of training it again."""
    from codesign_core.config import resolve_config
    from codesign_core.learning.checkpoint import copy_training, latest_checkpoint
    from codesign_core.learning.training import train

    source, target = tmp_path / "baseline-sequential", tmp_path / "baseline-same-talents"
    with pytest.raises(ValueError, match="no finished training"):
        copy_training(source, target)
    train(resolve_config("smoke").training.updated({"ppo": {"total_decisions": 512}}), source,
          pinned_talents=[9.54, 30.56, 4.0], seed=3)
    assert copy_training(source, target)
    assert latest_checkpoint(target).read_bytes() == latest_checkpoint(source).read_bytes()
    assert not copy_training(source, target)  # a finished copy is kept
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_pareto_design_and_the_codesign_just_inside_its_corner_are_one_team():
    from codesign_core.talents.baselines import same_team

    assert same_team((9.540087634634473, 30.554997685987423, 4.0), (9.54018785431668, 30.555097333264115, 4.0))
    assert not same_team((9.54, 30.56, 4.0), (9.54, 30.56, 3.0))
    assert not same_team((9.54, 30.56, 4.0), (9.56, 30.56, 4.0))
