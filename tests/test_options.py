"""Options that no shipped preset or ablation variant sets still reach the code they configure."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from codesign_core.config import RunConfig, TrainingConfig
from codesign_core.talents.uav_model import MRTA_BOUNDS, PACKAGES_INDEX

#: a training small enough to build in a second (12 tasks, 2 UAVs, a narrow network)
TINY = {"n_tasks": 12, "n_uavs": 2, "n_envs": 2, "n_steps": 4, "batch_size": 8, "width": 16, "hops": 1,
        "encoder_layers": 1, "device": "cpu"}
PINNED = (9.4, 33.0, 3)


def test_clip_range_is_ppos_clip_range():
    from codesign_core.learning.training import make_model

    model = make_model(TrainingConfig(**TINY, clip_range=0.07), None, PINNED, env_seed=0)
    assert model.clip_range(1.0) == pytest.approx(0.07)


@pytest.mark.parametrize("log_std", [-2.5, 0.5])
def test_talent_initial_log_std_is_the_talent_networks_first_log_std(log_std):
    from codesign_core.learning.training import make_model
    from codesign_core.talents.boundary import TalentBoundary
    from tests.helpers import BOUNDARY

    assert isinstance(BOUNDARY, TalentBoundary)
    model = make_model(TrainingConfig(**TINY, talent_initial_log_std=log_std), BOUNDARY, None, env_seed=0)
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
    settings = TrainingConfig(**TINY, learning_rate=3e-4, imitation_decisions=64, imitation_learning_rate=own)
    imitation_warm_start(SimpleNamespace(policy=None), settings, None, PINNED, seed=0, out_dir=tmp_path)
    assert seen["learning_rate"] == pytest.approx(expected)
    assert json.loads((tmp_path / "imitation.json").read_text())["learning_rate"] == pytest.approx(expected)


@pytest.mark.parametrize(("own", "expected"), [(None, 3e-4), (2e-5, 2e-5)])
def test_the_rounds_learning_rate_falls_back_to_ppos(own, expected):
    from codesign_core.learning.self_improvement import RoundSettings

    settings = TrainingConfig(**TINY, learning_rate=3e-4, self_improvement_rounds=1,
                              self_improvement_learning_rate=own)
    assert RoundSettings.from_training(settings).learning_rate == pytest.approx(expected)


@pytest.mark.parametrize("scale", [1.0, 2.0, 3.5])
def test_srta_upper_scale_scales_the_mrta_upper_bounds(scale):
    bounds = RunConfig(srta={"upper_scale": scale}).case_bounds("srta")
    expected = np.asarray(MRTA_BOUNDS.upper) * scale
    expected[PACKAGES_INDEX] = np.floor(expected[PACKAGES_INDEX])
    assert np.allclose(bounds.upper, expected)
    assert bounds.lower == MRTA_BOUNDS.lower
