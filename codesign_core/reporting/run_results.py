"""What a finished run folder holds, read and checked for the report.

:func:`load_run` reads ``config.yaml``, each case's front, boundary and training histories (with their
warm-start and self-improvement records), and the run's ``evaluation``, ``morphology`` and ``costs`` tables
(and ``teams``, ``generalization``, the nested and ablation tables where the run has them) into a
:class:`RunResults`. Every table is checked for the columns the report reads (:data:`REPORT_COLUMNS`); a
missing or bad file raises :class:`ReportInputError`, which names it, before anything is written.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from codesign_core.config import CASES, ConfigError, grouped_config
from codesign_core.io import CorruptFileError, read_json_file, read_table, read_yaml_file
from codesign_core.learning.ablation import ablation_folder
from codesign_core.learning.checkpoint import IMITATION_RECORD, SELF_IMPROVEMENT_RECORD
from codesign_core.talents.boundary import TalentBoundary

#: the co-design's policy label in a run's tables
CODESIGN = "codesign"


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
    nested: pd.DataFrame | None = None  # from `codesign lab nested`, if it ran
    nested_summary: dict | None = None
    # from `codesign lab ablate`, per case it ran for: its evaluation rows, and their comparison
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
    try:  # a run of a version before the training section's groups reads as a grouped one
        config = grouped_config(config)
    except ConfigError as exc:
        raise ReportInputError(f"{config_path}: {exc}") from None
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
    """``ablations.parquet`` of ``case`` (from `codesign lab ablate`, in ``RUN/ablations`` for MRTA,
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
