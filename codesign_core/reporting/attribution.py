"""What co-design adds: the report's answer, per case, told apart into its steps.

A co-design run ends on a team and a policy. Several things may have put it there, and each has its own
control in the run:

* ``ppo``: talent-infused PPO alone (the paper's mechanism): the co-design's checkpoint at the end of PPO,
  before its rounds searched its talents and cloned its best rollouts (``codesign-ppo``), flying the talents
  PPO learned;
* ``codesign``: the final co-design, after the rounds' talent search, flying its final talents;
* ``same-talents``: a fixed-talent policy trained the same way on the co-design's final talents: if it matches
  the co-design, the gain is the talents, not training the two together;
* ``rule``: the fixed-talent baselines the paper's rule picks from the front around the co-design's team;
* ``sequential``: sequential design done well: a fixed-talent policy trained the same way on the talents a
  cheap proxy (nearest-feasible over every Pareto design and every landscape grid point, on dev instances)
  picks before any co-design.

Per row (:func:`attribution_table`): its mean talents over training seeds, its mean completion, its lead over
nearest-feasible flying its own team (what the learned allocation adds on that team) and the co-design minus
it, each with the crossed seeds x instances interval of
:func:`~codesign_core.evaluation.statistics.paired_seed_difference`, and P(co-design better) over training
seeds with the run counts it rests on. :func:`attribution_sentence` says in words which of them wins.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from codesign_core.evaluation.policies import PPO_ONLY_SUFFIX
from codesign_core.evaluation.statistics import improvement_table, paired_seed_difference
from codesign_core.reporting.teams import TEAM_HEURISTIC
from codesign_core.talents.baselines import SAME_TALENTS, SEQUENTIAL
from codesign_core.vocabulary import TALENT_COLUMNS

#: columns of :func:`attribution_table`
ATTRIBUTION_COLUMNS: tuple[str, ...] = (
    "step", "policy", "seeds", *TALENT_COLUMNS, "completion",
    "minus_nearest", "minus_nearest_low", "minus_nearest_high",
    "codesign_minus", "codesign_minus_low", "codesign_minus_high",
    "p_codesign_better", "p_low", "p_high", "runs_codesign", "runs_other",
)
#: what each step is, for the report
STEP_MEANING: dict[str, str] = {
    "ppo": "talent-infused PPO alone (before the rounds)",
    "codesign": "co-design (after the rounds' talent search)",
    "same-talents": "fixed talents = the co-design's final team, trained the same way",
    "rule": "fixed talents picked from the front around the co-design (the paper's rule)",
    "sequential": "fixed talents a cheap proxy picks before any co-design (sequential design)",
}


def _step(policy: str, codesign: str) -> str:
    if policy == codesign:
        return "codesign"
    if policy == codesign + PPO_ONLY_SUFFIX:
        return "ppo"
    if policy == f"baseline-{SAME_TALENTS}":
        return "same-talents"
    if policy == f"baseline-{SEQUENTIAL}":
        return "sequential"
    return "rule"


def _labelled(rows: pd.DataFrame, label: str) -> pd.DataFrame:
    return rows.assign(policy=label)


def attribution_table(evaluation: pd.DataFrame, teams: pd.DataFrame | None, case: str,
                      codesign: str = "codesign") -> pd.DataFrame:
    """One row per step of ``case`` the run has (columns :data:`ATTRIBUTION_COLUMNS`, in the order ppo,
    codesign, same-talents, rule baselines, sequential). ``evaluation``: the run's evaluation rows (nearest-
    feasible among them flies the co-design's team); ``teams``: nearest-feasible flying every other learned
    policy's team (``talents_of``). Planner rows (best-of-K, OR-Tools) are not steps. Empty without a
    co-design."""
    rows = evaluation[evaluation["case"] == case]
    if "training_seed" not in rows:
        rows = rows.assign(training_seed=0)
    mine = rows[rows["policy"] == codesign]
    if mine.empty:
        return pd.DataFrame(columns=list(ATTRIBUTION_COLUMNS))
    learned = [p for p in dict.fromkeys(rows["policy"])
               if p == codesign or p == codesign + PPO_ONLY_SUFFIX or str(p).startswith("baseline-")]
    order = {"ppo": 0, "codesign": 1, "same-talents": 2, "rule": 3, "sequential": 4}
    learned.sort(key=lambda p: order[_step(p, codesign)])
    case_teams = teams[teams["case"] == case] if teams is not None and len(teams) else None
    out = []
    for policy in learned:
        own = rows[rows["policy"] == policy]
        if policy == codesign:
            flown = rows[rows["policy"] == TEAM_HEURISTIC]
        elif case_teams is not None:
            flown = case_teams[(case_teams["talents_of"] == policy) & (case_teams["policy"] == TEAM_HEURISTIC)]
        else:
            flown = own.iloc[:0]
        talents = own.drop_duplicates("training_seed")[list(TALENT_COLUMNS)].mean()
        row = {"step": _step(policy, codesign), "policy": policy, "seeds": int(own["training_seed"].nunique()),
               **{c: float(talents[c]) for c in TALENT_COLUMNS}, "completion": float(own["completion_rate"].mean()),
               **dict.fromkeys(ATTRIBUTION_COLUMNS[7:], np.nan)}
        if not flown.empty:
            lift = paired_seed_difference(pd.concat([_labelled(own, "learned"), _labelled(flown, "greedy")]),
                                          "learned", "greedy")
            row |= {"minus_nearest": lift["mean_difference"], "minus_nearest_low": lift["ci_low"],
                    "minus_nearest_high": lift["ci_high"]}
        if policy != codesign:
            seeds = set(own["training_seed"]) & set(mine["training_seed"])
            pair = rows[rows["policy"].isin([codesign, policy]) & rows["training_seed"].isin(seeds)]
            difference = paired_seed_difference(pair, codesign, policy)
            better = improvement_table(pair, codesign, run_col="training_seed").iloc[0]
            row |= {"codesign_minus": difference["mean_difference"], "codesign_minus_low": difference["ci_low"],
                    "codesign_minus_high": difference["ci_high"],
                    "p_codesign_better": float(better["probability_of_improvement"]),
                    "p_low": float(better["poi_low"]), "p_high": float(better["poi_high"]),
                    "runs_codesign": int(better["n_runs_reference"]), "runs_other": int(better["n_runs"])}
        out.append(row)
    return pd.DataFrame(out, columns=list(ATTRIBUTION_COLUMNS))


def _verdict(low: float, high: float) -> str:
    if not np.isfinite(low) or not np.isfinite(high):
        return "not compared"
    return "ahead" if low > 0 else "behind" if high < 0 else "level (the interval spans 0)"


def attribution_sentence(table: pd.DataFrame, case: str) -> str:
    """The attribution in one plain sentence: which step completes the most, and where the co-design stands
    against PPO alone, the same-talents control and sequential design (ahead, behind, or level when the
    interval spans 0)."""
    if table.empty:
        return f"{case.upper()}: no co-design to attribute."
    best = table.loc[table["completion"].idxmax()]
    parts = [(f"{case.upper()}: the best completion is {best['policy']}'s ({best['completion']:.3f}, "
             f"{STEP_MEANING[best['step']]})")]
    for step in ("ppo", "same-talents", "sequential"):
        match = table[table["step"] == step]
        if len(match):
            row = match.iloc[0]
            parts.append(f"the co-design is {_verdict(row['codesign_minus_low'], row['codesign_minus_high'])} "
                         f"against {row['policy']} ({row['codesign_minus']:+.3f} [{row['codesign_minus_low']:+.3f}, "
                         f"{row['codesign_minus_high']:+.3f}], {int(row['runs_codesign'])} vs "
                         f"{int(row['runs_other'])} training seeds)")
    single = " With one training seed the intervals are over instances only." if table["seeds"].min() < 2 else ""
    return "; ".join(parts) + "." + single
