"""The configuration's options: those no shipped preset or ablation variant sets still reach the code they
configure, and a training section written before its groups reads as the grouped one."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from codesign_core.config import FLAT_TRAINING_KEYS, TRAINING_GROUPS, RunConfig, TrainingConfig, resolve_config
from codesign_core.talents.uav_model import MRTA_BOUNDS, PACKAGES_INDEX

#: a training small enough to build in a second (12 tasks, 2 UAVs, a narrow network)
TINY = TrainingConfig(n_tasks=12, n_uavs=2, ppo={"n_envs": 2, "n_steps": 4, "batch_size": 8},
                      network={"width": 16, "hops": 1, "encoder_layers": 1}, execution={"device": "cpu"})
PINNED = (9.4, 33.0, 3)


def test_clip_range_is_ppos_clip_range():
    from codesign_core.learning.training import make_model

    model = make_model(TINY.updated({"ppo": {"clip_range": 0.07}}), None, PINNED, env_seed=0)
    assert model.clip_range(1.0) == pytest.approx(0.07)


@pytest.mark.parametrize("log_std", [-2.5, 0.5])
def test_talent_initial_log_std_is_the_talent_networks_first_log_std(log_std):
    from codesign_core.learning.training import make_model
    from codesign_core.talents.boundary import TalentBoundary
    from tests.helpers import BOUNDARY

    assert isinstance(BOUNDARY, TalentBoundary)
    model = make_model(TINY.updated({"network": {"talent_initial_log_std": log_std}}), BOUNDARY, None, env_seed=0)
    assert np.allclose(model.policy.net.talents.log_std.detach().numpy(), log_std)


@pytest.mark.parametrize(("own", "expected"), [(None, 3e-4), (1e-5, 1e-5)])
def test_the_warm_starts_learning_rate_falls_back_to_ppos(monkeypatch, tmp_path, own, expected):
    from codesign_core.learning import imitation
    from codesign_core.learning.training import imitation_warm_start

    seen = {}

    def fake_warm_start(policy, env, decisions, epochs, batch_size, learning_rate, **_):
        seen["learning_rate"] = learning_rate
        return {"learning_rate": learning_rate}

    monkeypatch.setattr(imitation, "warm_start", fake_warm_start)
    settings = TINY.updated({"ppo": {"learning_rate": 3e-4}, "imitation": {"decisions": 64, "learning_rate": own}})
    imitation_warm_start(SimpleNamespace(policy=None), settings, None, PINNED, seed=0, out_dir=tmp_path)
    assert seen["learning_rate"] == pytest.approx(expected)
    assert json.loads((tmp_path / "imitation.json").read_text())["learning_rate"] == pytest.approx(expected)


@pytest.mark.parametrize(("own", "expected"), [(None, 3e-4), (2e-5, 2e-5)])
def test_the_rounds_learning_rate_falls_back_to_ppos(own, expected):
    settings = TINY.updated({"ppo": {"learning_rate": 3e-4}, "self_improvement": {"rounds": 1, "learning_rate": own}})
    assert settings.rounds_learning_rate == pytest.approx(expected)


@pytest.mark.parametrize("scale", [1.0, 2.0, 3.5])
def test_srta_upper_scale_scales_the_mrta_upper_bounds(scale):
    bounds = RunConfig(srta={"upper_scale": scale}).case_bounds("srta")
    expected = np.asarray(MRTA_BOUNDS.upper) * scale
    expected[PACKAGES_INDEX] = np.floor(expected[PACKAGES_INDEX])
    assert np.allclose(bounds.upper, expected)
    assert bounds.lower == MRTA_BOUNDS.lower


def test_a_flat_training_section_reads_as_its_groups():
    """Configurations, checkpoints and --config files written before the groups name the settings flat."""
    flat = TrainingConfig.model_validate({"n_tasks": 20, "n_envs": 8, "width": 32, "imitation_decisions": 64,
                                          "self_improvement_rounds": 2, "keep_checkpoints": 5})
    assert flat == TrainingConfig(n_tasks=20, ppo={"n_envs": 8}, network={"width": 32}, imitation={"decisions": 64},
                                  self_improvement={"rounds": 2}, execution={"keep_checkpoints": 5})
    assert set(FLAT_TRAINING_KEYS) == {f"{prefix}{name}" for group, model in TRAINING_GROUPS.items()
                                       for prefix in [{"imitation": "imitation_",
                                                       "self_improvement": "self_improvement_"}.get(group, "")]
                                       for name in model.model_fields}


def test_a_flat_layer_merges_with_a_grouped_one_key_by_key(tmp_path):
    old = tmp_path / "old.yaml"
    old.write_text("training:\n  n_epochs: 3\n  self_improvement_rounds: 5\nsrta:\n  training:\n    gae_lambda: 0.9\n")
    cfg = resolve_config("quick", old)
    assert (cfg.training.ppo.n_epochs, cfg.training.ppo.total_decisions) == (3, 204800)  # the rest: the preset's
    assert cfg.training.self_improvement.rounds == 5 and cfg.training.self_improvement.instances == 128
    assert cfg.srta.training["ppo"] == {"target_kl": None, "gae_lambda": 0.9}  # beside the preset's own
    assert cfg.case_training("srta").ppo.gae_lambda == 0.9


def test_a_setting_given_flat_and_grouped_is_refused():
    with pytest.raises(ValueError, match="n_envs and ppo.n_envs are the same setting"):
        TrainingConfig.model_validate({"n_envs": 8, "ppo": {"n_envs": 4}})
