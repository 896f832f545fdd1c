"""The talent landscape: how well a fixed policy does across the talent boundary.

The boundary (paper eq. 7-8, :class:`~codesign_core.talents.boundary.TalentBoundary`) maps the unit
square ``y = (y1, y2)`` onto the best-trade-off talents: ``y1`` places the flight range between the
front's shortest and longest, ``y2`` the speed inside the band allowed at that range, and the capacity
follows from the surface. :func:`talent_landscape` lets one policy (nearest-feasible by default, the
strongest greedy rule) fly every point of an ``N x N`` grid of that square on the same instances, so the
report can show where on the boundary the co-design's and the baselines' talents lie, and what the best
grid point gives the same policy. It is a proxy: a learned policy's lift over the greedy rule may
differ from team to team (the report's "Talents or policy" table measures it for the trained teams).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from codesign_core.evaluation.harness import evaluate_chunk
from codesign_core.talents.boundary import TalentBoundary
from codesign_core.vocabulary import TALENT_COLUMNS, Scale

#: columns of :func:`talent_landscape`'s table
LANDSCAPE_COLUMNS: tuple[str, ...] = ("y1", "y2", *TALENT_COLUMNS, "n_tasks", "n_uavs", "episodes", "completion")


def boundary_grid(boundary: TalentBoundary, points: int) -> pd.DataFrame:
    """``points x points`` evenly spaced ``y`` in [0, 1]² (``y1`` slowest-varying) and their talents
    (range km, speed km/h, capacity): one row per grid point, ``points**2`` rows."""
    if points < 2:
        raise ValueError(f"a landscape grid needs at least 2 points per side, got {points}")
    axis = np.linspace(0.0, 1.0, points)
    y1, y2 = (values.ravel() for values in np.meshgrid(axis, axis, indexing="ij"))
    talents = boundary.decode(np.column_stack([y1, y2]))
    return pd.DataFrame({"y1": y1, "y2": y2, **{column: talents[column] for column in TALENT_COLUMNS}})


def fly_teams(teams: pd.DataFrame, scales: Sequence[Scale], instance_seeds: dict[Scale, np.ndarray],
              policy: str = "nearest", seed: int = 0, allow_late_arrivals: bool = False) -> pd.DataFrame:
    """Mean completion of ``policy`` (a heuristic) flying each team of ``teams`` (rows with the talent columns,
    any other columns kept), per scale, on that scale's ``instance_seeds`` (the same instances for every team):
    ``teams``' columns plus ``n_tasks``, ``n_uavs``, ``episodes``, ``completion``, one row per team and scale."""
    rows = []
    for scale in scales:
        seeds = np.asarray(instance_seeds[scale], dtype=np.int64)
        for team in teams.to_dict("records"):
            talents = np.array([team[column] for column in TALENT_COLUMNS], dtype=float)
            played = evaluate_chunk(policy, scale, talents, seeds, seed=seed, allow_late_arrivals=allow_late_arrivals)
            rows.append({**team, "n_tasks": scale.n_tasks, "n_uavs": scale.n_uavs, "episodes": len(played),
                         "completion": float(played["completion_rate"].mean())})
    return pd.DataFrame(rows, columns=[*teams.columns, "n_tasks", "n_uavs", "episodes", "completion"])


def talent_landscape(boundary: TalentBoundary, scales: Sequence[Scale], instance_seeds: dict[Scale, np.ndarray],
                     points: int, policy: str = "nearest", seed: int = 0,
                     allow_late_arrivals: bool = False) -> pd.DataFrame:
    """Mean completion of ``policy`` (a heuristic) flying every grid point of :func:`boundary_grid`, per
    scale, on that scale's ``instance_seeds`` (the same instances for every point; the run plays dev ones).
    One row per grid point and scale (columns :data:`LANDSCAPE_COLUMNS`); ``seed`` is the policy's own
    (a deterministic heuristic ignores it); ``allow_late_arrivals`` as in the evaluation. Cost:
    ``points² x len(scales)`` batched episodes of each scale's instances (nearest-feasible: about 25 ms
    for 100 instances of 50 tasks on one core)."""
    table = fly_teams(boundary_grid(boundary, points), scales, instance_seeds, policy, seed, allow_late_arrivals)
    return table[list(LANDSCAPE_COLUMNS)]


def front_teams(front: pd.DataFrame) -> pd.DataFrame:
    """The distinct teams (talent columns) of a Pareto front table, sorted."""
    return front[list(TALENT_COLUMNS)].drop_duplicates().sort_values(list(TALENT_COLUMNS)).reset_index(drop=True)


def landscape_over_scales(landscape: pd.DataFrame) -> pd.DataFrame:
    """Each grid point's completion averaged over the scales (each scale weighted equally), one row per
    point, sorted by ``y1`` then ``y2``."""
    keys = ["y1", "y2", *TALENT_COLUMNS]
    return landscape.groupby(keys, sort=True, as_index=False)["completion"].mean()


def share_of_grid_below(landscape: pd.DataFrame, completion: float) -> float:
    """The share of grid points (scales averaged) whose completion is below ``completion``, ties counted
    half: 1 means better than every point of the grid, 0 worse than every one."""
    values = landscape_over_scales(landscape)["completion"].to_numpy()
    return float(((values < completion).sum() + 0.5 * (values == completion).sum()) / values.size)
