"""The report's headline: the three questions a reader of a co-design run asks first, one table per case.

1. *Does the learned allocation beat the greedy rule?* The co-design minus nearest-feasible flying the
   co-design's own talents, per scale, paired on the same (training seed, instance) pairs, with the
   crossed seeds-by-instances t interval of :func:`~codesign_core.evaluation.statistics.paired_seed_difference`.
2. *How close is it to the solver?* The share of the nearest-to-OR-Tools gap it closes, on the instances
   OR-Tools played (:func:`~codesign_core.reporting.tables.ceiling_table`: 0 = the greedy rule, 1 = the
   solver's search).
3. *Does co-design beat fixing the talents?* The co-design minus each fixed-talent baseline (paired as in
   1, scales pooled) and the probability that a co-design training seed beats a baseline one
   (:func:`~codesign_core.evaluation.statistics.improvement_table`, the rliable method).

Every number comes from the run's evaluation table. The report stores the tables beside ``report.md`` as
``headline.json`` (:func:`headline_record`, read back by :func:`headline_from_record`), for the console's
summary at the end of ``codesign run`` and for scripts that check a run's result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from codesign_core.env.instance import instance_split
from codesign_core.evaluation.statistics import improvement_table, paired_seed_difference
from codesign_core.io import read_json_file
from codesign_core.learning.ablation import NEAREST
from codesign_core.reporting.attribution import attribution_sentence, attribution_table
from codesign_core.reporting.run_results import CODESIGN, ReportInputError, RunResults
from codesign_core.reporting.tables import ceiling_table, policy_kinds

#: columns of :func:`greedy_and_ceiling`
GREEDY_COLUMNS: tuple[str, ...] = ("n_tasks", "n_uavs", "seeds", "pairs", "codesign", "nearest", "minus_nearest",
                                   "minus_nearest_low", "minus_nearest_high", "gap_closed", "gap_closed_low",
                                   "gap_closed_high", "ceiling_instances")
#: columns of :func:`against_baselines`
BASELINE_COLUMNS: tuple[str, ...] = ("baseline", "seeds", "pairs", "minus_baseline", "minus_baseline_low",
                                     "minus_baseline_high", "p_better", "p_better_low", "p_better_high")


def _with_seed_column(rows: pd.DataFrame) -> pd.DataFrame:
    return rows if "training_seed" in rows else rows.assign(training_seed=0)


def greedy_and_ceiling(evaluation: pd.DataFrame, ceiling: pd.DataFrame, case: str, codesign: str = "codesign",
                       seed: int = 0) -> pd.DataFrame:
    """Per scale of ``case``: the co-design's and nearest-feasible's mean completion, the co-design minus
    nearest-feasible with its 95 % interval, and the share of the gap to OR-Tools it closes (from
    ``ceiling``, the report's ceiling table; NaN where OR-Tools did not play or is not above nearest).
    Columns :data:`GREEDY_COLUMNS`; empty without co-design or nearest-feasible rows."""
    rows = _with_seed_column(evaluation[evaluation["case"] == case])
    if not {codesign, NEAREST} <= set(rows["policy"]):
        return pd.DataFrame(columns=list(GREEDY_COLUMNS))
    out = []
    for (n_tasks, n_uavs), group in rows.groupby(["n_tasks", "n_uavs"], sort=True):
        pair = group[group["policy"].isin([codesign, NEAREST])]
        if set(pair["policy"]) != {codesign, NEAREST}:
            continue
        difference = paired_seed_difference(pair, codesign, NEAREST, seed=seed)
        solver = ceiling[(ceiling["n_tasks"] == n_tasks) & (ceiling["n_uavs"] == n_uavs)
                         & (ceiling["policy"] == codesign)] if len(ceiling) else ceiling
        means = pair.groupby("policy")["completion_rate"].mean()
        out.append({"n_tasks": int(n_tasks), "n_uavs": int(n_uavs), "seeds": int(pair["training_seed"].nunique()),
                    "pairs": int(difference["pairs"]), "codesign": float(means[codesign]),
                    "nearest": float(means[NEAREST]), "minus_nearest": difference["mean_difference"],
                    "minus_nearest_low": difference["ci_low"], "minus_nearest_high": difference["ci_high"],
                    **{key: float(solver[key].iloc[0]) if len(solver) else np.nan
                       for key in ("gap_closed", "gap_closed_low", "gap_closed_high")},
                    "ceiling_instances": int(solver["instances"].iloc[0]) if len(solver) else 0})
    return pd.DataFrame(out, columns=list(GREEDY_COLUMNS))


def against_baselines(evaluation: pd.DataFrame, case: str, baselines: list[str], codesign: str = "codesign",
                      seed: int = 0) -> pd.DataFrame:
    """One row per fixed-talent ``baselines`` label of ``case``: the co-design minus it (paired on the
    (training seed, instance) pairs both played, scales pooled, 95 % interval) and P(a co-design seed beats
    a baseline seed) over training seeds with scales as strata, with its interval; both over the training
    seeds both have (a baseline the front could not offer for some seed has fewer). A baseline sharing no
    seed, or not the co-design's instances, is left out. Columns :data:`BASELINE_COLUMNS`."""
    rows = _with_seed_column(evaluation[evaluation["case"] == case])
    out = []
    for baseline in baselines:
        seeds = set(rows.loc[rows["policy"] == codesign, "training_seed"]) & \
            set(rows.loc[rows["policy"] == baseline, "training_seed"])
        if not seeds:
            continue
        pair = rows[rows["policy"].isin([codesign, baseline]) & rows["training_seed"].isin(seeds)]
        try:
            difference = paired_seed_difference(pair, codesign, baseline, seed=seed)
        except (KeyError, ValueError):
            continue
        improvement = improvement_table(pair, codesign, run_col="training_seed", seed=seed).iloc[0]
        out.append({"baseline": baseline, "seeds": int(pair["training_seed"].nunique()),
                    "pairs": int(difference["pairs"]), "minus_baseline": difference["mean_difference"],
                    "minus_baseline_low": difference["ci_low"], "minus_baseline_high": difference["ci_high"],
                    "p_better": float(improvement["probability_of_improvement"]),
                    "p_better_low": float(improvement["poi_low"]), "p_better_high": float(improvement["poi_high"])})
    return pd.DataFrame(out, columns=list(BASELINE_COLUMNS))


#: ``headline.json``'s format version
HEADLINE_VERSION = 1


def headline_record(tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]],
                    attribution: dict[str, pd.DataFrame] | None = None, split: str | None = None) -> dict:
    """``headline.json``'s content: per case, the rows of :func:`greedy_and_ceiling` (``against_nearest``)
    and of :func:`against_baselines` (``against_baselines``) as lists of records; the split the evaluation
    played (``split``: dev, test, or mixed); and per case the attribution of
    :mod:`codesign_core.reporting.attribution` (``attribution``: its rows and its sentence). NaN (no OR-Tools
    share) is written as null, which strict JSON readers accept."""
    def records(table: pd.DataFrame) -> list[dict]:
        return [{key: (None if isinstance(value, float) and not np.isfinite(value) else
                       value.item() if hasattr(value, "item") else value)
                 for key, value in row.items()} for row in table.astype(object).to_dict("records")]

    return {"version": HEADLINE_VERSION, "split": split,
            "cases": {case: {"against_nearest": records(greedy), "against_baselines": records(against)}
                      for case, (greedy, against) in tables.items()},
            "attribution": {case: {"rows": records(table), "sentence": attribution_sentence(table, case)}
                            for case, table in (attribution or {}).items()}}


def evaluation_split(evaluation: pd.DataFrame) -> str:
    """Which instance stream an evaluation table played (``dev``, ``test``, or ``mixed``), read from its
    episode seeds (:func:`codesign_core.env.instance.instance_split`)."""
    splits = set(instance_split(evaluation["episode_seed"].to_numpy()))
    return splits.pop() if len(splits) == 1 else "mixed"


def attribution_tables(run: RunResults) -> dict[str, pd.DataFrame]:
    """Per case with a co-design: :func:`~codesign_core.reporting.attribution.attribution_table`."""
    tables = {case: attribution_table(run.evaluation, run.teams, case, CODESIGN) for case in run.cases}
    return {case: table for case, table in tables.items() if len(table)}


def headline_summary_lines(folder: Path) -> list[str]:
    """What ``codesign run`` prints at its end, from the stored ``headline.json``: the split, the headline's
    lines (:func:`headline_lines`) and each case's attribution sentence."""
    path = Path(folder) / HEADLINE_FILE
    data = read_json_file(path, "headline", error=ReportInputError)
    lines = [f"evaluated on the {data.get('split') or '?'} split"]
    lines += headline_lines(read_headline(folder))
    lines += [part["sentence"] for part in (data.get("attribution") or {}).values()
              if isinstance(part, dict) and isinstance(part.get("sentence"), str)]
    return lines


def headline_from_record(data: dict) -> dict[str, tuple[pd.DataFrame, pd.DataFrame]]:
    """The tables of :func:`headline_record`'s ``data`` again (null as NaN); ``ValueError`` if ``data`` is not
    such a record (a missing column, another version)."""
    if not isinstance(data, dict) or data.get("version") != HEADLINE_VERSION or not isinstance(data.get("cases"), dict):
        raise ValueError(f"not a version-{HEADLINE_VERSION} headline record")
    tables = {}
    for case, parts in data["cases"].items():
        try:
            greedy = pd.DataFrame(parts["against_nearest"], columns=list(GREEDY_COLUMNS))
            against = pd.DataFrame(parts["against_baselines"], columns=list(BASELINE_COLUMNS))
            if any(set(row) != set(GREEDY_COLUMNS) for row in parts["against_nearest"]) or any(
                    set(row) != set(BASELINE_COLUMNS) for row in parts["against_baselines"]):
                raise ValueError
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"the headline record of case {case!r} lacks its tables' columns") from None
        tables[case] = (greedy.astype({"gap_closed": float, "gap_closed_low": float, "gap_closed_high": float}),
                        against)
    return tables


#: the headline's tables beside ``report.md`` (:func:`write_report`, :func:`read_headline`)
HEADLINE_FILE = "headline.json"


def read_headline(folder: Path) -> dict[str, tuple[pd.DataFrame, pd.DataFrame]]:
    """The headline tables a report stored in run folder ``folder`` (:data:`HEADLINE_FILE`);
    :class:`ReportInputError` naming the file if it is missing or not a headline record."""
    path = Path(folder) / HEADLINE_FILE
    data = read_json_file(path, "headline", error=ReportInputError)
    try:
        return headline_from_record(data)
    except ValueError as exc:
        raise ReportInputError(f"{path} is not a codesign headline: {exc}") from None


def headline_tables(run: RunResults, seed: int = 0) -> dict[str, tuple[pd.DataFrame, pd.DataFrame]]:
    """Per case with anything to show: (:func:`~codesign_core.reporting.headline.greedy_and_ceiling`,
    :func:`~codesign_core.reporting.headline.against_baselines` over the run's fixed-talent baselines)."""
    tables = {}
    for case in run.cases:
        rows = run.evaluation[run.evaluation["case"] == case]
        greedy = greedy_and_ceiling(run.evaluation, ceiling_table(run.evaluation, case), case, CODESIGN, seed)
        baselines = [p for p, kind in policy_kinds(rows).items() if kind == "fixed-talent"]
        against = against_baselines(run.evaluation, case, baselines, CODESIGN, seed)
        if len(greedy) or len(against):
            tables[case] = (greedy, against)
    return tables


def headline_lines(tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]]) -> list[str]:
    """The headline as plain lines (what ``codesign run`` prints at its end), from :func:`headline_tables`."""
    lines = []
    for case, (greedy, against) in tables.items():
        if len(greedy):
            per_scale = "; ".join(
                f"{row.n_tasks}/{row.n_uavs} {row.minus_nearest:+.3f} [{row.minus_nearest_low:+.3f}, "
                f"{row.minus_nearest_high:+.3f}]"
                + (f", closing {row.gap_closed:+.0%} [{row.gap_closed_low:+.0%}, {row.gap_closed_high:+.0%}] of the "
                   "nearest-to-OR-Tools gap" if np.isfinite(row.gap_closed)
                   else "")
                for row in greedy.itertuples())
            lines.append(f"{case.upper()} co-design minus nearest-feasible on its talents: {per_scale}")
        for row in against.itertuples():
            lines.append(f"{case.upper()} co-design minus {row.baseline}: {row.minus_baseline:+.3f} "
                         f"[{row.minus_baseline_low:+.3f}, {row.minus_baseline_high:+.3f}], P(co-design better) "
                         f"{row.p_better:.2f} [{row.p_better_low:.2f}, {row.p_better_high:.2f}] over {row.seeds} "
                         "training seed(s)")
    return lines
