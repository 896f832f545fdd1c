"""Training command: history, checkpoints, resume after SIGKILL, safe loading, bad input."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from codesign_cli.app import main
from codesign_core.io import CorruptFileError, read_table
from codesign_core.learning.checkpoint import load_checkpoint

HISTORY_COLUMNS = {"update", "decisions", "episodes", "mean_reward", "completion_rate", "talent_range_km",
                   "talent_speed_kmh", "talent_capacity", "talent_std_y1", "talent_std_y2", "policy_loss",
                   "value_loss", "wall_s"}


def _codesign(args, env):
    return subprocess.Popen([str(Path(sys.executable).with_name("codesign")), *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def test_sigkill_then_rerun_resumes_without_duplicate_or_missing_updates(prefect_api, tmp_path):
    from prefect.settings import PREFECT_API_URL

    env = {**os.environ, "PREFECT_API_URL": PREFECT_API_URL.value()}
    out = tmp_path / "run"
    args = ["train", "--preset", "smoke", "--out", str(out), "--total-decisions", "6144"]  # 12 updates
    proc = _codesign(args, env)
    deadline = time.time() + 240
    while time.time() < deadline and not (out / "checkpoints" / "update_000003.pt").exists():
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    interrupted = read_table(out / "training_history.parquet", "training_history")
    assert 3 <= interrupted["update"].max() < 12
    rerun = _codesign(args, env)
    assert rerun.wait(timeout=300) == 0, rerun.stderr.read()
    history = read_table(out / "training_history.parquet", "training_history")
    assert history["update"].tolist() == list(range(1, 13))
    assert history["decisions"].tolist() == [512 * k for k in range(1, 13)]
    assert HISTORY_COLUMNS <= set(history.columns)
    assert len(list((out / "checkpoints").glob("update_*.pt"))) == 3  # the most recent ones are kept


def test_fixed_talent_training_keeps_its_talents(prefect_api, tmp_path):
    out = tmp_path / "fixed"
    assert main(["train", "--preset", "smoke", "--out", str(out), "--talents", "fixed:9.4,33,3"]) == 0
    history = read_table(out / "training_history.parquet", "training_history")
    assert (history["talent_range_km"] == 9.4).all() and (history["talent_std_y1"] == 0).all()
    state = load_checkpoint(max((out / "checkpoints").glob("*.pt")))
    assert state["codesign"] is False and state["pinned_talents"] == [9.4, 33.0, 3.0]
    assert main(["train", "--preset", "smoke", "--out", str(out)]) == 2  # a fixed-talent folder is not co-design
    assert main(["train", "--preset", "smoke", "--out", str(out), "--talents", "fixed:9.4,33,4"]) == 2
    assert main(["train", "--preset", "quick", "--out", str(out), "--talents", "fixed:9.4,33,3"]) == 2  # width


class _Exploit:
    def __reduce__(self):
        return (os.system, (f"touch {Path('/tmp/codesign-exploit-marker')}",))


def test_checkpoints_load_safely(tmp_path):
    marker = Path("/tmp/codesign-exploit-marker")
    marker.unlink(missing_ok=True)
    random_bytes = tmp_path / "random.pt"
    random_bytes.write_bytes(os.urandom(4096))
    malicious = tmp_path / "evil.pt"
    malicious.write_bytes(pickle.dumps(_Exploit()))
    import torch

    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    for path in (random_bytes, malicious, foreign, tmp_path / "missing.pt"):
        with pytest.raises(CorruptFileError):
            load_checkpoint(path)
    assert not marker.exists(), "code from a checkpoint was executed"


def test_trained_checkpoints_evaluate_with_their_learned_talents(prefect_api, tmp_path):
    from codesign_core.env.instance import episode_seeds
    from codesign_core.evaluation.harness import evaluate_chunk
    from codesign_core.learning.trained_policy import TrainedPolicy
    from codesign_core.vocabulary import Scale

    run = tmp_path / "codesign"
    assert main(["train", "--preset", "smoke", "--out", str(run)]) == 0
    policy = TrainedPolicy(run)  # a folder: its latest checkpoint
    assert policy.codesign and policy.boundary is not None
    lo, hi = policy.boundary.range_min_km, policy.boundary.range_max_km
    assert lo <= policy.talents[0] <= hi and policy.talents[2] == int(policy.talents[2])
    table = evaluate_chunk(str(run), Scale(20, 2), np.zeros(3), episode_seeds(0, 20, 4, "dev"))
    assert (table["policy"] == "codesign").all() and (table["range_km"] == policy.talents[0]).all()
    assert (table["n_success"] <= table["reachability_bound"]).all()
    # best of 8 rollouts: rollout 0 is the greedy one, so no instance completes less; seeded, so repeatable
    seeds = episode_seeds(0, 20, 6, "dev")
    greedy = evaluate_chunk(str(run), Scale(20, 2), np.zeros(3), seeds)
    best = evaluate_chunk(f"{run}@best-of-8", Scale(20, 2), np.zeros(3), seeds, seed=3)
    assert (best["policy"] == "codesign@best-of-8").all() and (best["policy_kind"] == "codesign").all()
    assert (best["instance_digest"] == greedy["instance_digest"]).all()
    assert (best["n_success"] >= greedy["n_success"]).all()
    assert (best["n_success"] <= best["reachability_bound"]).all()
    again = evaluate_chunk(f"{run}@best-of-8", Scale(20, 2), np.zeros(3), seeds, seed=3)
    assert again.drop(columns="wall_s").equals(best.drop(columns="wall_s"))
    # the greedy plan on 8 images of each instance (symmetry 0: the instance itself), the best kept
    augmented = evaluate_chunk(f"{run}@aug-8", Scale(20, 2), np.zeros(3), seeds, seed=3)
    assert (augmented["policy"] == "codesign@aug-8").all() and (augmented["policy_kind"] == "codesign").all()
    assert (augmented["instance_digest"] == greedy["instance_digest"]).all()
    assert (augmented["n_success"] >= greedy["n_success"]).all()
    out = tmp_path / "eval"
    assert main(["evaluate", "--preset", "smoke", "--out", str(out), "--policy", str(run), "--policy", "nearest",
                 "--policy", f"{run}@best-of-4", "--policy", "feas-rnd@best-of-4",
                 "--scales", "20x2", "--episodes", "4", "--executor", "threads"]) == 0
    evaluation = read_table(out / "evaluation.parquet", "evaluation")
    assert set(evaluation["policy"]) == {"codesign", "nearest", "codesign@best-of-4", "feas-rnd@best-of-4"}
    assert evaluation.groupby("policy")["range_km"].nunique().eq(1).all()
    assert (evaluation["range_km"] == policy.talents[0]).all(), "heuristics play with the learned talents"


def test_pinned_talents_off_the_boundary_warn(prefect_api, tmp_path, capsys):
    from tests.helpers import HAND_MADE

    boundary = tmp_path / "boundary.json"
    HAND_MADE.save(boundary)
    out = tmp_path / "off"
    argv = ["train", "--preset", "smoke", "--out", str(out), "--talents", "fixed:20,30,2", "--boundary", str(boundary),
            "--total-decisions", "512"]
    assert main(argv) == 0
    assert "warning: talents fixed:20,30,2 lie outside the boundary model" in capsys.readouterr().err


def test_ray_rollout_workers_train_too(prefect_api, tmp_path):
    out = tmp_path / "ray"
    argv = ["train", "--preset", "smoke", "--out", str(out), "--rollout", "ray", "--workers", "2",
            "--total-decisions", "1024"]
    assert main(argv) == 0
    history = read_table(out / "training_history.parquet", "training_history")
    assert history["decisions"].tolist() == [512, 1024] and (history["episodes"] > 0).all()
    assert main(["train", "--preset", "smoke", "--out", str(tmp_path / "x"), "--rollout", "ray",
                 "--workers", "3"]) == 2  # 8 envs do not split over 3 workers


def test_cli_refuses_code_running_checkpoints(tmp_path, capsys):
    marker = Path("/tmp/codesign-exploit-marker")
    marker.unlink(missing_ok=True)
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "update_000001.pt").write_bytes(pickle.dumps(_Exploit()))
    assert main(["evaluate", "--preset", "smoke", "--out", str(tmp_path / "ev"), "--policy", str(run)]) == 2
    assert main(["train", "--preset", "smoke", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.count("error: ") == 2 and "Traceback" not in err
    assert not marker.exists() and not (tmp_path / "ev").exists()


def _assert_same_state(a, b, where="checkpoint"):
    """Bit-identical nested checkpoint contents (tensors with torch.equal)."""
    import torch

    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape, where
        torch.testing.assert_close(a, b, rtol=0, atol=0, equal_nan=True, msg=where)  # exact; NaN where NaN
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            _assert_same_state(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_state(x, y, f"{where}[{i}]")
    else:
        assert a == b or (isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b)), where


@pytest.mark.parametrize("codesign", [True, False])
def test_resume_is_exact_at_every_interruption_point(tmp_path, codesign):
    """Resumed from the checkpoint of update k (1, 2, 4 of 6), training gives the uninterrupted history (but
    wall_s) and a bit-identical final checkpoint: weights, optimizer, episodes in flight, RNG states."""
    import shutil
    import warnings

    import pandas as pd

    from codesign_core.config import resolve_config
    from codesign_core.learning.training import train
    from tests.helpers import BOUNDARY

    settings = resolve_config("smoke").training.updated(
        {"ppo": {"total_decisions": 6 * 512}, "execution": {"checkpoint_every": 1, "keep_checkpoints": 10}})
    talents = {"boundary": BOUNDARY} if codesign else {"pinned_talents": [9.4, 33.0, 3.0]}
    full = train(settings, tmp_path / "full", seed=3, **talents).drop(columns=["wall_s", "cpu_s"])
    assert full["update"].tolist() == list(range(1, 7))
    final = load_checkpoint(tmp_path / "full" / "checkpoints" / "update_000006.pt")
    for k, how in ((1, "crash"), (2, "budget"), (4, "crash")):
        out = tmp_path / f"resumed-{k}"
        if how == "budget":  # the run stops at k updates, and is then given the full budget
            train(settings.updated({"ppo": {"total_decisions": k * 512}}), out, seed=3, **talents)
        else:  # a crash after the checkpoint of update k (history already has later rows: they are cut)
            shutil.copytree(tmp_path / "full", out)
            for path in (out / "checkpoints").glob("update_*.pt"):
                if int(path.stem.split("_")[1]) > k:
                    path.unlink()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            resumed = train(settings, out, seed=3, **talents).drop(columns=["wall_s", "cpu_s"])
        assert not [w for w in caught if "rollout state" in str(w.message)], f"k={k}: not an exact resume"
        pd.testing.assert_frame_equal(resumed, full, obj=f"history resumed after update {k}")
        resumed_final = load_checkpoint(out / "checkpoints" / "update_000006.pt")
        for state in (resumed_final, final):  # training draws nothing from Python's RNG, but other libraries'
            state["rollout"].pop("python_rng", None)  # threads in this process (Prefect's, Ray's) may
        _assert_same_state(resumed_final, final, f"k={k}")


@pytest.mark.parametrize("change", ["dropped", "malformed", "other n_envs"])
def test_checkpoint_without_a_fitting_rollout_state_still_resumes(tmp_path, change):
    """Checkpoints from before the rollout state (or with one that does not fit) resume as they used to:
    weights and counters restored, episodes restarted, with a warning."""
    import io
    import warnings

    import torch

    from codesign_core.config import resolve_config
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 2 * 512}})
    out = tmp_path / "old"
    train(settings, out, pinned_talents=[9.4, 33.0, 3.0])
    path = out / "checkpoints" / "update_000002.pt"
    state = load_checkpoint(path)
    assert "rollout" in state
    if change == "dropped":
        del state["rollout"]  # as written before checkpoints held the rollout state
    elif change == "malformed":
        state["rollout"] = {**state["rollout"], "env": {"core": {"done": torch.zeros(3)}}, "numpy_rng": 7}
    buffer = io.BytesIO()
    torch.save(state, buffer)
    path.write_bytes(buffer.getvalue())
    n_envs = 4 if change == "other n_envs" else settings.ppo.n_envs
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        history = train(settings.updated({"ppo": {"total_decisions": 3 * 512, "n_envs": n_envs}}), out,
                        pinned_talents=[9.4, 33.0, 3.0])
    assert history["update"].tolist() == list(range(1, len(history) + 1)) and len(history) >= 3
    assert history["decisions"].iloc[-1] >= 3 * 512 and history["episodes"].iloc[-1] > 0
    assert any("rollout state" in str(w.message) for w in caught)


def test_a_checkpoint_older_than_a_network_setting_resumes_with_its_default_only(tmp_path, monkeypatch):
    from codesign_core.config import TrainingConfig
    from codesign_core.learning import checkpoint

    saved = TrainingConfig().model_dump(mode="json")
    del saved["network"]["peer_race_summary"]  # written before the setting existed
    monkeypatch.setattr(checkpoint, "latest_checkpoint", lambda folder: tmp_path / "update_000001.pt")
    monkeypatch.setattr(checkpoint, "load_checkpoint", lambda path: {"codesign": True, "settings": saved})
    (tmp_path / "training_history.parquet").touch()  # a training writes its history before each checkpoint
    checkpoint.check_resumable(tmp_path, True, None, TrainingConfig())
    with pytest.raises(ValueError, match="other network.peer_race_summary"):
        checkpoint.check_resumable(tmp_path, True, None, TrainingConfig(network={"peer_race_summary": True}))


def test_a_checkpoint_of_the_flat_training_section_resumes_as_its_grouped_settings(tmp_path, monkeypatch):
    """Checkpoints written before the training section's groups hold flat settings (``width``, ``n_envs``)."""
    from codesign_core.config import FLAT_TRAINING_KEYS, TrainingConfig
    from codesign_core.learning import checkpoint

    grouped = TrainingConfig(network={"width": 64}).model_dump(mode="json")
    flat = {key: grouped[group][name] for key, (group, name) in FLAT_TRAINING_KEYS.items()}
    flat |= {key: grouped[key] for key in ("n_tasks", "n_uavs", "seeds")}
    monkeypatch.setattr(checkpoint, "latest_checkpoint", lambda folder: tmp_path / "update_000001.pt")
    monkeypatch.setattr(checkpoint, "load_checkpoint", lambda path: {"codesign": True, "settings": flat})
    (tmp_path / "training_history.parquet").touch()
    checkpoint.check_resumable(tmp_path, True, None, TrainingConfig(network={"width": 64}))
    with pytest.raises(ValueError, match="other network.width"):
        checkpoint.check_resumable(tmp_path, True, None, TrainingConfig())
