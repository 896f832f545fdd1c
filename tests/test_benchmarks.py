"""The benchmark scripts run and print one JSON line with their documented keys (timings not asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str) -> dict:
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], capture_output=True,
                            text=True, timeout=300, check=True, cwd=ROOT)
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout
    return json.loads(lines[0])


def test_env_throughput_benchmark_prints_its_figures():
    out = _run("env_throughput.py", "--quick", "--repeats", "1")
    assert {"batched_decisions_per_s", "gym_decisions_per_s", "heuristics_eval_s"} <= set(out)
    assert out["batched_decisions_per_s"] > 0 and out["gym_decisions_per_s"] > 0


def test_pareto_stage_benchmark_prints_its_figures():
    out = _run("pareto_stage.py", "--runs", "2", "--pop-size", "40", "--generations", "5", "--repeats", "1")
    assert {"core_sequential_wall_s", "core_process_pool_wall_s", "pareto_points"} <= set(out)


def test_invariant_soak_benchmark_reports_what_it_checked():
    out = _run("invariant_soak.py", "--batches", "1", "--batch-size", "8")
    assert out["violations"] == 0 and out["episodes"] == 2 * 4 * 3 * 8
    assert out["decisions"] > 0 and out["feasibility_mask"]["steps_checked"] > 0


@pytest.mark.slow  # about 10 s; the default suite keeps its refusal of a scale over the limit
def test_scale_latency_benchmark_prints_latency_and_memory_per_scale_and_policy():
    out = _run("scale_latency.py", "--scales", "20x2,30x3", "--episodes", "2")
    assert out["benchmark"] == "scale_latency" and set(out["scales"]) == {"20x2", "30x3"}
    for policies in out["scales"].values():
        assert set(policies) == {"nearest", "learned"}
        for figures in policies.values():
            assert {"ms_per_decision", "step_ms", "decisions", "peak_mib", "peak_mib_per_episode"} <= set(figures)
            assert figures["ms_per_decision"] > 0 and figures["decisions"] > 0 and figures["peak_mib"] >= 0
        assert policies["learned"]["encode_s"] >= 0


def test_scale_latency_benchmark_refuses_a_scale_over_the_limit():
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "scale_latency.py"), "--scales", "2000x5"],
                            capture_output=True, text=True, timeout=120, check=False, cwd=ROOT)
    assert result.returncode == 2 and "'2000x5' is too large" in result.stderr and not result.stdout


@pytest.mark.slow  # three fresh Prefect processes, each starting a temporary server: about 30 s
def test_small_command_benchmark_compares_a_bare_flow_with_the_command():
    out = _run("small_command.py", "--repeats", "1", "--episodes", "2")
    assert {"bare_flow_wall_s", "evaluate_wall_s", "difference_s"} <= set(out)
    assert out["bare_flow_wall_s"] > 0 and out["evaluate_wall_s"] > 0
    assert out["difference_s"] == round(out["evaluate_wall_s"] - out["bare_flow_wall_s"], 2)


def test_self_improvement_round_benchmark_prints_both_phases():
    out = _run("self_improvement_round.py", "--instances", "8", "--rollouts", "4", "--epochs", "1", "--tasks", "12",
               "--uavs", "2")
    assert out["episodes_played"] == 32 and out["kept_decisions"] > 0
    assert out["collect_s"] > 0 and out["clone_s"] > 0 and 0 <= out["greedy_completion"] <= out["best_completion"]


def test_team_swap_flies_every_policy_on_every_team(tmp_path):
    from benchmarks.team_swap import team_swap
    from codesign_core.config import resolve_config
    from codesign_core.learning.training import train

    settings = resolve_config("smoke").training.updated({"ppo": {"total_decisions": 512}})
    train(settings, tmp_path / "a", pinned_talents=(9.4, 33.0, 3), seed=1)
    train(settings, tmp_path / "b", pinned_talents=(8.0, 35.0, 5), seed=2)
    rows = team_swap([str(tmp_path / "a"), str(tmp_path / "b")], "12x2", episodes=4)
    assert len(rows) == 4 and {(r["policy"][-1], r["team"][-1]) for r in rows} == {
        ("a", "a"), ("a", "b"), ("b", "a"), ("b", "b")}
    assert next(r["talents"] for r in rows if r["team"].endswith("b")) == [8.0, 35.0, 5.0]
    assert all(0.0 <= r["completion"] <= 1.0 and r["episodes"] == 4 for r in rows)
