"""Nested co-design (docs/design.md §8): candidate designs spread over the front, ranking and cost ratio."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from codesign_core.learning.nested import nested_comparison, spread_designs


def _front() -> pd.DataFrame:
    r = np.linspace(5, 12, 15)
    return pd.DataFrame({"range_km": r, "speed_kmh": 40 - r, "capacity": np.round(9 - r / 2)})


def test_spread_designs_are_distinct_spread_and_deterministic():
    front = _front()
    picked = spread_designs(front, 3)
    assert len(picked.drop_duplicates()) == 3 and picked.equals(spread_designs(front, 3))
    assert picked["range_km"].iloc[0] == pytest.approx(front["range_km"].iloc[7])  # the centre first
    assert {front["range_km"].min(), front["range_km"].max()} <= set(picked["range_km"])  # then the extremes
    with pytest.raises(ValueError, match="fewer than"):
        spread_designs(front, 99)


def _evaluation(rates: dict[str, list[float]], talents: dict[str, list[float]]) -> pd.DataFrame:
    rows = []
    for policy, values in rates.items():
        for seed, rate in enumerate(values):
            rows.append({"policy": policy, **dict(zip(("range_km", "speed_kmh", "capacity"), talents[policy])),
                         "n_tasks": 50, "n_uavs": 5, "episode_seed": seed, "completion_rate": rate,
                         "reachability_bound": 48})
    return pd.DataFrame(rows)


def test_comparison_ranks_candidates_and_measures_cost():
    talents = {"codesign": [9.0, 31.0, 4.0], "candidate-0": [8.5, 31.5, 4.0], "candidate-1": [12.0, 28.0, 3.0]}
    evaluation = _evaluation({"codesign": [0.9, 0.92, 0.88], "candidate-0": [0.85, 0.9, 0.86],
                              "candidate-1": [0.7, 0.72, 0.71]}, talents)
    table, summary = nested_comparison(evaluation, "codesign",
                                       {k: np.array(v) for k, v in talents.items() if k != "codesign"},
                                       {"codesign": 100.0, "candidate-0": 80.0, "candidate-1": 90.0}, _front())
    assert summary["best_candidate"] == "candidate-0" and summary["best_is_nearest_candidate"]
    assert summary["cost_ratio"] == pytest.approx(1.7)
    assert summary["codesign_minus_best_candidate"] == pytest.approx(0.03)
    assert table.set_index("policy")["rank_among_candidates"].to_dict()["candidate-1"] == 2
    json.dumps(summary)  # the summary is written as JSON


@pytest.mark.slow
def test_nested_command_on_a_smoke_run(prefect_api, tmp_path):
    from codesign_cli.app import main
    from codesign_core.io import read_table

    run = tmp_path / "run"
    assert main(["run", "--preset", "smoke", "--out", str(run)]) == 0
    assert main(["lab", "nested", str(run), "--candidates", "2"]) == 0
    table = read_table(run / "nested" / "nested.parquet", "nested")
    assert set(table["policy"]) == {"codesign", "candidate-0", "candidate-1"}
    summary = json.loads((run / "nested" / "summary.json").read_text())
    assert summary["candidates"] == 2 and summary["cost_ratio"] > 0
    assert "## Nested co-design" in (run / "report.md").read_text()
