"""Prefect tasks of the reproduction that are not stages of their own: baselines, finalization, tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from prefect import task
from prefect.cache_policies import NO_CACHE

from codesign_core.io import read_table, write_table
from codesign_core.learning.trained_policy import TrainedPolicy
from codesign_core.talents.baselines import select_baselines
from codesign_core.talents.finalization import finalize_morphology
from codesign_core.talents.uav_model import MorphologyBounds, UAVConstants
from orchestration.task_results import CACHED


@task(name="learned-talents", cache_policy=NO_CACHE)
def learned_talents(training_dir: str) -> list[float]:
    """The deterministic talents of a trained policy (range km, speed km/h, capacity)."""
    return TrainedPolicy(training_dir).talents.tolist()


@task(name="pick-baselines", cache_policy=NO_CACHE)
def pick_baselines(pareto_path: str, talents: list[float], case: str,
                   same_talents: bool = False) -> dict[str, list[float]]:
    """Baseline talents from the front (paper 4.C), and the co-design's own with ``same_talents``; a kind the
    front cannot offer is left out."""
    front = read_table(Path(pareto_path), "pareto")
    chosen = select_baselines(front, np.asarray(talents), case, strict=False, same_talents=same_talents)
    return {name: t.tolist() for name, t in chosen.items()}


@task(name="finalize-morphology", **CACHED)
def finalize(target: list[float], bounds: dict, uav: dict[str, float], seed: int) -> dict:
    """PSO morphology of target talents (paper eq. 9), as a table row; ``uav`` overrides UAVConstants
    (the run's ``uav:`` configuration, as in the Pareto stage)."""
    design = finalize_morphology(np.asarray(target), MorphologyBounds(tuple(bounds["lower"]), tuple(bounds["upper"])),
                                 UAVConstants(**uav), seed=seed)
    return design.as_row(np.asarray(target))


@task(name="write-run-tables", cache_policy=NO_CACHE)
def write_run_tables(out_dir: str, evaluation: pd.DataFrame, morphology: pd.DataFrame, costs: pd.DataFrame,
                     teams: pd.DataFrame | None = None, generalization: pd.DataFrame | None = None,
                     landscapes: dict[str, pd.DataFrame] | None = None) -> None:
    """The run's tables in ``out_dir``; ``teams`` and ``generalization`` only where they have rows;
    each case's talent landscape in ``<case>/landscape.parquet``."""
    out = Path(out_dir)
    for case, landscape in (landscapes or {}).items():
        write_table(landscape, out / case / "landscape.parquet", "landscape")
    write_table(evaluation, out / "evaluation.parquet", "evaluation")
    write_table(morphology, out / "morphology.parquet", "morphology")
    write_table(costs, out / "costs.parquet", "costs")
    if teams is not None and len(teams):
        write_table(teams, out / "teams.parquet", "teams")
    if generalization is not None and len(generalization):
        write_table(generalization, out / "generalization.parquet", "generalization")
