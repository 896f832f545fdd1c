"""Prefect tasks of the talent-Pareto stage (paper stage b).

Cached on their inputs and their source code with persisted results (:data:`orchestration.task_results.CACHED`:
JSON/Parquet, never pickle), so a rerun of the same stage recomputes nothing that finished. Arguments
are plain dicts and numbers so that they hash stably and travel to Ray workers without Prefect-specific
types.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from prefect import task
from prefect.cache_policies import NO_CACHE

from codesign_core.io import write_table
from codesign_core.reporting.figures import plot_talent_front
from codesign_core.talents.boundary import TalentBoundary, fit_boundary
from codesign_core.talents.pareto import merge_fronts, run_nsga2
from codesign_core.talents.uav_model import MorphologyBounds, UAVConstants
from orchestration.task_results import CACHED
from tasks.unchanged_outputs import outputs_are_current, outputs_key, record_outputs


@task(name="nsga2-run", retries=1, **CACHED)
def nsga2_run(bounds: dict, constants: dict, pop_size: int, generations: int, seed: int, run: int) -> pd.DataFrame:
    """One independent NSGA-II run; returns its final population."""
    return run_nsga2(
        MorphologyBounds(lower=tuple(bounds["lower"]), upper=tuple(bounds["upper"])),
        UAVConstants(**constants),
        pop_size=pop_size,
        generations=generations,
        seed=seed,
        run=run,
    )


@task(name="merge-fronts", **CACHED)
def merge_pareto(populations: list[pd.DataFrame]) -> pd.DataFrame:
    """Merge the runs' final populations; final non-dominated sort of the feasible designs."""
    return merge_fronts(populations)


@task(name="fit-boundary", **CACHED)
def fit_talent_boundary(pareto: pd.DataFrame, boundary: dict, surface: dict, seed: int, case: str) -> dict:
    """Fit range bounds, speed quantile band and capacity surface; returns the JSON-ready dict.

    ``surface`` holds the case's ``capacity_degree``, ``capacity_quantile`` and ``capacity_model``.
    """
    fitted = fit_boundary(
        pareto,
        quantiles=tuple(boundary["speed_quantiles"]),
        speed_degree=boundary["speed_degree"],
        capacity_degree=surface["capacity_degree"],
        capacity_quantile=surface["capacity_quantile"],
        capacity_model=surface.get("capacity_model", "surface"),
        beyond_front_samples=boundary["beyond_front_samples"],
        seed=seed,
        case=case,
    )
    return fitted.to_dict()


@task(name="write-pareto-outputs", cache_policy=NO_CACHE)
def write_pareto_outputs(pareto: pd.DataFrame, boundary: dict, out_dir: str, case: str) -> dict[str, str]:
    """Write pareto.parquet, boundary.json and the front figure (atomic writes); returns their paths."""
    out = Path(out_dir)
    fitted = TalentBoundary.from_dict(boundary)
    paths = {
        "pareto": out / "pareto.parquet",
        "boundary": out / "boundary.json",
        "figure": out / "pareto_front.png",
    }
    key = outputs_key(pareto, boundary, case)
    if not outputs_are_current(out, "pareto", key):  # a rerun of a finished stage does not redraw it
        write_table(pareto, paths["pareto"], table="pareto")
        fitted.save(paths["boundary"])
        plot_talent_front(pareto, fitted, paths["figure"], title=f"Talent Pareto front ({case.upper()})")
        record_outputs(out, "pareto", key, paths.values())
    return {key: str(path) for key, path in paths.items()}
