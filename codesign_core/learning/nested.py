"""Nested co-design, the brute-force alternative the paper estimates but never runs (docs/design.md §8).

Nested: an outer search over Pareto designs, each evaluated by an inner fixed-talent training and an
evaluation; the best design wins. Decomposed (the paper): one talent-infused training learns the talents
and the behaviour together. At a budget this machine can run, the outer search here is a spread sample
of ``k`` Pareto designs (:func:`spread_designs`), a lower bound on what an outer optimizer would spend
(the paper's estimate with NSGA-II as the outer loop: 272 h against 10 h 5 min).

:func:`nested_comparison` answers the two questions: the cost ratio (inner training time summed over
the candidates / the co-design training time) and whether both find the same best talents.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from codesign_core.errors import InputError
from codesign_core.evaluation.harness import paired_difference, summarize
from codesign_core.vocabulary import TALENT_COLUMNS

#: the paper's estimate (section 4.G): nested co-design with an NSGA-II outer loop, and the decomposed run
PAPER_NESTED_HOURS = 272.0
PAPER_DECOMPOSED_HOURS = 10.0 + 5.0 / 60.0


def _normalized(front: pd.DataFrame, talents: np.ndarray) -> np.ndarray:
    values = front[list(TALENT_COLUMNS)].to_numpy(dtype=float)
    low, span = values.min(axis=0), np.ptp(values, axis=0)
    return (np.asarray(talents, dtype=float) - low) / np.where(span > 0, span, 1.0)


def spread_designs(front: pd.DataFrame, k: int) -> pd.DataFrame:
    """``k`` Pareto designs spread over the front: farthest-point sampling in the talent space
    normalized by the front's spans, from the design nearest the front's centre (deterministic)."""
    if k < 1:
        raise InputError("the nested search needs at least one candidate design")
    unique = front.drop_duplicates(subset=list(TALENT_COLUMNS)).reset_index(drop=True)
    if k > len(unique):
        raise InputError(f"the front has {len(unique)} distinct designs, fewer than the {k} candidates asked for")
    points = _normalized(unique, unique[list(TALENT_COLUMNS)].to_numpy(dtype=float))
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < k:
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return unique.iloc[chosen].reset_index(drop=True)


def nested_comparison(evaluation: pd.DataFrame, codesign: str, candidates: dict[str, np.ndarray],
                      training_wall_s: dict[str, float], front: pd.DataFrame,
                      seed: int = 0) -> tuple[pd.DataFrame, dict]:
    """Rank the nested candidates by mean completion and compare the best with the co-design.

    Args:
        evaluation: rows of the co-design (policy ``codesign``) and every candidate on the same instances.
        codesign: the co-design's policy label.
        candidates: candidate policy label -> its talents (range km, speed km/h, capacity).
        training_wall_s: policy label -> wall seconds of its training.
        front: the Pareto front the candidates were drawn from (for the normalized talent distance).

    Returns:
        (one row per policy: talents, mean completion with its 95 % interval, training seconds, rank),
        and a summary dict (best candidate, talent distance, paired completion difference, cost ratio).
    """
    summary = summarize(evaluation, seed=seed).set_index("policy")
    learned = evaluation.loc[evaluation["policy"] == codesign, list(TALENT_COLUMNS)].iloc[0].to_numpy(dtype=float)
    rows = []
    for policy, talents in {codesign: learned, **candidates}.items():
        stats = summary.loc[policy]
        rows.append({"policy": policy, "kind": "co-design" if policy == codesign else "nested candidate",
                     **dict(zip(TALENT_COLUMNS, np.asarray(talents, dtype=float))), "episodes": int(stats["episodes"]),
                     "mean": stats["mean"], "ci_low": stats["ci_low"], "ci_high": stats["ci_high"],
                     "training_wall_s": float(training_wall_s[policy])})
    table = pd.DataFrame(rows)
    nested = table[table["kind"] == "nested candidate"].sort_values("mean", ascending=False, kind="stable")
    table["rank_among_candidates"] = table["policy"].map({p: i + 1 for i, p in enumerate(nested["policy"])})
    best = nested.iloc[0]
    best_talents = best[list(TALENT_COLUMNS)].to_numpy(dtype=float)
    distances = {p: float(np.linalg.norm(_normalized(front, learned) - _normalized(front, t)))
                 for p, t in candidates.items()}
    difference = paired_difference(evaluation, codesign, best["policy"], seed=seed).iloc[0]
    nested_s = float(nested["training_wall_s"].sum())
    result = {
        "candidates": len(candidates),
        "best_candidate": best["policy"],
        "best_candidate_talents": best_talents.tolist(),
        "codesign_talents": learned.tolist(),
        "talent_distance_to_best": distances[best["policy"]],  # in units of the front's spans
        "best_is_nearest_candidate": min(distances, key=distances.get) == best["policy"],
        "codesign_minus_best_candidate": float(difference["mean_difference"]),
        "codesign_minus_best_candidate_ci": [float(difference["ci_low"]), float(difference["ci_high"])],
        "nested_training_s": nested_s,
        "codesign_training_s": float(training_wall_s[codesign]),
        "cost_ratio": nested_s / float(training_wall_s[codesign]),
        "paper_estimated_cost_ratio": PAPER_NESTED_HOURS / PAPER_DECOMPOSED_HOURS,
    }
    return table, result
