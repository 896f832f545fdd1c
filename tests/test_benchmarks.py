"""The benchmark scripts run and print one JSON line with their documented keys (timings not asserted)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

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
