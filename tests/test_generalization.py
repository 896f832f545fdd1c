"""Generalization scales (evaluation.generalization_scales): their configuration and the report's table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign_core.config import ConfigError, resolve_config
from codesign_core.reporting.report_sections import generalization_markdown
from codesign_core.reporting.tables import generalization_table


def test_the_generalization_evaluation_is_the_runs_evaluation_at_its_own_scales():
    paper = resolve_config("paper").evaluation
    assert paper.generalization_scales == ["300x30", "500x50", "1000x100"]
    general = paper.generalization()
    assert general.scales == paper.generalization_scales and general.episodes == paper.generalization_episodes
    assert general.ortools_episodes == paper.generalization_ortools_episodes and general.generalization_scales == []
    assert resolve_config("quick").evaluation.generalization_scales == paper.generalization_scales
    with pytest.raises(ConfigError, match="too large"):
        resolve_config("quick", None, {"evaluation": {"generalization_scales": ["2000x20"]}})
    both = resolve_config("quick", None, {"evaluation": {"scales": ["300x30", "1000x100"]}}).evaluation
    assert both.scales == ["300x30", "1000x100"]  # a scale may also be a generalization scale
    with pytest.raises(ConfigError, match="chunk_size of at most 76"):  # the largest scale of either list counts
        resolve_config("quick", None, {"evaluation": {"generalization_scales": ["1000x100"], "chunk_size": 80}})


def _rows(policy: str, seed: int, episodes: range, completion: float, capped: bool = False) -> pd.DataFrame:
    return pd.DataFrame({"case": "mrta", "training_seed": seed, "policy": policy, "n_tasks": 300, "n_uavs": 30,
                         "episode_seed": list(episodes), "completion_rate": completion, "reachability_bound": 270,
                         "planner_time_capped": capped})


def test_the_table_pairs_codesign_and_nearest_and_shows_ortools_on_its_instances():
    table = pd.concat([_rows("codesign", s, range(4), 0.80 + 0.01 * s) for s in (0, 1)]
                      + [_rows("nearest", s, range(4), 0.78) for s in (0, 1)]
                      + [_rows("ortools", 0, range(1), 0.90, capped=True)], ignore_index=True)
    [row] = generalization_table(table, resamples=200).to_dict("records")
    assert row["episodes"] == 8 and np.isclose(row["codesign"], 0.805) and np.isclose(row["nearest"], 0.78)
    assert np.isclose(row["difference"], 0.025) and row["difference_low"] <= 0.025 <= row["difference_high"]
    assert row["ortools_instances"] == 1 and row["ortools_capped"] == 1 and np.isclose(row["ortools"], 0.90)
    assert np.isclose(row["codesign_on_ortools_instances"], 0.80) and np.isclose(row["bound"], 0.9)
    text = "\n".join(generalization_markdown(generalization_table(table, resamples=200)))
    assert "## Generalization beyond the training scale" in text and "300/30" in text
    assert "0.900 vs co-design 0.800 on 1, 1 time-capped" in text
