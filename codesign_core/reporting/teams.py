"""Talents or policy: how much of the co-design's lead over a fixed-talent baseline its talents explain.

A co-design and a baseline differ in two things: the team they fly (the talents) and the policy that flies
it (each trained on its own team). The greedy rule nearest-feasible flies every team on the same instances
(the run's ``evaluation`` table holds it on the co-design's talents, ``teams`` on each baseline's), which
splits the co-design's lead over a baseline in two paired differences:

* *team*: nearest-feasible on the co-design's talents minus nearest-feasible on the baseline's, the lead
  the talents give a fixed, reasonable policy;
* *lift*: each learned policy minus nearest-feasible on its own team, what learning adds to that team.

The co-design minus the baseline is the team difference plus the co-design's lift minus the baseline's,
on the same (training seed, instance) pairs. Every difference has the interval of
:func:`codesign_core.evaluation.statistics.paired_seed_difference` (a t interval over training seeds and
instances, crossed).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from codesign_core.evaluation.statistics import paired_seed_difference
from codesign_core.learning.ablation import NEAREST

#: the greedy rule that flies every team
TEAM_HEURISTIC = NEAREST
#: columns of :func:`team_comparison`
TEAM_COLUMNS: tuple[str, ...] = (
    "team", "seeds", "pairs", "nearest", "learned", "lift", "lift_low", "lift_high",
    "team_difference", "team_difference_low", "team_difference_high",
    "policy_difference", "policy_difference_low", "policy_difference_high",
)


def _difference(rows: pd.DataFrame, reference: str, other: str, seed: int) -> tuple[float, float, float]:
    result = paired_seed_difference(rows, reference, other, seed=seed)
    return result["mean_difference"], result["ci_low"], result["ci_high"]


def _labelled(rows: pd.DataFrame, label: str) -> pd.DataFrame:
    return rows.assign(policy=label)


def team_comparison(evaluation: pd.DataFrame, teams: pd.DataFrame, case: str, codesign: str = "codesign",
                    seed: int = 0) -> pd.DataFrame:
    """One row per team of ``case`` (the co-design first, then each baseline the ``teams`` table covers).

    ``evaluation``: the run's evaluation rows (``case``, ``policy``, ``training_seed``, ``n_tasks``,
    ``n_uavs``, ``episode_seed``, ``completion_rate``), nearest-feasible flying the co-design's talents
    among them; ``teams``: the same columns plus ``talents_of`` (the baseline whose talents
    nearest-feasible flies). Per team: ``nearest`` and ``learned`` mean completion over the pairs both
    played, ``lift`` (learned minus nearest on that team) and, for a baseline, ``team_difference``
    (nearest on the co-design's team minus nearest on this one) and ``policy_difference`` (co-design
    minus this baseline), each with its 95 % interval. Empty when the tables lack those rows.
    """
    rows = evaluation[evaluation["case"] == case]
    greedy = {codesign: rows[rows["policy"] == TEAM_HEURISTIC]}
    case_teams = teams[teams["case"] == case]
    for name in dict.fromkeys(case_teams["talents_of"]):
        greedy[name] = case_teams[(case_teams["talents_of"] == name) & (case_teams["policy"] == TEAM_HEURISTIC)]
    out = []
    for team, flown in greedy.items():
        learned = rows[rows["policy"] == team]
        if flown.empty or learned.empty:
            continue
        pair = pd.concat([_labelled(learned, "learned"), _labelled(flown, "greedy")])
        lift = _difference(pair, "learned", "greedy", seed)
        row = {"team": team, "seeds": int(learned["training_seed"].nunique()),
               "pairs": len(learned), "nearest": float(flown["completion_rate"].mean()),
               "learned": float(learned["completion_rate"].mean()),
               "lift": lift[0], "lift_low": lift[1], "lift_high": lift[2],
               **dict.fromkeys(TEAM_COLUMNS[8:], np.nan)}
        if team != codesign and not greedy[codesign].empty and (rows["policy"] == codesign).any():
            both_greedy = pd.concat([_labelled(greedy[codesign], "codesign team"), _labelled(flown, "this team")])
            row["team_difference"], row["team_difference_low"], row["team_difference_high"] = _difference(
                both_greedy, "codesign team", "this team", seed)
            both_learned = rows[rows["policy"].isin([codesign, team])]
            row["policy_difference"], row["policy_difference_low"], row["policy_difference_high"] = _difference(
                both_learned, codesign, team, seed)
        out.append(row)
    return pd.DataFrame(out, columns=list(TEAM_COLUMNS))
