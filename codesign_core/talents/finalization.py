"""Morphology finalization (paper eq. 9, docs/design.md §8): the morphology whose talents are closest to
the learned ones.

    min_X ||(f_M(X) - Y*) / Y*||   s.t.   X_min <= X <= X_max,  g(X) <= 0

solved with pymoo's particle swarm (PSO), which handles the inequality constraints. The only integer
design variable, the package count, *is* the capacity talent in this model, so it is fixed to the target
capacity and the swarm searches the five continuous variables: no mixed-variable encoding is needed,
and the capacity is matched exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymoo.algorithms.soo.nonconvex.pso import PSO
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from codesign_core.talents.uav_model import (
    MORPHOLOGY_COLUMNS,
    PACKAGES_INDEX,
    MorphologyBounds,
    UAVConstants,
    evaluate,
)
from codesign_core.vocabulary import TALENT_COLUMNS

CONTINUOUS = [i for i in range(len(MORPHOLOGY_COLUMNS)) if i != PACKAGES_INDEX]


class MorphologyFinalization(Problem):
    """Relative talent error of the continuous design variables, packages fixed to the target capacity."""

    def __init__(self, target: np.ndarray, bounds: MorphologyBounds, constants: UAVConstants = UAVConstants()):
        self.target = np.asarray(target, dtype=float)
        self.constants = constants
        super().__init__(n_var=len(CONTINUOUS), n_obj=1, n_ieq_constr=4, xl=bounds.xl[CONTINUOUS],
                         xu=bounds.xu[CONTINUOUS])

    def designs(self, x: np.ndarray) -> np.ndarray:
        designs = np.empty((x.shape[0], len(MORPHOLOGY_COLUMNS)))
        designs[:, CONTINUOUS] = x
        designs[:, PACKAGES_INDEX] = self.target[2]
        return designs

    def _evaluate(self, x, out, *args, **kwargs):
        result = evaluate(self.designs(x), self.constants)
        out["F"] = np.linalg.norm((result.talents - self.target) / self.target, axis=1)
        out["G"] = result.constraints


@dataclass(frozen=True)
class FinalDesign:
    """A finalized morphology: design vector (6,), its talents (3,), relative errors (3,), feasibility."""

    morphology: np.ndarray
    talents: np.ndarray
    relative_error: np.ndarray
    feasible: bool

    def as_row(self, target: np.ndarray) -> dict:
        row = {f"target_{name}": float(v) for name, v in zip(TALENT_COLUMNS, target)}
        row |= {name: float(v) for name, v in zip(TALENT_COLUMNS, self.talents)}
        row |= {f"error_{name}": float(v) for name, v in zip(TALENT_COLUMNS, self.relative_error)}
        row |= {name: float(v) for name, v in zip(MORPHOLOGY_COLUMNS, self.morphology)}
        row["error"] = float(np.linalg.norm(self.relative_error))
        row["feasible"] = self.feasible
        return row


def finalize_morphology(target, bounds: MorphologyBounds, constants: UAVConstants = UAVConstants(), *,
                        pop_size: int = 40, generations: int = 100, seed: int = 0) -> FinalDesign:
    """PSO search for the morphology of target talents (range km, speed km/h, capacity packages)."""
    target = np.asarray(target, dtype=float)
    lo, hi = bounds.lower[PACKAGES_INDEX], bounds.upper[PACKAGES_INDEX]
    if target.shape != (3,) or not np.isfinite(target).all() or (target[:2] <= 0).any():
        raise ValueError("target talents must be three finite numbers with range and speed > 0")
    if target[2] != round(target[2]) or not lo <= target[2] <= hi:
        raise ValueError(f"target capacity must be a whole number of packages in [{lo:g}, {hi:g}]")
    problem = MorphologyFinalization(target, bounds, constants)
    result = minimize(problem, PSO(pop_size=pop_size), ("n_gen", generations), seed=int(seed), verbose=False)
    if result.X is None:  # no feasible particle: report the least-violating one
        pop = result.pop
        best = int(np.argmin(np.maximum(pop.get("G"), 0).sum(axis=1)))
        x, feasible = pop.get("X")[best], False
    else:
        x, feasible = result.X, True
    design = problem.designs(np.atleast_2d(x))
    achieved = evaluate(design, constants).talents[0]
    return FinalDesign(design[0], achieved, np.abs(achieved - target) / target, feasible)
