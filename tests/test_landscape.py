"""The talent landscape: the greedy rule over a grid of the boundary, on fixed instances."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from codesign_core.evaluation.harness import evaluate_chunk
from codesign_core.evaluation.landscape import (
    boundary_grid,
    landscape_over_scales,
    share_of_grid_below,
    talent_landscape,
)
from codesign_core.vocabulary import Scale
from tests.helpers import HAND_MADE


def test_the_grid_covers_the_unit_square_and_decodes_like_the_boundary():
    grid = boundary_grid(HAND_MADE, 4)
    assert len(grid) == 16 and grid["y1"].is_monotonic_increasing
    assert set(grid["y1"]) == set(grid["y2"]) == set(np.linspace(0, 1, 4))
    decoded = HAND_MADE.decode(grid[["y1", "y2"]].to_numpy())
    assert np.allclose(grid["range_km"], decoded["range_km"]) and (grid["capacity"] == decoded["capacity"]).all()
    assert grid["range_km"].min() == 4.0 and grid["range_km"].max() == 14.0
    with pytest.raises(ValueError, match="at least 2 points"):
        boundary_grid(HAND_MADE, 1)


def test_each_point_is_the_greedy_rule_on_the_same_instances():
    scales = [Scale(10, 2), Scale(12, 3)]
    seeds = {scale: np.arange(5) + 100 * scale.n_tasks for scale in scales}
    landscape = talent_landscape(HAND_MADE, scales, seeds, 3)
    assert len(landscape) == 9 * 2 and (landscape["episodes"] == 5).all()
    point = landscape[(landscape["n_tasks"] == 12) & (landscape["y1"] == 0.5) & (landscape["y2"] == 1.0)].iloc[0]
    talents = point[["range_km", "speed_kmh", "capacity"]].to_numpy(dtype=float)
    alone = evaluate_chunk("nearest", Scale(12, 3), talents, seeds[Scale(12, 3)])
    assert np.isclose(point["completion"], alone["completion_rate"].mean())
    assert landscape.equals(talent_landscape(HAND_MADE, scales, seeds, 3))  # deterministic


def test_scales_are_averaged_and_the_share_of_points_beaten_counts_ties_half():
    landscape = pd.DataFrame({"y1": [0, 0, 1, 1], "y2": [0, 0, 0, 0], "range_km": [5, 5, 9, 9],
                              "speed_kmh": [30, 30, 28, 28], "capacity": [3, 3, 2, 2], "n_tasks": [50, 100] * 2,
                              "n_uavs": [5, 10] * 2, "episodes": 4, "completion": [0.6, 0.8, 0.9, 0.9]})
    averaged = landscape_over_scales(landscape)
    assert averaged["completion"].tolist() == pytest.approx([0.7, 0.9])
    assert share_of_grid_below(landscape, 0.95) == 1.0
    assert share_of_grid_below(landscape, 0.9) == 0.75  # above 0.7, level with 0.9
    assert share_of_grid_below(landscape, 0.5) == 0.0
