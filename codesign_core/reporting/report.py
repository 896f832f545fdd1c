"""The run report: the paper's figures and tables, rebuilt from the tables of one run folder.

``build_report(folder)`` reads ``config.yaml``, each case's front, boundary and training histories, and
the run's ``evaluation``, ``morphology`` and ``costs`` tables (and ``teams``, ``generalization``, the nested
and ablation tables where the run has them); it writes ``figures/*.png``,
``report.md`` and ``report.html`` (the same content), atomically. Nothing here trains or evaluates: the
report of a finished run can be rebuilt at any time (``codesign report DIR``).

What the paper reports is quoted beside our numbers (:data:`PAPER_COMPLETION`, :data:`PAPER_COSTS`), read
from its text (section 4); its figures are not in the reference material, so medians read off its box
plots are the ones the text states.
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from codesign_core.config import CASES
from codesign_core.evaluation.harness import paired_difference, summarize
from codesign_core.evaluation.landscape import landscape_over_scales, share_of_grid_below
from codesign_core.evaluation.policies import LEARNED_KINDS
from codesign_core.evaluation.statistics import bootstrap_mean_ci, group_generator
from codesign_core.io import CorruptFileError, atomic_write_text, read_json_file, read_table, read_yaml_file
from codesign_core.learning.ablation import ablation_folder, baseline_comparison
from codesign_core.learning.checkpoint import IMITATION_RECORD, SELF_IMPROVEMENT_RECORD
from codesign_core.reporting.figures import (
    plot_completion_by_scale,
    plot_talent_front,
    plot_talent_landscape,
    plot_training_comparison,
    plot_training_history,
)
from codesign_core.reporting.headline import (
    against_baselines,
    greedy_and_ceiling,
    headline_from_record,
    headline_record,
)
from codesign_core.reporting.teams import team_comparison
from codesign_core.talents.baselines import SAME_TALENTS
from codesign_core.talents.boundary import BEYOND_DEPTHS, TalentBoundary
from codesign_core.talents.uav_model import MORPHOLOGY_COLUMNS
from codesign_core.vocabulary import TALENT_COLUMNS, format_duration

CASE_TITLES = {"mrta": "Multi-robot task allocation (MRTA)", "srta": "Single-robot task allocation (SRTA)"}
CODESIGN = "codesign"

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


class ReportInputError(CorruptFileError):
    """The folder is not a finished run folder (a table or file is missing, unreadable, empty or lacks a
    column the report reads)."""


#: the columns the report reads from each table (a table must also have at least one row)
REPORT_COLUMNS: dict[str, tuple[str, ...]] = {
    "evaluation": ("case", "policy", "n_tasks", "n_uavs", "episode_seed", "completion_rate", "reachability_bound"),
    "morphology": ("case", "policy"),
    "costs": ("stage", "case", "wall_s"),
    "pareto": ("range_km", "speed_kmh", "capacity"),
    "training_history": ("decisions", "wall_s", "mean_reward", "completion_rate", "talent_range_km",
                         "talent_speed_kmh", "talent_capacity", "talent_y1", "talent_y2", "talent_std_y1",
                         "talent_std_y2"),
    "nested": ("policy", "kind", "range_km", "speed_kmh", "capacity", "mean", "ci_low", "ci_high", "training_wall_s"),
    "ablations": ("policy", "training_seed", "n_tasks", "n_uavs", "episode_seed", "completion_rate"),
    "landscape": ("y1", "y2", "range_km", "speed_kmh", "capacity", "n_tasks", "n_uavs", "episodes", "completion"),
    "teams": ("case", "talents_of", "policy", "training_seed", "n_tasks", "n_uavs", "episode_seed", "completion_rate"),
    "generalization": ("policy", "training_seed", "n_tasks", "n_uavs", "episode_seed", "completion_rate",
                       "reachability_bound", "planner_time_capped"),
}
#: the keys the report reads from nested/summary.json
NESTED_SUMMARY_KEYS: tuple[str, ...] = (
    "candidates", "cost_ratio", "paper_estimated_cost_ratio", "best_candidate", "best_is_nearest_candidate",
    "codesign_minus_best_candidate", "codesign_minus_best_candidate_ci")


def check_table(frame: pd.DataFrame, table: str, path: Path | str) -> pd.DataFrame:
    """``frame`` (read from ``path``) must have a row and every column of ``REPORT_COLUMNS[table]``;
    :class:`ReportInputError` otherwise."""
    missing = [column for column in REPORT_COLUMNS[table] if column not in frame.columns]
    if missing:
        raise ReportInputError(f"{path} lacks the column(s) {', '.join(missing)} the report needs")
    if frame.empty:
        raise ReportInputError(f"{path} is empty: the report needs at least one row")
    return frame


def _read(path: Path, table: str) -> pd.DataFrame:
    return check_table(read_table(path, table), table, path)


@dataclass
class RunResults:
    """Everything the report reads from one run folder."""

    folder: Path
    config: dict
    fronts: dict[str, pd.DataFrame]
    boundaries: dict[str, TalentBoundary]
    histories: dict[str, dict[tuple[int, str], pd.DataFrame]]  # case -> (training seed, policy) -> history
    evaluation: pd.DataFrame
    morphology: pd.DataFrame
    costs: pd.DataFrame
    cases: list[str] = field(default_factory=list)
    nested: pd.DataFrame | None = None  # from `codesign nested`, if it ran
    nested_summary: dict | None = None
    # from `codesign ablate`, per case it ran for: its evaluation rows, and their comparison
    # (codesign_core.learning.ablation)
    ablations: dict[str, pd.DataFrame] = field(default_factory=dict)
    ablation_comparison: dict[str, pd.DataFrame] = field(default_factory=dict)
    generalization: pd.DataFrame | None = None  # evaluation rows at evaluation.generalization_scales, if any
    teams: pd.DataFrame | None = None  # nearest-feasible flying each baseline's talents (codesign_core.reporting.teams)
    landscapes: dict[str, pd.DataFrame] = field(default_factory=dict)  # case -> its talent landscape, if any


def _training_histories(case_folder: Path) -> list[tuple[int, Path]]:
    """(training seed, history path) of every training of a case: ``seed-<s>/<policy>/`` folders, or
    ``<policy>/`` folders of a run made before training seeds (seed -1: unknown)."""
    found = [(int(path.parent.parent.name.removeprefix("seed-")), path)
             for path in case_folder.glob("seed-*/*/training_history.parquet")
             if path.parent.parent.name.removeprefix("seed-").isdigit()]
    if not found:
        found = [(-1, path) for path in case_folder.glob("*/training_history.parquet")]
    return sorted(found, key=lambda item: (item[0], item[1].parent.name))


def first_seed_histories(histories: dict[tuple[int, str], pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """Policy -> training history of its first training seed (what the training figures show)."""
    chosen: dict[str, pd.DataFrame] = {}
    for (_, name), history in sorted(histories.items(), key=lambda item: item[0][0]):
        chosen.setdefault(name, history)
    return {name: chosen[name] for name in sorted(chosen, key=lambda name: (name != CODESIGN, name))}


def load_run(folder: Path) -> RunResults:
    """Read a finished run folder; :class:`ReportInputError` names the first missing or bad file."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ReportInputError(f"run folder not found: {folder}")
    config_path = folder / "config.yaml"
    if not config_path.exists():
        raise ReportInputError(f"{folder} is not a run folder (no config.yaml)")
    try:
        config = read_yaml_file(config_path, "run configuration") or {}
    except CorruptFileError as exc:
        raise ReportInputError(f"cannot read {config_path}: {exc}") from None
    if not isinstance(config, dict):
        raise ReportInputError(f"{config_path} does not hold a configuration mapping")
    tables = {}
    for name in ("evaluation", "morphology", "costs"):
        path = folder / f"{name}.parquet"
        if not path.is_file():
            raise ReportInputError(f"{folder} has no {name}.parquet: the run has not finished (rerun it to resume)")
        tables[name] = _read(path, name)
    cases = [case for case in CASES if case in set(tables["evaluation"]["case"])]
    if not cases:
        raise ReportInputError(f"{folder / 'evaluation.parquet'} holds no rows of a known case ({', '.join(CASES)})")
    fronts, boundaries, histories = {}, {}, {}
    for case in cases:
        fronts[case] = _read(folder / case / "pareto.parquet", "pareto")
        boundaries[case] = TalentBoundary.load(folder / case / "boundary.json")
        histories[case] = {}
        for seed, training in _training_histories(folder / case):
            histories[case][seed, training.parent.name] = _read(training, "training_history")
            self_improvement_records(training.parent)  # checked before anything is written
        ordered = sorted(histories[case], key=lambda key: (key[1] != CODESIGN, key[1], key[0]))
        histories[case] = {key: histories[case][key] for key in ordered}
    run = RunResults(folder, config, fronts, boundaries, histories, tables["evaluation"], tables["morphology"],
                     tables["costs"], cases)
    if (folder / "nested" / "nested.parquet").is_file():
        run.nested = _read(folder / "nested" / "nested.parquet", "nested")
        summary_path = folder / "nested" / "summary.json"
        try:
            run.nested_summary = read_json_file(summary_path, "nested summary")
        except CorruptFileError as exc:
            raise ReportInputError(f"cannot read {summary_path}: {exc}") from None
        if not isinstance(run.nested_summary, dict):
            raise ReportInputError(f"{summary_path} does not hold a JSON object")
        missing = [key for key in NESTED_SUMMARY_KEYS if key not in run.nested_summary]
        if missing:
            raise ReportInputError(f"{summary_path} lacks {', '.join(missing)}")
    for case in CASES:
        if (ablation_folder(folder, case) / "ablations.parquet").is_file():
            run.ablations[case], run.ablation_comparison[case] = load_ablations(folder, case)
    for case in cases:
        if (folder / case / "landscape.parquet").is_file():
            run.landscapes[case] = _read(folder / case / "landscape.parquet", "landscape")
    for name in ("teams", "generalization"):
        if (folder / f"{name}.parquet").is_file():
            setattr(run, name, _read(folder / f"{name}.parquet", name))
    return run


def load_ablations(folder: Path, case: str = "mrta") -> tuple[pd.DataFrame, pd.DataFrame]:
    """``ablations.parquet`` of ``case`` (from `codesign ablate`, in ``RUN/ablations`` for MRTA,
    ``RUN/ablations-srta`` for SRTA) and its comparison
    (:func:`codesign_core.learning.ablation.ablation_comparison`); :class:`ReportInputError` for a table that lacks
    a column or cannot be compared (a variant on other seeds or instances than the default's)."""
    from codesign_core.learning.ablation import ablation_comparison

    path = ablation_folder(folder, case) / "ablations.parquet"
    table = _read(path, "ablations")
    try:
        return table, ablation_comparison(table)
    except ValueError as exc:
        raise ReportInputError(f"{path} cannot be compared: {exc}") from None


# ------------------------------------------------------------------------------------------------ tables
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
    nearest-feasible, of each learned policy, of OR-Tools and the reachability bound, and the share of the
    nearest-to-OR-Tools gap each learned policy closes ((policy - nearest) / (OR-Tools - nearest); below 0:
    worse than nearest, 1: level with OR-Tools; NaN where OR-Tools is less than
    :data:`MIN_CEILING_GAP_TASKS` tasks per instance above nearest). Empty without OR-Tools or nearest rows."""
    rows = evaluation[evaluation["case"] == case]
    if not {"ortools", "nearest"} <= set(rows["policy"]):
        return pd.DataFrame()
    keys = [k for k in ("training_seed", "n_tasks", "n_uavs", "episode_seed") if k in rows]
    played = rows.loc[rows["policy"] == "ortools", keys].drop_duplicates()
    rows = rows.merge(played, on=keys)
    kinds = policy_kinds(rows)
    learned = [p for p in dict.fromkeys(rows["policy"]) if kinds[p] in LEARNED_KINDS]
    out = []
    for (n_tasks, n_uavs), group in rows.groupby(["n_tasks", "n_uavs"], sort=True):
        means = group.groupby("policy")["completion_rate"].mean()
        nearest, ortools = means["nearest"], means["ortools"]
        gap = ortools - nearest
        for policy in learned:
            if policy in means:
                solver = group[group["policy"] == "ortools"]
                out.append({"n_tasks": n_tasks, "n_uavs": n_uavs, "policy": policy, "instances": len(solver),
                            "nearest": nearest, "completion": means[policy], "ortools": ortools,
                            "bound": float((solver["reachability_bound"] / solver["n_tasks"]).mean()),
                            "gap_closed": ((means[policy] - nearest) / gap if gap * n_tasks >= MIN_CEILING_GAP_TASKS
                                               else np.nan)})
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


def _generalization_markdown(table: pd.DataFrame) -> list[str]:
    def number(value: float) -> str:
        return f"{value:.3f}" if np.isfinite(value) else "n/a"

    shown = pd.DataFrame({
        "scale": [f"{t}/{u}" for t, u in zip(table["n_tasks"], table["n_uavs"])],
        "episodes (all seeds)": table["episodes"], "co-design": table["codesign"].map(number),
        "nearest-feasible": table["nearest"].map(number),
        "co-design minus nearest [95 % CI]": _intervals(table, "difference", missing="n/a"),
        "OR-Tools (its instances)": [
            f"{number(o)} vs co-design {number(c)} on {n}" + (f", {k} time-capped" if k else "") if n else "not played"
            for o, c, n, k in zip(table["ortools"], table["codesign_on_ortools_instances"], table["ortools_instances"],
                                  table["ortools_capped"])],
        "bound": table["bound"].map(number)})
    return ["## Generalization beyond the training scale (MRTA)", "",
            ("Every training seed's co-design, trained at the training scale, and nearest-feasible flying its "
             "talents, on unseen instances of larger teams and task sets (`evaluation.generalization_scales`); "
             "differences are paired by training seed and instance. OR-Tools plays only the first instances of "
             "each scale (`evaluation.generalization_ortools_episodes`), each search capped by "
             "`ortools_time_limit_s`; a capped search is flagged (its plan depends on the machine)."), "",
            _markdown_table(shown), ""]


def design_table(morphology: pd.DataFrame, case: str) -> pd.DataFrame:
    """Paper Table 2: target talents, the PSO morphology and the talents it achieves, per policy."""
    return morphology[morphology["case"] == case].reset_index(drop=True)


def training_folder(run_folder: Path, case: str, training_seed: int, name: str) -> Path:
    """Where a training of the run lives (``case/seed-<s>/<name>``, or ``case/<name>`` for a single seed)."""
    case_folder = Path(run_folder) / case
    return case_folder / f"seed-{training_seed}" / name if training_seed >= 0 else case_folder / name


def self_improvement_records(folder: Path) -> list[dict]:
    """The rounds of a training's ``self_improvement.json`` ([] without one); ``ReportInputError`` if it is
    not a list of round records."""
    path = Path(folder) / SELF_IMPROVEMENT_RECORD
    if not path.is_file():
        return []
    try:
        records = json.loads(path.read_text())
        if not isinstance(records, list) or not all(
                isinstance(r, dict) and all(isinstance(r.get(key), (int, float)) for key in (
                    "round", "greedy_completion", "best_completion", "wall_s")) for r in records):
            raise ValueError("not a list of round records")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ReportInputError(f"{path} is unreadable ({type(exc).__name__}: {exc})") from None
    return records


def team_text(talents) -> str:
    """A team (range km, speed km/h, capacity) as the report writes it: ``(9.36 km, 31.3 km/h, 4)``."""
    return f"({talents[0]:.2f} km, {talents[1]:.1f} km/h, {int(talents[2])})"


def _self_improvement_text(records: list[dict]) -> str:
    if not records:
        return ""
    first, last = records[0], records[-1]
    text = (f" Self-improvement: {len(records)} rounds; on each round's fresh training instances the greedy "
            f"completion went from {first['greedy_completion']:.3f} to {last['greedy_completion']:.3f} (best of "
            f"{last.get('rollouts', '?')}: {first['best_completion']:.3f} to {last['best_completion']:.3f}), "
            f"{sum(r['wall_s'] for r in records):.0f} s.")
    if "talents" in last and "talents_before" in first:
        moved = sum(r["talents"] != r["talents_before"] for r in records)
        text += (f" Its talent search ({last['talent_candidates']} candidates a round) moved the team in {moved} "
                 f"of them, from {team_text(first['talents_before'])} to {team_text(last['talents'])}.")
    return text


def warm_start_record(folder: Path) -> dict | None:
    """A training's ``imitation.json`` (its warm start: teacher, decisions, wall seconds), None without one;
    ``ReportInputError`` if it is not such a record."""
    path = Path(folder) / IMITATION_RECORD
    if not path.is_file():
        return None
    record = read_json_file(path, "warm-start record", error=ReportInputError)
    if not isinstance(record, dict) or not isinstance(record.get("wall_s"), (int, float)):
        raise ReportInputError(f"{path} is not a warm-start record (a JSON object with wall_s)")
    return record


def cost_table(costs: pd.DataFrame, histories: dict[str, dict[tuple[int, str], pd.DataFrame]],
               run_folder: Path | None = None) -> pd.DataFrame:
    """Wall time per stage (as measured by the flow in the invocation that wrote ``costs``), the training time
    of each policy from its own records (warm start, PPO, self-improvement rounds: the same whichever
    invocation trained it), and the paper's."""
    rows = []
    for stage, group in costs.groupby("stage", sort=False):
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


# ------------------------------------------------------------------------------------------------ figures
def write_figures(run: RunResults) -> dict[str, Path]:
    """The paper's figures from this run, under ``folder/figures``; returns name -> path."""
    figures = run.folder / "figures"
    paths: dict[str, Path] = {}
    for case in run.cases:
        label = case.upper()
        paths[f"pareto_{case}"] = figures / f"pareto_{case}.png"
        plot_talent_front(run.fronts[case], run.boundaries[case], paths[f"pareto_{case}"],
                          f"{label} talent Pareto front and boundary model (paper Fig. 3)")
        histories = first_seed_histories(run.histories[case])
        if CODESIGN in histories:
            paths[f"training_{case}"] = figures / f"training_{case}.png"
            plot_training_history(histories[CODESIGN], paths[f"training_{case}"],
                                  f"{label} co-design training history (paper Fig. {4 if case == 'mrta' else 5})",
                                  run.boundaries[case])
        if histories:
            paths[f"training_compared_{case}"] = figures / f"training_compared_{case}.png"
            plot_training_comparison(histories, paths[f"training_compared_{case}"],
                                     f"{label}: co-design and fixed-talent baselines during training")
        if case in run.landscapes:
            paths[f"landscape_{case}"] = figures / f"landscape_{case}.png"
            plot_talent_landscape(landscape_over_scales(run.landscapes[case]), _trained_teams(run, case),
                                  paths[f"landscape_{case}"], f"{label}: nearest-feasible over the talent boundary")
        paths[f"completion_{case}"] = figures / f"completion_{case}.png"
        plot_completion_by_scale(run.evaluation[run.evaluation["case"] == case], paths[f"completion_{case}"],
                                 f"{label} task completion on unseen instances "
                                 f"(paper Fig. {6 if case == 'mrta' else 7})")
    return paths


# ------------------------------------------------------------------------------------------------ text
def _cell(value, form: str | None) -> str:
    """One table cell as text: ``format(value, form)`` for a finite number given a format, else ``str``;
    a ``|`` is escaped (it would end the cell)."""
    if form is not None and isinstance(value, (int, float, np.integer, np.floating)) and np.isfinite(value):
        text = format(value, form)
    else:
        text = str(value)
    return text.replace("|", "\\|")


def _markdown_table(frame: pd.DataFrame, formats: dict[str, str] | None = None) -> str:
    """``frame`` as a Markdown (pipe) table through ``DataFrame.to_markdown`` (tabulate), no index.

    Every cell is made text first (:func:`_cell`, with ``formats[column]`` for numbers of that column), and
    tabulate is told not to re-read numbers (``disable_numparse``) nor strip spaces, so that what the report
    writes (``0.882 [0.873, 0.891]``, ``0.100``) is exactly what the table shows."""
    formats = formats or {}
    cells = [[_cell(value, formats.get(column)) for value in frame.iloc[:, i]]
             for i, column in enumerate(frame.columns)]
    text = pd.DataFrame(dict(enumerate(cells)), index=range(len(frame)), columns=range(frame.shape[1]))
    headers = [str(column).replace("|", "\\|") for column in frame.columns]
    return text.to_markdown(index=False, headers=headers, disable_numparse=True, preserve_whitespace=True)


def _completion_markdown(summary: pd.DataFrame) -> str:
    shown = pd.DataFrame({
        "scale": [f"{t}/{u}" for t, u in zip(summary["n_tasks"], summary["n_uavs"])],
        "policy": summary["policy"],
        "episodes": summary["episodes"],
        "mean [95 % CI]": _intervals(summary, "mean", ".3f", "ci_low", "ci_high"),
        "median": summary["median"].map(lambda x: f"{x:.3f}"),
        "bound": summary["reachability_bound"].map(lambda x: f"{x:.3f}"),
        "paper median": summary["paper_median"],
    })
    return _markdown_table(shown)


def _advantage_markdown(advantage: pd.DataFrame) -> str:
    shown = pd.DataFrame({
        "scale": [f"{t}/{u}" for t, u in zip(advantage["n_tasks"], advantage["n_uavs"])],
        "co-design minus": advantage["reference"],
        "mean difference [95 % CI]": _intervals(advantage, "mean_difference", low="ci_low", high="ci_high"),
        "wins / ties / losses": [f"{w} / {t} / {loss}" for w, t, loss in
                                 zip(advantage["wins"], advantage["ties"], advantage["losses"])],
    })
    return _markdown_table(shown)


def _design_markdown(designs: pd.DataFrame) -> str:
    columns = {"policy": "policy", "target_range_km": "target range km", "target_speed_kmh": "target speed km/h",
               "target_capacity": "target capacity", "range_km": "range km", "speed_kmh": "speed km/h",
               "capacity": "capacity", "error": "error"}
    columns |= {name: name for name in MORPHOLOGY_COLUMNS if name != "packages"}
    shown = designs[[c for c in columns if c in designs]].rename(columns=columns)
    formats = {name: ".3f" for name in shown.columns} | {"error": ".1e", "target capacity": ".0f", "capacity": ".0f",
                                                         "motor_power_w": ".0f", "battery_energy_wh": ".0f"}
    return _markdown_table(shown, formats)


def _front_summary(front: pd.DataFrame, boundary: TalentBoundary) -> str:
    spans = (f"range {front['range_km'].min():.1f}-{front['range_km'].max():.1f} km, speed "
             f"{front['speed_kmh'].min():.1f}-{front['speed_kmh'].max():.1f} km/h, "
             f"{front['capacity'].min():.0f}-{front['capacity'].max():.0f} packages")
    low, high = boundary.speed_quantiles
    text = (f"{len(front)} Pareto designs ({spans}); speed band between the Q{100 * low:g} and Q{100 * high:g} "
            f"lines; capacity surface of degree {boundary.capacity_degree}"
            f"{'' if boundary.capacity_quantile is None else f' fitted to the {boundary.capacity_quantile:g} quantile'}"
            f", R² {boundary.capacity_r2:.3f}")
    if boundary.capacity_model == "front_envelope":
        text += (f"; decoded capacity from the front's envelope instead (the most packages of a Pareto design with no "
                 f"less range and speed, {len(boundary.capacity_envelope)} corners)")
    if np.isfinite(boundary.beyond_front_fraction):
        deep = dict(zip(BEYOND_DEPTHS, boundary.beyond_front_deep))
        text += (f"; of {boundary.beyond_front_samples:,} decoded talents, "
                 f"{100 * boundary.beyond_front_fraction:.1f} % "
                 f"dominate a Pareto point ({100 * deep.get(0.01, np.nan):.1f} % by more than 1 %)")
    return text + "."


def _learned_talents(history: pd.DataFrame) -> str:
    last = history.iloc[-1]
    text = (f"{last['talent_range_km']:.2f} km, {last['talent_speed_kmh']:.1f} km/h, "
            f"{last['talent_capacity']:.0f} packages after {int(last['decisions']):,} decisions")
    if np.isfinite(last.get("talent_y1", np.nan)):  # learned talents (a fixed-talent run has none)
        text += f" (talent std in y space {last['talent_std_y1']:.3f} / {last['talent_std_y2']:.3f})"
    return text


def _teams_trained(cases: list[str], training: dict) -> str:
    """The trainings' scale per case the run reproduced (a run of one case says so: ``cases``)."""
    teams = {"mrta": f"{training.get('n_uavs')} UAVs for MRTA", "srta": "1 UAV for SRTA"}
    shown = f"{training.get('n_tasks')} tasks, " + ", ".join(teams[case] for case in cases)
    return shown if len(cases) > 1 else f"{shown}; the run reproduces {cases[0].upper()} only"


def _ortools_budget(evaluation: dict) -> str:
    if "ortools_solution_limit" in evaluation:
        return (f"{evaluation['ortools_solution_limit']} solutions "
                f"(capped at {evaluation.get('ortools_time_limit_s')} s)")
    return f"{evaluation.get('ortools_time_limit_s')} s"


def _network_statement(training: dict) -> str:
    """Which policy network and learning settings produced the run's numbers."""
    network = ("the GCAPCN encoder and attention decoder plus a decision-feature MLP in the pointer (distance, "
               "deadline slack, range margin; this project's default, not in the paper)"
               if training.get("decision_features", True) else
               "the paper's network: GCAPCN encoder and attention decoder only")
    talent_log_prob = ("at every decision (the authors' code)" if training.get("talent_log_prob_every_decision")
                       else "at the design step only (the paper)")
    rounds = int(training.get("self_improvement_rounds") or 0)
    symmetries = int(training.get("self_improvement_symmetries") or 1)
    images = (f" over {symmetries} symmetric images of each instance (each image's first rollout arg-max)"
              if symmetries > 1 else "")
    offsets = [int(o) for o in training.get("self_improvement_capacity_offsets") or [0]]
    teams = [("its own team" if o == 0 else
              f"its team with {abs(o)} package{'s' if abs(o) > 1 else ''} {'less' if o < 0 else 'more'}")
             for o in offsets]
    mix = (f", flown by {teams[0]}" if len(teams) == 1 else
           f", split evenly over {', '.join(teams[:-1])} and {teams[-1]}") if offsets != [0] else ""
    improvement = (f" After PPO, every learned policy self-improved for {rounds} rounds, cloning its best of "
                   f"{training.get('self_improvement_rollouts')} sampled rollouts{images} on "
                   f"{training.get('self_improvement_instances')} training instances per round{mix} (not in the "
                   "paper; docs/training.md)." if rounds else "")
    return (f"Policy network: {network}; width {training.get('width')}, {training.get('encoder_layers')} encoder "
            f"layers. Talent log-probability counted {talent_log_prob}; GAE lambda {training.get('gae_lambda')}; "
            f"{training.get('seeds', 1)} training seed(s) per learned policy.{improvement}")


def _single_robot_training(cfg: dict) -> str:
    """The settings in which the single robot's trainings differ (``srta.training``), as a sentence."""
    overrides = (cfg.get("srta") or {}).get("training") or {}
    if not overrides:
        return ""
    shown = ", ".join(f"`{key}: {value}`" for key, value in overrides.items())
    return f" The single robot's trainings differ in {shown}."


def report_markdown(run: RunResults, figures: dict[str, Path], seed: int = 0,
                    headline: dict[str, tuple[pd.DataFrame, pd.DataFrame]] | None = None) -> str:
    """The report as Markdown; figures are linked relative to the run folder."""
    cfg = run.config
    training, evaluation = cfg.get("training", {}), cfg.get("evaluation", {})
    pareto = cfg.get("pareto", {})
    generated = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# Co-design reproduction report: preset `{cfg.get('preset', '?')}`, seed {cfg.get('seed', '?')}",
        "",
        (f"Run folder `{run.folder}`, report generated {generated}. Budgets: NSGA-II {pareto.get('runs')} runs x "
        f"population {pareto.get('pop_size')} x {pareto.get('generations')} generations; "
        f"{int(training.get('total_decisions', 0)):,} training decisions per policy "
        f"({_teams_trained(run.cases, training)}); "
        f"{evaluation.get('episodes')} unseen evaluation episodes per scale, the same instances for every policy; "
        f"OR-Tools {_ortools_budget(evaluation)} per instance. The paper: 6 x 120 x 40, about 20M "
        "decisions, 250 episodes."),
        "",
        _network_statement(training) + _single_robot_training(cfg),
        "",
        ("Completion rate = tasks served before their deadline / tasks. *bound* = the mean reachability bound "
        "(tasks a UAV could serve flying straight from the depot, on time and with range to return). "
        "Intervals are 95 % bootstrap intervals of the mean over episodes; differences are paired on the same "
        "instances."),
        "",
    ]
    lines += _headline_markdown(headline_tables(run, seed) if headline is None else headline, run.evaluation)
    for case in run.cases:
        title = CASE_TITLES[case]
        lines += [f"## {title}", "", "### Talent Pareto front", "",
                  _front_summary(run.fronts[case], run.boundaries[case]), ""]
        if f"pareto_{case}" in figures:
            lines += [f"![{case} Pareto front](figures/{figures[f'pareto_{case}'].name})", ""]
        lines += ["### Training", ""]
        for (training_seed, name), history in run.histories[case].items():
            if len(history):
                seed_text = f" (training seed {training_seed})" if training_seed >= 0 else ""
                rounds = self_improvement_records(training_folder(run.folder, case, training_seed, name))
                lines.append(f"- `{name}`{seed_text}: {_learned_talents(history)}; last update's training "
                             f"completion {history['completion_rate'].iloc[-1]:.3f}.{_self_improvement_text(rounds)}")
        lines.append("")
        for key in (f"training_{case}", f"training_compared_{case}"):
            if key in figures:
                lines += [f"![{key}](figures/{figures[key].name})", ""]
        lines += ["### Task completion on unseen instances", "",
                  _completion_markdown(completion_table(run.evaluation, case, seed)), ""]
        lines += _best_of_note(run.evaluation, case)
        ceiling = ceiling_table(run.evaluation, case)
        if len(ceiling):
            shown = pd.DataFrame({
                "scale": [f"{t}/{u}" for t, u in zip(ceiling["n_tasks"], ceiling["n_uavs"])],
                "policy": ceiling["policy"], "instances": ceiling["instances"],
                "nearest": ceiling["nearest"].map("{:.3f}".format), "policy completion": ceiling["completion"].map(
                    "{:.3f}".format), "OR-Tools": ceiling["ortools"].map("{:.3f}".format),
                "bound": ceiling["bound"].map("{:.3f}".format),
                "share of the nearest-to-OR-Tools gap closed": ceiling["gap_closed"].map(
                    lambda share: f"{share:+.0%}" if np.isfinite(share)
                    else f"n/a (OR-Tools < {MIN_CEILING_GAP_TASKS:g} task above nearest)")})
            lines += [("From the greedy rule to the solver ceiling, on the instances OR-Tools played (every "
                       "training seed's talents): nearest-feasible, the learned policy, OR-Tools, the "
                       "reachability bound."), "", _markdown_table(shown), ""]
        advantage = codesign_advantage(run.evaluation, case, seed)
        if len(advantage):
            lines += ["Co-design against every other policy, paired on the same instances:", "",
                      _advantage_markdown(advantage), ""]
        if f"completion_{case}" in figures:
            lines += [f"![{case} completion](figures/{figures[f'completion_{case}'].name})", ""]
        lines += _seed_markdown(*over_training_seeds(run.evaluation, case, seed))
        if run.teams is not None:
            lines += _team_markdown(team_comparison(run.evaluation, run.teams, case, CODESIGN, seed))
        if case in run.landscapes:
            lines += _landscape_markdown(run, case, figures)
        if (run.folder / "figures" / f"episode_{case}.gif").is_file():
            lines += ["### One episode", "",
                      ("The co-design (first training seed) and nearest-feasible flying the same talents on the "
                       "same unseen instance of the training scale (`codesign render`, docs/render.md): tasks by "
                       "state, UAVs with their range and load, the clock and the running completion."), "",
                      f"![{case} episode](figures/episode_{case}.gif)", ""]
        lines += ["### Designs (paper Table 2)", "",
                  ("Target talents, the morphology PSO finds for them (package count fixed to the target "
                  "capacity) and the talents that morphology achieves; *error* is the normalized distance."), "",
                  _design_markdown(design_table(run.morphology, case)), ""]
    single_multi = single_vs_multi_robot(run.evaluation, seed=seed)
    if len(single_multi):
        shown = pd.DataFrame({
            "tasks": single_multi["n_tasks"], "team": single_multi["n_uavs"].map(lambda n: f"{n} UAVs"),
            "pairs": single_multi["pairs"], "team completion": single_multi["multi"].map("{:.3f}".format),
            "single robot": single_multi["single"].map("{:.3f}".format),
            "team minus single [95 % CI]": _intervals(single_multi, "mean_difference", low="ci_low",
                                                      high="ci_high")})
        lines += ["## Single robot against the team (paper section 4.D)", "",
                  ("Both co-designs on the same instances (same task count, same depot, tasks and deadlines; "
                   "paired by instance digest and training seed)."), "", _markdown_table(shown), ""]
    if run.generalization is not None and len(run.generalization):
        lines += _generalization_markdown(generalization_table(run.generalization, seed=seed))
    if run.nested is not None and run.nested_summary is not None:
        lines += _nested_markdown(run.nested, run.nested_summary)
    for case, comparison in run.ablation_comparison.items():
        lines += _ablation_markdown(comparison, case)
        lines += _baseline_ablation_markdown(baseline_comparison(run.ablations[case]))
    lines += ["## Compute cost (paper section 4.G)", "",
              ("Wall time of each stage on this machine, as the flow measured it in the invocation that wrote "
               "these tables (a resumed run's train stage counts only what that invocation trained; it reloads "
               "finished trainings); stages that train both cases side by side are counted once. Each training's "
               "own time, below, comes from its records (warm start, PPO, self-improvement rounds), whichever "
               "invocation trained it. The paper's workstation: i9-12900K (24 threads), RTX 3080 Ti."),
              "", _cost_markdown(cost_table(run.costs, run.histories, run.folder)), ""]
    return "\n".join(lines)


def _seed_markdown(aggregates: pd.DataFrame, improvements: pd.DataFrame) -> list[str]:
    runs = int(aggregates["n_runs"].max()) if len(aggregates) else 0
    lines = ["### Over training seeds", "",
             (f"{runs} training seed(s) per learned policy (heuristics and OR-Tools fly each seed's learned "
              "talents). A seed's score on a scale is its mean completion over the scale's instances; "
              "interquartile mean (IQM) and mean of these scores over seeds and scales, with "
              "stratified-bootstrap 95 % intervals over seeds (scales as strata), and the probability that "
              "the co-design's seed scores beat each other policy's (Agarwal et al. 2021, the rliable "
              "methods).")]
    if runs < 2:
        lines[-1] += (" **With one training seed these intervals reflect the evaluation instances only: "
                      "they support no claim about training.**")
    shown = pd.DataFrame({
        "policy": aggregates["policy"], "seeds": aggregates["n_runs"], "scales": aggregates["n_tasks"],
        "IQM [95 % CI]": _intervals(aggregates, "iqm", ".3f"),
        "mean [95 % CI]": _intervals(aggregates, "mean", ".3f")})
    lines += ["", _markdown_table(shown), ""]
    if len(improvements):
        better = pd.DataFrame({
            "co-design better than": improvements["policy"],
            "P(improvement) [95 % CI]": _intervals(improvements, "probability_of_improvement", ".2f", "poi_low",
                                                   "poi_high")})
        lines += [_markdown_table(better), ""]
    return lines


def _trained_teams(run: RunResults, case: str) -> dict[str, np.ndarray]:
    """Label -> the talents (n, 3) every training seed's co-design and each baseline flew in the evaluation."""
    rows = run.evaluation[run.evaluation["case"] == case]
    teams = {CODESIGN: rows.loc[rows["policy"] == CODESIGN, ["training_seed", *TALENT_COLUMNS]]}
    kinds = policy_kinds(rows)
    for name in sorted(p for p, kind in kinds.items() if kind == "fixed-talent"):
        teams[name] = rows.loc[rows["policy"] == name, ["training_seed", *TALENT_COLUMNS]]
    return {name: frame.drop_duplicates("training_seed")[list(TALENT_COLUMNS)].to_numpy(dtype=float)
            for name, frame in teams.items() if len(frame)}


def _landscape_markdown(run: RunResults, case: str, figures: dict[str, Path]) -> list[str]:
    """Where the trained teams lie on the greedy rule's landscape (:mod:`codesign_core.evaluation.landscape`)."""
    landscape = run.landscapes[case]
    grid = landscape_over_scales(landscape)
    best = grid.loc[grid["completion"].idxmax()]
    points, episodes = math.isqrt(len(grid)), int(landscape["episodes"].max())
    envelope = run.boundaries[case].capacity_model == "front_envelope"
    decoder = "front's envelope" if envelope else "capacity surface"
    lines = ["### Talent landscape", "",
             (f"Nearest-feasible flies each point of a {points} x {points} grid of the talent boundary (y in "
              f"[0, 1]², range then speed within its band; the capacity follows from the {decoder}) on the "
              f"evaluation's instances ({episodes} per scale), averaged over the scales. The best grid point, "
              f"({best['range_km']:.2f} km, {best['speed_kmh']:.1f} km/h, {int(best['capacity'])} packages), "
              f"completes {best['completion']:.3f}; the median point {grid['completion'].median():.3f}. Each "
              "trained team, flown by the same rule on the same instances (per training seed; the share of "
              "grid points it beats):"), ""]
    rows = run.evaluation[run.evaluation["case"] == case]
    flown = {CODESIGN: rows[rows["policy"] == "nearest"]}
    if run.teams is not None:
        teams = run.teams[(run.teams["case"] == case) & (run.teams["policy"] == "nearest")]
        flown |= {name: group for name, group in teams.groupby("talents_of", sort=True)}
    for name, group in flown.items():
        per_seed = group.groupby("training_seed").agg(
            completion=("completion_rate", "mean"), **{c: (c, "first") for c in TALENT_COLUMNS})
        cells = [f"seed {s}: ({r.range_km:.2f} km, {r.speed_kmh:.1f} km/h, {int(r.capacity)}) "
                 f"{r.completion:.3f}, above {share_of_grid_below(landscape, r.completion):.0%}"
                 for s, r in per_seed.iterrows()]
        lines.append(f"- `{name}`: " + "; ".join(cells))
    lines.append("")
    if f"landscape_{case}" in figures:
        lines += [f"![{case} talent landscape](figures/{figures[f'landscape_{case}'].name})", ""]
    return lines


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
                + (f", closing {row.gap_closed:+.0%} of the nearest-to-OR-Tools gap" if np.isfinite(row.gap_closed)
                   else "")
                for row in greedy.itertuples())
            lines.append(f"{case.upper()} co-design minus nearest-feasible on its talents: {per_scale}")
        for row in against.itertuples():
            lines.append(f"{case.upper()} co-design minus {row.baseline}: {row.minus_baseline:+.3f} "
                         f"[{row.minus_baseline_low:+.3f}, {row.minus_baseline_high:+.3f}], P(co-design better) "
                         f"{row.p_better:.2f} [{row.p_better_low:.2f}, {row.p_better_high:.2f}] over {row.seeds} "
                         "training seed(s)")
    return lines


def teams_by_seed(rows: pd.DataFrame, policy: str) -> str:
    """The team ``policy`` flew per training seed in evaluation ``rows``, seeds that flew the same team
    together: ``seeds 0, 2: (9.36 km, 31.3 km/h, 4); seed 1: (10.53 km, 29.2 km/h, 3)``; empty without rows.
    A run picks each seed's baselines around that seed's learned team, so one baseline label may stand for
    several teams."""
    rows = rows[rows["policy"] == policy]
    if "training_seed" not in rows:
        rows = rows.assign(training_seed=0)
    teams: dict[str, list[int]] = {}
    for seed, team in rows.groupby("training_seed", sort=True)[list(TALENT_COLUMNS)].first().iterrows():
        teams.setdefault(team_text(team.to_numpy()), []).append(int(seed))
    return "; ".join(f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}: {text}"
                     for text, seeds in teams.items())


def _headline_markdown(tables: dict[str, tuple[pd.DataFrame, pd.DataFrame]],
                       evaluation: pd.DataFrame | None = None) -> list[str]:
    """The headline (:mod:`codesign_core.reporting.headline`, :func:`headline_tables`): per case, the co-design
    against the greedy rule on its own talents and against the solver per scale, then against each
    fixed-talent baseline; with the run's ``evaluation``, the team each policy flew per training seed."""
    lines = []
    for case, (greedy, against) in tables.items():
        lines += [f"**{CASE_TITLES[case]}.**", ""]
        rows = None if evaluation is None else evaluation[evaluation["case"] == case]
        if rows is not None and (teams := teams_by_seed(rows, CODESIGN)):
            lines += [f"The co-design's learned team: {teams}.", ""]
        if len(greedy):
            shown = pd.DataFrame({
                "scale": [f"{t}/{u}" for t, u in zip(greedy["n_tasks"], greedy["n_uavs"])],
                "seeds": greedy["seeds"], "pairs": greedy["pairs"], "co-design": greedy["codesign"],
                "nearest-feasible on its talents": greedy["nearest"],
                "co-design minus nearest [95 % CI]": _intervals(greedy, "minus_nearest"),
                "nearest-to-OR-Tools gap closed": [
                    f"{share:+.0%} ({n} instances)" if np.isfinite(share) else "n/a"
                    for share, n in zip(greedy["gap_closed"], greedy["ceiling_instances"])]})
            lines += [_markdown_table(shown, {"co-design": ".3f", "nearest-feasible on its talents": ".3f"}), ""]
        if len(against):
            shown = pd.DataFrame({
                "co-design against": against["baseline"], "seeds": against["seeds"], "pairs": against["pairs"],
                "co-design minus it [95 % CI]": _intervals(against, "minus_baseline"),
                "P(co-design better) [95 % CI]": _intervals(against, "p_better", ".2f")})
            if rows is not None:
                shown["its team per training seed"] = [teams_by_seed(rows, b) for b in against["baseline"]]
            lines += [_markdown_table(shown), ""]
            if f"baseline-{SAME_TALENTS}" in set(against["baseline"]):
                lines += [(f"`baseline-{SAME_TALENTS}` (the run's control, not in the paper): a fixed-talent training "
                           "at each co-design's own learned talents, trained as the other baselines are. The two fly "
                           "the same team, so the co-design minus it is what learning the talents together with the "
                           "allocation does to the allocation policy."), ""]
    if not lines:
        return []
    return ["## Headline", "",
            ("Does the learned allocation beat the greedy rule, how much of the way to the solver does it go, "
             "and does co-designing the talents beat fixing them? The co-design minus nearest-feasible flying "
             "the co-design's own talents, per scale, paired by training seed and instance (two-stage "
             "bootstrap: instances, then seeds); the share of the nearest-to-OR-Tools gap it closes on the "
             "instances OR-Tools played; the co-design minus each fixed-talent baseline (scales pooled) and "
             "the probability that a co-design training seed beats a baseline's (training seeds resampled, "
             "scales as strata). A run picks each seed's baselines around that seed's own learned team, so a "
             "baseline's label may stand for several teams: its table says which team each seed flew. The "
             "sections below have the details."), "", *lines]


def _intervals(table: pd.DataFrame, column: str, form: str = "+.3f", low: str | None = None,
               high: str | None = None, missing: str | None = None) -> list[str]:
    """``column`` with its interval (columns ``low`` and ``high``, by default ``<column>_low`` and
    ``<column>_high``), one cell per row of ``table``; ``missing`` (if given) where the value is not finite."""
    lows, highs = table[low or f"{column}_low"], table[high or f"{column}_high"]
    return [missing if missing is not None and not np.isfinite(m) else f"{m:{form}} [{lo:{form}}, {hi:{form}}]"
            for m, lo, hi in zip(table[column], lows, highs)]


def _team_markdown(table: pd.DataFrame) -> list[str]:
    """The talents-or-policy table (:func:`codesign_core.reporting.teams.team_comparison`)."""
    if table.empty:
        return []

    shown = pd.DataFrame({
        "team": table["team"], "seeds": table["seeds"], "pairs": table["pairs"],
        "nearest on it": table["nearest"].map("{:.3f}".format),
        "its policy": table["learned"].map("{:.3f}".format),
        "its policy minus nearest [95 % CI]": _intervals(table, "lift", missing=""),
        "co-design's team minus it, nearest flying both [95 % CI]": _intervals(table, "team_difference", missing=""),
        "co-design minus its policy [95 % CI]": _intervals(table, "policy_difference", missing="")})
    return ["### Talents or policy", "",
            ("Nearest-feasible flies every learned policy's team on the same instances, for every training "
             "seed. The co-design's lead over a baseline (last column) is the lead its talents give the "
             "greedy rule (the team difference) plus its policy's lift over the greedy rule on its own team "
             "minus the baseline's. Paired by training seed and instance; two-stage bootstrap intervals "
             "(instances, then seeds)."), "", _markdown_table(shown), ""]


def _nested_markdown(table: pd.DataFrame, summary: dict) -> list[str]:
    shown = pd.DataFrame({
        "policy": table["policy"], "kind": table["kind"],
        "talents": [f"{r:.2f} km, {v:.1f} km/h, {c:.0f}" for r, v, c in
                    zip(table["range_km"], table["speed_kmh"], table["capacity"])],
        "completion [95 % CI]": _intervals(table, "mean", ".3f", "ci_low", "ci_high"),
        "training": table["training_wall_s"].map(format_duration),
    })
    low, high = summary["codesign_minus_best_candidate_ci"]
    return ["## Nested co-design (docs/design.md §8)", "",
            (f"{summary['candidates']} fixed-talent trainings on Pareto designs spread over the MRTA front, "
            f"evaluated with the co-design on the same instances at the training scale. Cost ratio "
            f"{summary['cost_ratio']:.1f} (their training time / the co-design's; the paper estimates "
            f"{summary['paper_estimated_cost_ratio']:.0f}). Best candidate: `{summary['best_candidate']}`"
            f"{' (the one nearest the co-designed talents)' if summary['best_is_nearest_candidate'] else ''}; "
            f"co-design minus it: {summary['codesign_minus_best_candidate']:+.3f} [{low:+.3f}, {high:+.3f}]."), "",
            _markdown_table(shown), ""]


def _ablation_markdown(table: pd.DataFrame, case: str = "mrta") -> list[str]:
    shown = pd.DataFrame({
        "variant": table["variant"], "what it changes": table["description"], "seeds": table["seeds"],
        "IQM [95 % CI]": _intervals(table, "iqm", ".3f", missing=""),
        "mean [95 % CI]": _intervals(table, "mean", ".3f", missing=""),
        "default minus variant [95 % CI]": _intervals(table, "default_minus_variant", low="difference_low",
                                                      high="difference_high", missing=""),
        "P(default > variant) [95 % CI]": _intervals(table, "p_default_better", ".2f", missing=""),
        "variant minus nearest-feasible on its team [95 % CI]": _intervals(table, "minus_nearest", missing="")})
    instances = int(table["pairs"].max() // max(int(table["seeds"].max()), 1))
    title = "## Ablations (docs/ablations.md)" if case == "mrta" else f"## Ablations of the {case.upper()} co-design"
    return [title, "",
            (f"The {case.upper()} co-design retrained with one setting changed, "
             f"{int(table['seeds'].min())} training seed(s) per variant, every variant on the same {instances} "
             "evaluation instances "
             f"({int(table['cells'].iloc[0])} scales). IQM and mean over seeds and scales with stratified-bootstrap "
             "intervals over seeds; *default minus variant* and *minus nearest-feasible* (the greedy rule flying "
             "the variant's own learned talents) are paired by training seed and instance (bootstrap over "
             "instances, then seeds); P(default > variant) is the probability of improvement over seeds "
             "(rliable)."), "",
            _markdown_table(shown), ""]


def _baseline_ablation_markdown(table: pd.DataFrame) -> list[str]:
    """Each variant against the run's fixed-talent baselines
    (:func:`codesign_core.learning.ablation.baseline_comparison`)."""
    if table.empty:
        return []
    shown = pd.DataFrame({
        "variant": table["variant"], "baseline": table["baseline"], "seeds": table["seeds"],
        "variant minus baseline [95 % CI]": _intervals(table, "variant_minus_baseline", low="difference_low",
                                                       high="difference_high"),
        "P(variant > baseline) [95 % CI]": _intervals(table, "p_variant_better", ".2f")})
    return [("Every variant against the run's own fixed-talent baselines, each flying its talents, on the "
             "training seeds the run finished them for and the same instances (paired by seed and instance; "
             "P over seeds, rliable)."), "", _markdown_table(shown), ""]


def _best_of_note(evaluation: pd.DataFrame, case: str) -> list[str]:
    """What a ``@best-of-K`` or ``@aug-S`` row is, when the case has one."""
    policies = list(dict.fromkeys(evaluation.loc[evaluation["case"] == case, "policy"]))
    sampled = [p for p in policies if "@best-of-" in p]
    augmented = [p for p in policies if "@aug-" in p]
    lines = []
    if sampled:
        lines += [(f"`{'`, `'.join(sampled)}`: the policy as a planner, K rollouts per instance and the one with the "
                   "most successes kept (for a trained policy its greedy rollout and K - 1 sampled from its task "
                   "distribution; for Feas-RND K random ones, the compute-matched baseline). Like OR-Tools it sees "
                   "the instance before flying; the rows without the suffix are the policies as they fly, one "
                   "decision at a time."), ""]
    if augmented:
        lines += [(f"`{'`, `'.join(augmented)}`: the policy's greedy plan on S images of each instance under the "
                   "symmetries of the square (rotations and reflections: the same problem, other coordinates), "
                   "the best kept (POMO's augmentation; a planner, with no sampling)."), ""]
    return lines


def _cost_markdown(costs: pd.DataFrame) -> str:
    shown = pd.DataFrame({"stage": costs["stage"], "wall time": costs["wall_s"].map(format_duration),
                          "detail": costs["detail"], "paper": costs["paper"]})
    return _markdown_table(shown)




HTML_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 78rem; margin: 2rem auto; padding: 0 1rem; line-height: 1.45; }}
table {{ border-collapse: collapse; margin: 0.6rem 0 1.2rem; font-size: 0.9rem; }}
th, td {{ border: 1px solid #ccc; padding: 0.25rem 0.55rem; text-align: left; }}
th {{ background: #f2f2f2; }}
img {{ max-width: 100%; }}
code {{ background: #f5f5f5; padding: 0 0.2rem; }}
</style></head><body>
{body}
</body></html>
"""


def markdown_to_html(markdown_text: str, title: str) -> str:
    """A standalone HTML page of the Markdown report (tables and images kept)."""
    import markdown

    body = markdown.markdown(markdown_text, extensions=["tables"])
    return HTML_PAGE.format(title=html.escape(title), body=body)


def build_report(folder: Path, seed: int = 0) -> dict[str, Path]:
    """Figures, ``report.md`` and ``report.html`` of a finished run folder; returns their paths."""
    return write_report(load_run(folder), seed)


def write_report(run: RunResults, seed: int = 0) -> dict[str, Path]:
    """Figures, ``report.md``, ``report.html`` and ``headline.json`` (the headline's tables,
    :func:`~codesign_core.reporting.headline.headline_record`) of a loaded run; returns their paths.

    Every input table is checked first (:func:`check_table`: at least one row, every column the report
    reads), so a bad table raises :class:`ReportInputError` before any figure or file is written.
    """
    check_table(run.evaluation, "evaluation", run.folder / "evaluation.parquet")
    check_table(run.morphology, "morphology", run.folder / "morphology.parquet")
    check_table(run.costs, "costs", run.folder / "costs.parquet")
    for case in run.cases:
        check_table(run.fronts[case], "pareto", run.folder / case / "pareto.parquet")
        for (training_seed, name), history in run.histories.get(case, {}).items():
            folder = run.folder / case / (f"seed-{training_seed}" if training_seed >= 0 else "") / name
            check_table(history, "training_history", folder / "training_history.parquet")
    if run.nested is not None:
        check_table(run.nested, "nested", run.folder / "nested" / "nested.parquet")
    for case, ablations in run.ablations.items():
        check_table(ablations, "ablations", ablation_folder(run.folder, case) / "ablations.parquet")
    figures = write_figures(run)
    headline = headline_tables(run, seed)
    text = report_markdown(run, figures, seed, headline)
    atomic_write_text(run.folder / HEADLINE_FILE, json.dumps(headline_record(headline), indent=2) + "\n")
    atomic_write_text(run.folder / "report.md", text)
    atomic_write_text(run.folder / "report.html", markdown_to_html(text, "Co-design reproduction report"))
    return {"report_md": run.folder / "report.md", "report_html": run.folder / "report.html",
            "headline": run.folder / HEADLINE_FILE, **figures}
