"""Prefect tasks of the evaluation stage: one cached task per chunk of episodes, then the outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from prefect import task
from prefect.cache_policies import NO_CACHE

from codesign_core.evaluation.harness import EVALUATION_COLUMNS, TIMING_COLUMNS, evaluate_chunk, summarize
from codesign_core.evaluation.ortools_planner import PlannerConfig
from codesign_core.io import write_table
from codesign_core.reporting.figures import plot_completion_boxes
from codesign_core.vocabulary import Scale
from orchestration.task_results import CACHED, cached_without
from tasks.unchanged_outputs import outputs_are_current, outputs_key, record_outputs


@task(name="evaluate-chunk", retries=2, **cached_without("policy"))
def evaluate_episodes(policy: str, policy_label: str, n_tasks: int, n_uavs: int, talents: list[float],
                      seeds: list[int], seed: int, allow_late_arrivals: bool, ortools_solution_limit: int,
                      ortools_time_limit_s: float, policy_fingerprint: str,
                      columns: tuple[str, ...] = EVALUATION_COLUMNS, device: str = "cpu") -> pd.DataFrame:
    """Play one chunk of episodes with one policy (cached: a rerun skips finished chunks).

    ``policy``: the word or the checkpoint path to play (an absolute path, so that a worker on another
    node finds it); it is not part of the cache key. What identifies the work is ``policy_label`` (the
    evaluation table's label: the word, or the training folder's name, with its ``@`` suffix) and
    ``policy_fingerprint`` (a checkpoint's SHA-256, empty for a word): a retrained checkpoint is evaluated
    anew, the same checkpoint reached through another path is not. ``columns`` (the table's layout, which
    callers pass explicitly) is part of the key too, so a table of another version of codesign is
    evaluated anew.
    """
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if tuple(columns) != EVALUATION_COLUMNS:
        raise ValueError(f"this codesign writes the evaluation columns {EVALUATION_COLUMNS}, not {tuple(columns)}")
    return evaluate_chunk(policy, Scale(n_tasks, n_uavs), np.asarray(talents), np.asarray(seeds, dtype=np.int64),
                          seed=seed, allow_late_arrivals=allow_late_arrivals,
                          planner=PlannerConfig(solution_limit=ortools_solution_limit,
                                                time_limit_s=ortools_time_limit_s), device=device)


@task(name="talent-landscape", **CACHED)
def talent_landscape_task(boundary: dict, scales: list[str], episodes: int, master_seed: int, points: int,
                          allow_late_arrivals: bool, split: str = "dev") -> pd.DataFrame:
    """Nearest-feasible over a ``points x points`` grid of the boundary (``TalentBoundary.to_dict()``) on
    ``episodes`` instances of ``split`` at each scale (cached: :mod:`codesign_core.evaluation.landscape`)."""
    from codesign_core.env.instance import episode_seeds
    from codesign_core.evaluation.landscape import talent_landscape
    from codesign_core.talents.boundary import TalentBoundary
    from codesign_core.vocabulary import parse_scales

    parsed = parse_scales(",".join(scales))
    return talent_landscape(TalentBoundary.from_dict(boundary), parsed,
                            {scale: episode_seeds(master_seed, scale.n_tasks, episodes, split) for scale in parsed},
                            points, allow_late_arrivals=allow_late_arrivals)


@task(name="sequential-design", **CACHED)
def sequential_design_task(landscape: pd.DataFrame, front: pd.DataFrame, scales: list[str], episodes: int,
                           master_seed: int, allow_late_arrivals: bool) -> dict:
    """The talents a sequential designer fixes before any co-design
    (:func:`codesign_core.talents.baselines.sequential_design`): nearest-feasible over every Pareto design of
    ``front`` (flown here) and every grid point of ``landscape`` (:func:`talent_landscape_task`'s table), on
    ``episodes`` dev instances of each scale; cached."""
    from codesign_core.env.instance import episode_seeds
    from codesign_core.evaluation.landscape import fly_teams, front_teams
    from codesign_core.talents.baselines import sequential_design
    from codesign_core.vocabulary import TALENT_COLUMNS, parse_scales

    parsed = parse_scales(",".join(scales))
    seeds = {scale: episode_seeds(master_seed, scale.n_tasks, episodes, "dev") for scale in parsed}
    flown = fly_teams(front_teams(front), parsed, seeds, allow_late_arrivals=allow_late_arrivals)
    columns = [*TALENT_COLUMNS, "n_tasks", "n_uavs", "completion"]
    scores = pd.concat([flown[columns].assign(source="front"), landscape[columns].assign(source="grid")],
                       ignore_index=True)
    return sequential_design(scores)


@task(name="write-evaluation", cache_policy=NO_CACHE)
def write_evaluation_outputs(table: pd.DataFrame, out_dir: str) -> dict[str, str]:
    """evaluation.parquet (results), evaluation_timing.parquet (wall seconds per episode),
    evaluation_summary.parquet and one box-plot PNG per scale."""
    out = Path(out_dir)
    paths = {"evaluation": out / "evaluation.parquet", "timing": out / "evaluation_timing.parquet",
             "summary": out / "evaluation_summary.parquet"}
    scales = table[["n_tasks", "n_uavs"]].drop_duplicates().sort_values(["n_tasks", "n_uavs"])
    for n_tasks, n_uavs in scales.itertuples(index=False):
        paths[f"figure_{n_tasks}x{n_uavs}"] = out / f"completion_{n_tasks}x{n_uavs}.png"
    key = outputs_key(table)
    if not outputs_are_current(out, "evaluation", key):  # a rerun of a finished evaluation does not redraw it
        write_table(table[list(TIMING_COLUMNS)], paths["timing"], table="evaluation_timing")
        results = table[list(EVALUATION_COLUMNS)]
        write_table(results, paths["evaluation"], table="evaluation")
        write_table(summarize(results), paths["summary"], table="evaluation_summary")
        for (n_tasks, n_uavs), group in results.groupby(["n_tasks", "n_uavs"], sort=True):
            plot_completion_boxes(group, paths[f"figure_{n_tasks}x{n_uavs}"], f"{n_tasks} tasks, {n_uavs} UAVs")
        record_outputs(out, "evaluation", key, paths.values())
    return {key: str(path) for key, path in paths.items()}
