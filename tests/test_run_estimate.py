"""The run's time estimate at its start and its record of stages (codesign_core/run_estimate.py)."""

from __future__ import annotations

from codesign_core.config import resolve_config
from codesign_core.run_estimate import calibration_factor, estimate_run, record_stage, stage_lines, stage_record


def test_the_estimate_counts_every_training_and_grows_with_the_budgets():
    quick = estimate_run(resolve_config("quick"), workers=2)
    standard = estimate_run(resolve_config("standard"), workers=2)
    # 3 seeds x (MRTA: co-design, 2 rule baselines, same talents, sequential; SRTA: co-design, 1 rule, 2 controls)
    assert quick.trainings == standard.trainings == 27
    assert 0 < quick.total_min < standard.total_min
    assert set(quick.stages) == {"fronts and landscape", "trainings", "evaluation", "PSO and report"}
    assert estimate_run(resolve_config("quick"), workers=4).stages["trainings"] < quick.stages["trainings"]
    assert estimate_run(resolve_config("smoke"), workers=2).total_min < quick.total_min / 10
    assert "27 trainings, 2 at a time" in quick.line()


def test_the_calibration_is_a_bounded_factor():
    assert 0.25 <= calibration_factor(repeats=1) <= 4.0


def test_the_stage_record_says_what_ran_what_runs_and_what_is_left():
    estimate = estimate_run(resolve_config("quick"), workers=2)
    record = stage_record(estimate, 1000.0)
    record = record_stage(record, "talent-pareto", 30.0, "fronts and landscape")
    record = record_stage(record, "talent-landscape", 90.0, "trainings")
    record["running_since_unix_s"] = 2000.0
    lines = stage_lines(record, now_unix_s=2600.0)
    assert lines[0].startswith("  fronts and landscape: 2.0 min (estimated")
    assert lines[1].startswith("  trainings: running for 10.0 min, estimated") and "left)" in lines[1]
    assert lines[2].startswith("  evaluation: not started (estimated")
