"""Fixed-talent baselines picked from the Pareto front (paper section 4.C).

Baseline 1 has more capacity and more speed than the co-designed talents; baseline 2 has less capacity
and more range. Both are Pareto points, so each is a competitive best trade-off, better than the
co-design in one or more talents. Among the candidates of each kind we take the one nearest to the
co-designed talents (range and speed normalized by the front's spans), so the comparison isolates the
trade-off rather than an extreme design. SRTA (paper section 4.D) uses one baseline with a higher payload.
Those two are picked *around* the co-design's answer; they say whether its trade-off beats its neighbours'.

A run may add a control that is not in the paper: ``same-talents``, a fixed-talent baseline at the
co-design's own learned talents. It differs from the co-design only in how the allocation policy was
trained (with the talents fixed, as every baseline is, instead of learned with them), so the co-design minus
it measures what learning both together does to the policy.

And a second control, ``sequential``: sequential design done well, the talents a practitioner would fix
before any co-design with a cheap proxy (nearest-feasible flown over every Pareto design of the front and
every point of the boundary's landscape grid, on dev instances; :func:`sequential_design`), then a policy
trained on them. Co-design beats sequential design only if it beats this one.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from codesign_core.vocabulary import TALENT_COLUMNS

#: the fixed-talent baselines of each case picked from the front, by name (``baseline-<name>`` in a run folder)
BASELINE_KINDS: dict[str, tuple[str, ...]] = {"mrta": ("more-capacity-more-speed", "less-capacity-more-range"),
                                              "srta": ("more-capacity",)}
#: the optional control at the co-design's own talents (``baseline-same-talents``)
SAME_TALENTS = "same-talents"
#: the optional control at the talents a cheap proxy picks before any co-design (``baseline-sequential``)
SEQUENTIAL = "sequential"


def baseline_kinds(case: str, same_talents: bool = False, sequential: bool = False) -> tuple[str, ...]:
    """The baselines a run trains for ``case``: those of :data:`BASELINE_KINDS`, then :data:`SAME_TALENTS`
    and :data:`SEQUENTIAL` when the run asks for those controls."""
    return BASELINE_KINDS[case] + ((SAME_TALENTS,) if same_talents else ()) + ((SEQUENTIAL,) if sequential else ())


def sequential_design(scores: pd.DataFrame) -> dict:
    """The sequential designer's pick: of ``scores`` (one row per candidate team and scale: the talents
    columns, ``source`` ("front" or "grid"), ``n_tasks``, ``n_uavs``, ``completion`` of the proxy policy on
    that scale's dev instances), the team with the best completion averaged over the scales (each scale
    weighted equally; the first in talent order on ties). Returns ``{"talents": [R km, v km/h, C],
    "completion", "source", "candidates"}``."""
    if scores.empty:
        raise ValueError("a sequential design needs at least one candidate team")
    keys = [*TALENT_COLUMNS, "source"]
    means = scores.groupby(keys, sort=True, as_index=False)["completion"].mean()
    best = means.iloc[int(np.argmax(means["completion"].to_numpy()))]
    return {"talents": [float(best[c]) for c in TALENT_COLUMNS], "completion": float(best["completion"]),
            "source": str(best["source"]), "candidates": len(means)}


def _nearest(candidates: pd.DataFrame, talents: np.ndarray, front: pd.DataFrame) -> pd.Series:
    span = (front[["range_km", "speed_kmh"]].max() - front[["range_km", "speed_kmh"]].min()).to_numpy()
    span = np.where(span > 0, span, 1.0)
    distance = np.linalg.norm((candidates[["range_km", "speed_kmh"]].to_numpy() - talents[:2]) / span, axis=1)
    return candidates.iloc[int(np.argmin(distance))]


def select_baselines(front: pd.DataFrame, codesign_talents, case: str = "mrta", strict: bool = True,
                     same_talents: bool = False) -> dict[str, np.ndarray]:
    """Baseline talents (range km, speed km/h, capacity) by name (:func:`baseline_kinds` order). If the front
    has no design of a kind, raise ``ValueError`` (``strict``) or leave that kind out. ``same_talents``: also
    :data:`SAME_TALENTS`, the co-design's talents themselves (always offered)."""
    talents = np.asarray(codesign_talents, dtype=float)
    r, v, c = talents
    if case == "mrta":
        kinds = {"more-capacity-more-speed": (front["capacity"] > c) & (front["speed_kmh"] > v),
                 "less-capacity-more-range": (front["capacity"] < c) & (front["range_km"] > r)}
    elif case == "srta":
        kinds = {"more-capacity": front["capacity"] > c}
    else:
        raise ValueError(f"unknown case '{case}'")
    assert tuple(kinds) == BASELINE_KINDS[case]  # the names a run folder's progress counts on
    chosen = {}
    for name, mask in kinds.items():
        if not mask.any():
            if not strict:
                continue
            raise ValueError(f"the Pareto front has no design with {name.replace('-', ' ')} than {talents.tolist()}")
        row = _nearest(front[mask], talents, front)
        chosen[name] = row[list(TALENT_COLUMNS)].to_numpy(dtype=float)
    if same_talents:
        chosen[SAME_TALENTS] = talents.copy()
    return chosen


def same_team(a, b, tolerance: float = 0.01) -> bool:
    """Whether teams ``a`` and ``b`` (range km, speed km/h, capacity) are one design: range and speed within
    ``tolerance``, the same packages (a Pareto design and the co-design's talents just inside its corner)."""
    return (abs(float(a[0]) - float(b[0])) <= tolerance and abs(float(a[1]) - float(b[1])) <= tolerance
            and round(float(a[2])) == round(float(b[2])))
