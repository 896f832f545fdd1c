"""The three instance streams (codesign_core/env/instance.py): training, dev and test instances never meet, on
every path that makes instances, and a test run trains with seeds no selection uses."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign_core.config import TEST_TRAINING_SEEDS_FROM, resolve_config
from codesign_core.env.instance import SPLITS, TRAINING_SEED_LIMIT, episode_seeds, instance_split
from codesign_core.io import read_table
from tests.helpers import BOUNDARY


def test_held_out_streams_are_tagged_and_disjoint_from_each_other_and_from_training():
    for master in (0, 1, 7, 2**32 - 1):
        for n_tasks in (20, 50, 150):
            dev, test = episode_seeds(master, n_tasks, 300, "dev"), episode_seeds(master, n_tasks, 300, "test")
            assert (instance_split(dev) == "dev").all() and (instance_split(test) == "test").all()
            assert (dev >= TRAINING_SEED_LIMIT).all() and (test >= TRAINING_SEED_LIMIT).all()
            assert not set(dev) & set(test) and len(set(dev)) == 300
            assert np.array_equal(dev, episode_seeds(master, n_tasks, 300, "dev"))  # deterministic
    assert (instance_split(np.array([0, TRAINING_SEED_LIMIT - 1])) == "train").all()
    assert SPLITS == ("train", "dev", "test")
    with pytest.raises(ValueError, match="unknown split"):
        episode_seeds(0, 20, 3, "train")  # training instances are not drawn as evaluation episodes


@pytest.fixture
def instances_made(monkeypatch):
    """Every instance seed any environment generates during the test."""
    from codesign_core.env import core

    made: list[np.ndarray] = []
    original = core.generate_instances

    def recording(seeds, spec):
        made.append(np.atleast_1d(np.asarray(seeds)).copy())
        return original(seeds, spec)

    monkeypatch.setattr(core, "generate_instances", recording)
    return made


def test_every_training_phase_plays_training_instances_only(tmp_path, instances_made):
    """Warm start (OR-Tools teacher), PPO, a round with the planner and a talent search: all on training seeds."""
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({
        "ppo": {"total_decisions": 512}, "imitation": {"decisions": 1024, "teacher": "ortools", "ortools_solutions": 5},
        "self_improvement": {"rounds": 1, "instances": 4, "rollouts": 2, "epochs": 1, "talent_candidates": 3,
                             "talent_spread": 0.3, "planner_instances": 1, "planner_solutions": 5}})
    train(settings, tmp_path / "codesign", boundary=BOUNDARY, seed=1)
    seeds = np.concatenate(instances_made)
    assert seeds.size > 100 and set(instance_split(seeds)) == {"train"}


def test_the_gym_env_draws_training_instances(instances_made):
    from codesign_core.env.gym_env import MRTAFloodEnv

    env = MRTAFloodEnv(talents={"range_km": 9.4, "speed_kmh": 33.0, "capacity": 3})
    for seed in range(5):
        _, info = env.reset(seed=None if seed else 3)
        assert instance_split(info["instance_seed"])[0] == "train"


@pytest.mark.parametrize("split", [None, "dev", "test"])
def test_codesign_evaluate_plays_the_split_it_is_given_dev_by_default(tmp_path, prefect_api, split):
    from codesign_cli.app import main

    out = tmp_path / "evaluation"
    argv = ["evaluate", "--preset", "smoke", "--policy", "nearest", "--talents", "fixed:9.4,33,3", "--scales", "20x2",
            "--episodes", "3", "--executor", "threads", "--out", str(out), *(["--split", split] if split else [])]
    assert main(argv) == 0
    table = read_table(out / "evaluation.parquet", "evaluation")
    assert set(instance_split(table["episode_seed"].to_numpy())) == {split or "dev"}


def test_the_landscape_and_the_rendered_episode_play_dev_instances():
    from codesign_core.evaluation.episode_recorder import episode_instance_seed
    from codesign_core.vocabulary import Scale
    from tasks.evaluate import talent_landscape_task

    assert instance_split(episode_instance_seed(0, Scale(20, 2)))[0] == "dev"
    landscape = talent_landscape_task.fn(BOUNDARY.to_dict(), ["20x2"], 2, 0, 2, False)
    assert isinstance(landscape, pd.DataFrame) and len(landscape)
    with pytest.raises(ValueError, match="unknown split"):
        talent_landscape_task.fn(BOUNDARY.to_dict(), ["20x2"], 2, 0, 2, False, "train")


def test_a_test_run_trains_with_seeds_no_selection_uses(tmp_path):
    from codesign_cli.inputs import finished_run_config
    from codesign_core.learning.ablation import ablation_seeds

    for seed in (0, 5, 999, 2**32 - 1):
        test = resolve_config("quick", None, {"seed": seed}).training_seeds()  # a run's default: the test split
        dev = resolve_config("quick", None, {"seed": seed, "split": "dev"}).training_seeds()
        assert all(s >= TEST_TRAINING_SEEDS_FROM for s in test) and all(s < TEST_TRAINING_SEEDS_FROM for s in dev)
        assert all(s < TEST_TRAINING_SEEDS_FROM for s in ablation_seeds(seed, 3, 5))
    test_run = resolve_config("smoke", None, {"split": "test"})
    (tmp_path / "config.yaml").write_text(test_run.to_yaml())
    previous, cfg = finished_run_config(tmp_path, None)  # what ablate and nested train and play beside it
    assert previous.split == "test" and cfg.split == "dev"
