"""Determinism: the same configuration and seed give bit-identical result files on every run and every
executor, and identical training histories (but for the measured ``wall_s``) in one process set-up.

Each run below is a command into a new folder, which keeps its Prefect task results in its own
``.task-results/``, so nothing is served from a cache: every file is recomputed.
"""

from __future__ import annotations

import pandas as pd
import pytest
import torch

from codesign_cli.app import main
from codesign_core.config import resolve_config
from codesign_core.io import read_table
from codesign_core.learning.checkpoint import latest_checkpoint, load_checkpoint
from codesign_core.learning.training import train


def _recompute(tmp_path, name: str, argv: list[str]):
    out = tmp_path / name
    assert main([*argv, "--out", str(out)]) == 0, name
    results = out / ".task-results"
    assert results.is_dir() and any(results.iterdir()), f"{name}: task results went elsewhere (a cache?)"
    return out


PARETO = ["pareto", "--preset", "smoke", "--seed", "11", "--workers", "2"]
EVALUATE = ["evaluate", "--preset", "smoke", "--policy", "nearest", "--policy", "feas-rnd", "--policy", "ortools",
            "--talents", "fixed:9.4,33,3", "--scales", "20x2,30x3", "--episodes", "4", "--seed", "2"]

# the default suite compares in-process runs and a process pool; Ray (a cluster start, 10-20 s each) is compared
# in `make test-slow`, and a smoke reproduction on Ray runs in the default suite (tests/test_flows.py)
ON_RAY = pytest.param(("ray",), marks=pytest.mark.slow, id="ray")


def _identical_across_executors(tmp_path, argv: list[str], executors: tuple[str, ...], files: tuple[str, ...]):
    """Recompute ``argv`` on threads twice and then on each of ``executors``; every file is byte-identical."""
    runs = {name: _recompute(tmp_path, name, [*argv, "--executor", executor])
            for name, executor in [("threads", "threads"), ("threads-again", "threads"),
                                   *((e, e) for e in executors)]}
    for name, out in runs.items():
        for file in files:
            assert (out / file).read_bytes() == (runs["threads"] / file).read_bytes(), (name, file)
    return runs


@pytest.mark.parametrize("executors", [pytest.param(("processes",), id="processes"), ON_RAY])
def test_pareto_and_boundary_files_are_identical_across_runs_and_executors(prefect_api, tmp_path, executors):
    _identical_across_executors(tmp_path, PARETO, executors, ("pareto.parquet", "boundary.json"))


# the default suite keeps the fronts across executors; the evaluation's (about 12 s) is slow
@pytest.mark.parametrize("executors", [pytest.param(("processes",), id="processes", marks=pytest.mark.slow), ON_RAY])
def test_evaluation_file_is_identical_across_runs_and_executors(prefect_api, tmp_path, executors):
    runs = _identical_across_executors(tmp_path, EVALUATE, executors, ("evaluation.parquet",))
    for out in runs.values():
        assert (out / "completion_20x2.png").is_file() and (out / "evaluation_timing.parquet").is_file()
    table = read_table(runs["threads"] / "evaluation.parquet", "evaluation")
    assert not table["planner_time_capped"].any(), "a capped OR-Tools search would be machine-dependent"
    assert table["policy"].tolist()[:12] == ["nearest"] * 4 + ["feas-rnd"] * 4 + ["ortools"] * 4


def test_training_histories_and_weights_are_identical_in_one_process(tmp_path):
    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 1024}})
    histories, weights = [], []
    for name in ("first", "second"):
        out = tmp_path / name
        history = train(settings, out, pinned_talents=[9.4, 33.0, 3.0], seed=7)
        histories.append(history.drop(columns=["wall_s", "cpu_s"]))
        weights.append(load_checkpoint(latest_checkpoint(out))["policy"])
    pd.testing.assert_frame_equal(histories[0], histories[1])
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][key], weights[1][key]) for key in weights[0])
