"""Talent Pareto front (paper eq. 4, docs/design.md §4): maximize all talents subject to g <= 0.

:class:`TalentProblem` is *what* is optimized (pymoo ``Problem``, vectorized over the population);
:func:`run_nsga2` is one NSGA-II run (*how*); :func:`merge_fronts` merges the final populations of the
independent runs and keeps the feasible, non-dominated designs. The runs are independent and pure, so a
caller may execute them in parallel (the Prefect flow does, on Ray or a pool).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from codesign_core.talents.uav_model import (
    MORPHOLOGY_COLUMNS,
    PACKAGES_INDEX,
    MorphologyBounds,
    UAVConstants,
    evaluate,
)
from codesign_core.vocabulary import TALENT_COLUMNS

PARETO_COLUMNS: tuple[str, ...] = (*MORPHOLOGY_COLUMNS, *TALENT_COLUMNS, "run", "seed")


class TalentProblem(Problem):
    """pymoo problem over the morphology box; objectives are the negated talents (pymoo minimizes).

    The package count is integer: the optimizer sees a continuous variable on
    [lower - 0.5, upper + 0.5) that :meth:`decode` rounds to the nearest whole package, so every
    count in the bounds is sampled with equal probability.
    """

    def __init__(self, bounds: MorphologyBounds, constants: UAVConstants = UAVConstants()):
        xl, xu = bounds.xl.copy(), bounds.xu.copy()
        xl[PACKAGES_INDEX] -= 0.5
        xu[PACKAGES_INDEX] += 0.5 - 1e-9
        super().__init__(n_var=len(MORPHOLOGY_COLUMNS), n_obj=len(TALENT_COLUMNS), n_ieq_constr=4, xl=xl, xu=xu)
        self.constants = constants
        self.morphology_bounds = bounds

    def decode(self, x: np.ndarray) -> np.ndarray:
        """Optimizer variables (n, 6) -> physical designs (n, 6) with whole packages inside the bounds."""
        designs = np.array(x, dtype=float, copy=True)
        packages = np.rint(designs[:, PACKAGES_INDEX])
        designs[:, PACKAGES_INDEX] = np.clip(packages, self.morphology_bounds.lower[PACKAGES_INDEX],
                                             self.morphology_bounds.upper[PACKAGES_INDEX])
        return designs

    def _evaluate(self, x, out, *args, **kwargs):
        result = evaluate(self.decode(x), self.constants)
        out["F"] = -result.talents
        out["G"] = result.constraints


def run_nsga2(
    bounds: MorphologyBounds,
    constants: UAVConstants = UAVConstants(),
    *,
    pop_size: int = 120,
    generations: int = 40,
    seed: int = 0,
    run: int = 0,
) -> pd.DataFrame:
    """One NSGA-II run; returns its final population (feasible or not) as a DataFrame.

    Columns: :data:`MORPHOLOGY_COLUMNS`, :data:`TALENT_COLUMNS`, ``feasible`` (all g <= 0), ``run``,
    ``seed``. Deterministic for a given seed.
    """
    if pop_size < 4 or generations < 1:
        raise ValueError(f"need pop_size >= 4 and generations >= 1, got {pop_size} and {generations}")
    problem = TalentProblem(bounds, constants)
    result = minimize(problem, NSGA2(pop_size=pop_size), ("n_gen", generations), seed=int(seed), verbose=False)
    designs = problem.decode(result.pop.get("X"))
    evaluation = evaluate(designs, constants)
    frame = pd.DataFrame(designs, columns=list(MORPHOLOGY_COLUMNS))
    frame["packages"] = frame["packages"].astype("int64")
    for i, name in enumerate(TALENT_COLUMNS):
        frame[name] = evaluation.talents[:, i]
    frame["capacity"] = frame["capacity"].astype("int64")
    frame["feasible"] = (evaluation.constraints <= 0.0).all(axis=1)
    frame["run"] = np.int64(run)
    frame["seed"] = np.int64(seed)
    return frame


def merge_fronts(populations: list[pd.DataFrame]) -> pd.DataFrame:
    """Merge final populations; keep feasible, non-dominated, unique designs (columns :data:`PARETO_COLUMNS`).

    Rows are ordered by (capacity, range, speed) so the table reads the same whatever the run order.
    """
    if not populations:
        raise ValueError("no populations to merge")
    merged = pd.concat(populations, ignore_index=True)
    merged = merged[merged["feasible"]].drop_duplicates(subset=list(MORPHOLOGY_COLUMNS))
    if merged.empty:
        raise ValueError("no feasible design in any run: the bounds admit no design that satisfies g <= 0")
    objectives = -merged[list(TALENT_COLUMNS)].to_numpy(dtype=float)
    front = NonDominatedSorting().do(objectives, only_non_dominated_front=True)
    pareto = merged.iloc[np.sort(front)][list(PARETO_COLUMNS)]
    return pareto.sort_values(["capacity", "range_km", "speed_kmh", "run"], kind="stable").reset_index(drop=True)


def derive_run_seeds(master_seed: int, runs: int) -> list[int]:
    """Independent per-run seeds from one master seed (numpy ``SeedSequence.spawn``)."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    children = np.random.SeedSequence(int(master_seed)).spawn(runs)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def beyond_front_mask(points: np.ndarray, front: np.ndarray) -> np.ndarray:
    """For each talent point (n, m), whether it *dominates* some front point (k, m) (maximization).

    A point that dominates a Pareto point is beyond the front, i.e. not achievable by any morphology.
    Vectorized over points in chunks to bound memory.
    """
    points, front = np.asarray(points, float), np.asarray(front, float)
    beyond = np.zeros(points.shape[0], dtype=bool)
    for start in range(0, points.shape[0], 2048):
        p = points[start : start + 2048, None, :]
        geq = (p >= front[None, :, :]).all(axis=2)
        gt = (p > front[None, :, :]).any(axis=2)
        beyond[start : start + 2048] = (geq & gt).any(axis=1)
    return beyond
