"""The report's tables, each derived from a run's tables (:mod:`codesign_core.reporting.run_results`):
completion per scale and policy, the co-design's paired advantage, the solver ceiling, the rliable
aggregates over training seeds, single robot against the team, generalization, the designs and the compute
cost. Each returns a DataFrame; :mod:`codesign_core.reporting.report` writes them as Markdown.

What the paper reports is quoted beside our numbers (:data:`PAPER_COMPLETION`, :data:`PAPER_COSTS`), read
from its text (section 4); its figures are not in the reference material, so medians read off its box
plots are the ones the text states.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from codesign_core.evaluation.harness import paired_difference, summarize
from codesign_core.evaluation.policies import LEARNED_KINDS
from codesign_core.evaluation.statistics import bootstrap_mean_ci, group_generator
from codesign_core.reporting.run_results import CODESIGN, self_improvement_records, training_folder, warm_start_record

#: median task completion the paper states (section 4.E-F), by (case, tasks, policy kind)
PAPER_COMPLETION: dict[tuple[str, int, str], str] = {
    ("mrta", 50, "codesign"): "≈ 0.90",
    ("mrta", 50, "baseline"): "≈ 0.83",
    ("srta", 50, "codesign"): "> 0.90 (above the MRTA co-design)",
    ("srta", 100, "codesign"): "≈ 0.65",
    ("srta", 150, "codesign"): "< 0.50",
}

#: compute cost of each stage in the paper (section 4.G; i9-12900K, 24 threads, RTX 3080 Ti)
PAPER_COSTS: dict[str, str] = {
    "talent-pareto": "6.7 min (6 x NSGA-II) + 3.5 s (boundary)",
    "train": "9 h 57 min co-design; 6 h 49 min per fixed-talent training",
    "evaluate": "not reported",
    "finalize-morphology": "2.3 min (MDPSO)",
}


def policy_kinds(evaluation: pd.DataFrame) -> dict[str, str]:
    """Each policy label's kind (:data:`codesign_core.evaluation.policies.POLICY_KINDS`), read from the
    table's ``policy_kind`` column. Tables written before that column existed get the kinds their labels
    implied then: ``codesign``, ``baseline-*`` (fixed-talent), ``ortools`` (planner), else heuristic."""
    if "policy_kind" in evaluation:
        return dict(zip(evaluation["policy"], evaluation["policy_kind"]))
    legacy = {CODESIGN: "codesign", "ortools": "planner"}
    return {p: legacy.get(p, "fixed-talent" if p.startswith("baseline-") else "heuristic")
            for p in dict.fromkeys(evaluation["policy"])}


def completion_table(evaluation: pd.DataFrame, case: str, seed: int = 0) -> pd.DataFrame:
    """Per scale and policy: episodes, mean completion with its 95 % bootstrap interval, median, the
    reachability bound, and the paper's stated median where it states one."""
    rows = evaluation[evaluation["case"] == case]
    summary = summarize(rows, seed=seed)
    order = {policy: i for i, policy in enumerate(dict.fromkeys(rows["policy"]))}
    summary = summary.sort_values(["n_tasks", "n_uavs", "policy"], key=lambda col: col.map(order)
                                  if col.name == "policy" else col).reset_index(drop=True)
    kinds = summary["policy"].map(policy_kinds(rows))
    summary["paper_median"] = [PAPER_COMPLETION.get((case, int(n), "baseline" if kind == "fixed-talent" else kind), "")
                               for n, kind in zip(summary["n_tasks"], kinds)]
    return summary


def codesign_advantage(evaluation: pd.DataFrame, case: str, seed: int = 0) -> pd.DataFrame:
    """Paired co-design minus every other policy, per scale (same instances)."""
    rows = evaluation[evaluation["case"] == case]
    others = [p for p in dict.fromkeys(rows["policy"]) if p != CODESIGN]
    frames = [paired_difference(rows, CODESIGN, other, seed=seed) for other in others]
    frames = [frame for frame in frames if len(frame)]
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True).sort_values(["n_tasks", "n_uavs"], kind="stable").reset_index(drop=True)


#: the smallest nearest-to-OR-Tools gap, in tasks per instance, of which the report gives the share a policy
#: closes: below it the share divides by noise (a smoke run's OR-Tools, 0.3 tasks above nearest-feasible,
#: gave "-8900 %")
MIN_CEILING_GAP_TASKS = 0.5


def ceiling_table(evaluation: pd.DataFrame, case: str) -> pd.DataFrame:
    """Per scale, on the instances OR-Tools played (with every training seed's talents): mean completion of
    nearest-feasible, of each learned policy, of OR-Tools and the reachability bound, whether OR-Tools is a
    ceiling there, and the share of the nearest-to-OR-Tools gap each learned policy closes ((policy - nearest) /
    (OR-Tools - nearest); below 0: worse than nearest, 1: level with OR-Tools) with its 95 % interval.

    OR-Tools is a *ceiling* at a scale when no policy or planner of the table (best-of-K and augmented plans
    included) has a higher mean completion on the same instances; ``best_other`` names the best of them. Where
    it is not a ceiling, or is less than :data:`MIN_CEILING_GAP_TASKS` tasks per instance above nearest, the
    share is NaN: the reachability bound is the only upper reference there. The interval linearizes the ratio
    (the delta method: ``z = (d_policy - share * d_ortools) / mean(d_ortools)`` per training seed and instance)
    and takes the crossed seeds x instances t interval of ``z``
    (:func:`~codesign_core.evaluation.statistics.crossed_mean_interval`). Empty without OR-Tools or nearest
    rows."""
    from codesign_core.evaluation.statistics import crossed_mean_interval

    rows = evaluation[evaluation["case"] == case]
    if not {"ortools", "nearest"} <= set(rows["policy"]):
        return pd.DataFrame()
    if "training_seed" not in rows:
        rows = rows.assign(training_seed=0)
    keys = ["training_seed", "n_tasks", "n_uavs", "episode_seed"]
    played = rows.loc[rows["policy"] == "ortools", keys].drop_duplicates()
    rows = rows.merge(played, on=keys)
    kinds = policy_kinds(rows)
    learned = [p for p in dict.fromkeys(rows["policy"]) if kinds[p] in LEARNED_KINDS]
    out = []
    for (n_tasks, n_uavs), group in rows.groupby(["n_tasks", "n_uavs"], sort=True):
        means = group.groupby("policy")["completion_rate"].mean()
        nearest, ortools = means["nearest"], means["ortools"]
        others = means.drop("ortools")
        best_other = str(others.idxmax())
        is_ceiling = bool(ortools >= others.max())
        gap = ortools - nearest
        usable = is_ceiling and gap * n_tasks >= MIN_CEILING_GAP_TASKS
        cells = group.pivot_table(index=["training_seed", "episode_seed"], columns="policy", values="completion_rate")
        solver = group[group["policy"] == "ortools"]
        for policy in learned:
            if policy not in means:
                continue
            share, low, high = np.nan, np.nan, np.nan
            if usable:
                both = cells[[policy, "nearest", "ortools"]].dropna()
                lead, room = both[policy] - both["nearest"], both["ortools"] - both["nearest"]
                share = float(lead.mean() / room.mean())
                z = ((lead - share * room) / room.mean()).unstack("episode_seed")
                if not z.isna().any().any():
                    low, high, _, _ = crossed_mean_interval(z.to_numpy(dtype=float))
                    low, high = share + low, share + high
            out.append({"n_tasks": n_tasks, "n_uavs": n_uavs, "policy": policy, "instances": len(solver),
                        "nearest": nearest, "completion": means[policy], "ortools": ortools,
                        "bound": float((solver["reachability_bound"] / solver["n_tasks"]).mean()),
                        "is_ceiling": is_ceiling, "best_other": best_other,
                        "best_other_completion": float(others.max()),
                        "gap_closed": share, "gap_closed_low": low, "gap_closed_high": high})
    return pd.DataFrame(out)


def over_training_seeds(evaluation: pd.DataFrame, case: str, seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The rliable-style aggregates of one case (:mod:`codesign_core.evaluation.statistics`): per policy, the
    interquartile mean and the mean of completion over training seeds (runs) and evaluation scales (the
    strata; a seed's score on a scale is its mean completion over the scale's instances, as rliable scores
    a run on a task by its mean return), with stratified-bootstrap 95 % intervals; and the probability
    that the co-design improves on each other policy (on the instances both played), with its interval. A
    table without ``training_seed`` (a run made before training seeds) counts as one seed."""
    from codesign_core.evaluation.statistics import aggregate_table, improvement_table

    rows = evaluation[evaluation["case"] == case]
    if "training_seed" not in rows:
        rows = rows.assign(training_seed=0)
    keys = {"policy_col": "policy", "run_col": "training_seed", "task_cols": ("n_tasks", "n_uavs"),
            "score_col": "completion_rate", "seed": seed}
    aggregates = aggregate_table(rows, **keys)
    if CODESIGN not in set(rows["policy"]):
        return aggregates, pd.DataFrame()
    cells = ["n_tasks", "n_uavs", "episode_seed"]
    frames = []
    for policy in [p for p in dict.fromkeys(rows["policy"]) if p != CODESIGN]:
        # on the instances both played (OR-Tools may play only the first instances of each scale)
        played = rows.loc[rows["policy"] == policy, cells].drop_duplicates()
        pair = rows[rows["policy"].isin([CODESIGN, policy])].merge(played, on=cells)
        frames.append(improvement_table(pair, CODESIGN, **keys))
    return aggregates, pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def single_vs_multi_robot(evaluation: pd.DataFrame, policy: str = CODESIGN, resamples: int = 2000,
                          seed: int = 0) -> pd.DataFrame:
    """Per task count: the multi-robot team's completion minus the single robot's, both played by
    ``policy`` on the same instances (paired by ``instance_digest``, and by training seed), with a 95 %
    bootstrap interval of the mean difference (:func:`~codesign_core.evaluation.statistics.bootstrap_mean_ci`).
    Empty for a table without instance digests (older runs)."""
    if "instance_digest" not in evaluation or not {"mrta", "srta"} <= set(evaluation["case"]):
        return pd.DataFrame()
    rows = evaluation[evaluation["policy"] == policy]
    keys = [k for k in ("training_seed", "n_tasks", "instance_digest") if k in rows]
    multi = rows[rows["case"] == "mrta"].set_index(keys)
    single = rows[rows["case"] == "srta"].set_index(keys)
    paired = multi[["n_uavs", "completion_rate"]].join(single[["completion_rate"]], rsuffix="_single", how="inner")
    out = []
    for n_tasks, group in paired.groupby(level="n_tasks"):
        delta = (group["completion_rate"] - group["completion_rate_single"]).to_numpy()
        low, high = bootstrap_mean_ci(delta, resamples, 0.95, group_generator(seed, policy, n_tasks))
        out.append({"n_tasks": int(n_tasks), "n_uavs": int(group["n_uavs"].iloc[0]), "pairs": delta.size,
                    "multi": group["completion_rate"].mean(), "single": group["completion_rate_single"].mean(),
                    "mean_difference": delta.mean(), "ci_low": low, "ci_high": high})
    return pd.DataFrame(out)


def generalization_table(generalization: pd.DataFrame, resamples: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Per generalization scale, over every training seed's co-design and its instances: episodes, the
    co-design's and nearest-feasible's mean completion, their paired difference with a 95 % bootstrap
    interval, OR-Tools and the co-design on the instances OR-Tools played (with how many of its searches hit
    the time cap), and the mean reachability bound."""
    rows = []
    difference = paired_difference(generalization, CODESIGN, "nearest", resamples, seed).set_index(
        ["n_tasks", "n_uavs"])
    for (n_tasks, n_uavs), group in generalization.groupby(["n_tasks", "n_uavs"], sort=True):
        mean = group.groupby("policy")["completion_rate"].mean()
        planner = group[group["policy"] == "ortools"]
        played = group[group.set_index(["training_seed", "episode_seed"]).index.isin(
            planner.set_index(["training_seed", "episode_seed"]).index)]
        pair = difference.loc[(n_tasks, n_uavs)] if (n_tasks, n_uavs) in difference.index else None
        rows.append({
            "n_tasks": n_tasks, "n_uavs": n_uavs, "episodes": int((group["policy"] == CODESIGN).sum()),
            "codesign": mean.get(CODESIGN, np.nan), "nearest": mean.get("nearest", np.nan),
            "difference": pair["mean_difference"] if pair is not None else np.nan,
            "difference_low": pair["ci_low"] if pair is not None else np.nan,
            "difference_high": pair["ci_high"] if pair is not None else np.nan,
            "ortools_instances": len(planner), "ortools_capped": int(planner["planner_time_capped"].sum()),
            "ortools": planner["completion_rate"].mean() if len(planner) else np.nan,
            "codesign_on_ortools_instances": played.loc[played["policy"] == CODESIGN, "completion_rate"].mean()
            if len(planner) else np.nan,
            "bound": (group["reachability_bound"] / group["n_tasks"]).mean(),
        })
    return pd.DataFrame(rows)


def design_table(morphology: pd.DataFrame, case: str) -> pd.DataFrame:
    """Paper Table 2: target talents, the PSO morphology and the talents it achieves, per policy."""
    return morphology[morphology["case"] == case].reset_index(drop=True)


def cost_table(costs: pd.DataFrame, histories: dict[str, dict[tuple[int, str], pd.DataFrame]],
               run_folder: Path | None = None) -> pd.DataFrame:
    """Wall time per stage (as measured by the flow in the invocation that wrote ``costs``), the training time
    of each policy from its own records (warm start, PPO, self-improvement rounds: the same whichever
    invocation trained it), and the paper's."""
    rows = []
    stages = costs[~costs["stage"].astype(str).str.startswith("train:")]  # phase rows: the budget table's
    for stage, group in stages.groupby("stage", sort=False):
        per_case = ", ".join(f"{case} {wall:.0f} s" for case, wall in zip(group["case"], group["wall_s"]))
        # a stage that ran both cases side by side has one row, case "mrta+srta"
        rows.append({"stage": stage, "wall_s": float(group["wall_s"].sum()), "detail": per_case,
                     "paper": PAPER_COSTS.get(stage, "")})
    for case, policies in histories.items():
        for (training_seed, policy), history in policies.items():
            if len(history):
                name = f"{case}/seed-{training_seed}/{policy}" if training_seed >= 0 else f"{case}/{policy}"
                folder = training_folder(run_folder, case, training_seed, policy) if run_folder is not None else None
                rounds = self_improvement_records(folder) if folder is not None else []
                warm = warm_start_record(folder) if folder is not None else None
                rounds_s = sum(r["wall_s"] for r in rounds)
                detail = (f"{int(history['decisions'].iloc[-1]):,} decisions, "
                          f"{history['decisions'].iloc[-1] / history['wall_s'].iloc[-1]:.0f} decisions/s")
                if warm:
                    detail = (f"warm start cloning {warm.get('teacher', 'its teacher')} in {warm['wall_s']:.0f} s, "
                              f"then PPO: {detail}")
                if rounds:
                    plural = "s" if len(rounds) != 1 else ""
                    detail += f", then {len(rounds)} self-improvement round{plural} in {rounds_s:.0f} s"
                wall_s = float(history["wall_s"].iloc[-1]) + rounds_s + (float(warm["wall_s"]) if warm else 0.0)
                rows.append({"stage": f"  training {name}", "wall_s": wall_s,
                             "detail": detail, "paper": "9 h 57 min" if policy == CODESIGN else "6 h 49 min"})
    return pd.DataFrame(rows)
