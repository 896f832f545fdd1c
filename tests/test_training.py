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

from codesign_core.io import CorruptFileError, read_table
from codesign_core.training import load_checkpoint
from flows.cli import main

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
    state = load_checkpoint(sorted((out / "checkpoints").glob("*.pt"))[-1])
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
    from codesign_core.evaluation import Scale, evaluate_chunk
    from codesign_core.trained_policy import TrainedPolicy

    run = tmp_path / "codesign"
    assert main(["train", "--preset", "smoke", "--out", str(run)]) == 0
    policy = TrainedPolicy(run)  # a folder: its latest checkpoint
    assert policy.codesign and policy.boundary is not None
    lo, hi = policy.boundary.range_min_km, policy.boundary.range_max_km
    assert lo <= policy.talents[0] <= hi and policy.talents[2] == int(policy.talents[2])
    table = evaluate_chunk(str(run), Scale(20, 2), np.zeros(3), episode_seeds(0, 20, 2, 4))
    assert (table["policy"] == "codesign").all() and (table["range_km"] == policy.talents[0]).all()
    assert (table["n_success"] <= table["reachability_bound"]).all()
    out = tmp_path / "eval"
    assert main(["evaluate", "--preset", "smoke", "--out", str(out), "--policy", str(run), "--policy", "nearest",
                 "--scales", "20x2", "--episodes", "4", "--executor", "threads"]) == 0
    evaluation = read_table(out / "evaluation.parquet", "evaluation")
    assert set(evaluation["policy"]) == {"codesign", "nearest"}
    assert evaluation.groupby("policy")["range_km"].nunique().eq(1).all()
    assert (evaluation["range_km"] == policy.talents[0]).all(), "heuristics play with the learned talents"


def test_pinned_talents_off_the_boundary_warn(prefect_api, tmp_path, capsys):
    from tests.test_pareto_and_boundary import HAND_MADE

    boundary = tmp_path / "boundary.json"
    HAND_MADE.save(boundary)
    out = tmp_path / "off"
    argv = ["train", "--preset", "smoke", "--out", str(out), "--talents", "fixed:20,30,2", "--boundary", str(boundary),
            "--total-decisions", "512"]
    assert main(argv) == 0
    assert "warning: talents fixed:20,30,2 lie outside the boundary model" in capsys.readouterr().err


def test_ray_rollout_workers_train_too(prefect_api, tmp_path):
    out = tmp_path / "ray"
    argv = ["train", "--preset", "smoke", "--out", str(out), "--rollout", "ray", "--rollout-workers", "2",
            "--total-decisions", "1024"]
    assert main(argv) == 0
    history = read_table(out / "training_history.parquet", "training_history")
    assert history["decisions"].tolist() == [512, 1024] and (history["episodes"] > 0).all()
    assert main(["train", "--preset", "smoke", "--out", str(tmp_path / "x"), "--rollout", "ray",
                 "--rollout-workers", "3"]) == 2  # 8 envs do not split over 3 workers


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
