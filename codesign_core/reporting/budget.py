"""The training budget by phase: what each phase of a training simulated and what it cost.

A training here is more than the paper's PPO: a warm start cloning a teacher's plans, PPO itself, rounds of
cloning the policy's own best sampled rollouts, and, in a co-design's rounds, a talent search that flies
candidate teams greedily. Counting PPO decisions alone would understate the budget several times over, so
:func:`training_phases` reads every phase from a training folder's own records:

* ``warm-start`` (``imitation.json``): the teacher's episodes and decisions (OR-Tools plans every episode);
* ``ppo`` (``training_history.parquet``): the environment's episodes and decisions;
* ``rounds`` (``self_improvement.json``): K sampled rollouts of every round instance; decisions estimated from
  the kept rollouts' decisions per episode (marked approximate);
* ``talent-search`` (the same records): one greedy episode per candidate team and round instance; decisions
  estimated likewise.

Seconds are wall seconds and the training process's CPU seconds (core-seconds; a record written before CPU
seconds were recorded counts its wall seconds as NaN core-seconds). The paper trains with PPO alone, about
20M decisions in about 350k episodes (section 4.B and the authors' code).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: the phases of a training, in order
PHASES: tuple[str, ...] = ("warm-start", "ppo", "rounds", "talent-search")
#: columns of :func:`training_phases` and :func:`phase_budget`
PHASE_COLUMNS: tuple[str, ...] = ("phase", "episodes", "decisions", "decisions_estimated", "wall_s", "cpu_s")
#: the paper's training budget of one policy: PPO only (episodes, decisions)
PAPER_PHASES: dict[str, tuple[float, float]] = {"ppo": (350_000.0, 20_000_000.0)}


def _number(record: dict, key: str) -> float:
    value = record.get(key)
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else np.nan


def training_phases(history: pd.DataFrame, warm_start: dict | None, rounds: list[dict]) -> pd.DataFrame:
    """One row per phase the training had (columns :data:`PHASE_COLUMNS`), from its history, its warm-start
    record (None: none) and its round records."""
    rows = []
    if warm_start:
        rows.append({"phase": "warm-start", "episodes": _number(warm_start, "episodes"),
                     "decisions": _number(warm_start, "decisions"), "decisions_estimated": False,
                     "wall_s": _number(warm_start, "wall_s"), "cpu_s": _number(warm_start, "cpu_s")})
    if len(history):
        last = history.iloc[-1]
        rows.append({"phase": "ppo", "episodes": float(history["episodes"].sum()) if "episodes" in history else np.nan,
                     "decisions": float(last["decisions"]), "decisions_estimated": False,
                     "wall_s": float(last["wall_s"]), "cpu_s": float(last["cpu_s"]) if "cpu_s" in history else np.nan})
    if rounds:
        rollout_episodes = search_episodes = rollout_decisions = search_decisions = 0.0
        wall = cpu = search_wall = search_cpu = 0.0
        for record in rounds:
            episodes = _number(record, "rollout_episodes")
            if not np.isfinite(episodes):
                episodes = _number(record, "instances") * _number(record, "rollouts")
            kept = _number(record, "instances") * max(_number(record, "window_rounds"), 1.0)
            per_episode = _number(record, "decisions") / kept if kept > 0 else np.nan
            searched = _number(record, "search_episodes") if "search_episodes" in record else (
                _number(record, "talent_candidates") * _number(record, "instances") if "talent_candidates" in record
                else 0.0)
            rollout_episodes += episodes
            rollout_decisions += episodes * per_episode
            search_episodes += searched
            search_decisions += searched * per_episode
            search_wall += _number(record, "search_s") if "search_s" in record else 0.0
            search_cpu += _number(record, "search_cpu_s") if "search_cpu_s" in record else 0.0
            wall += _number(record, "wall_s")
            cpu += _number(record, "cpu_s")
        rows.append({"phase": "rounds", "episodes": rollout_episodes, "decisions": rollout_decisions,
                     "decisions_estimated": True, "wall_s": wall - search_wall, "cpu_s": cpu - search_cpu})
        if search_episodes:
            rows.append({"phase": "talent-search", "episodes": search_episodes, "decisions": search_decisions,
                         "decisions_estimated": True, "wall_s": search_wall, "cpu_s": search_cpu})
    return pd.DataFrame(rows, columns=list(PHASE_COLUMNS))


def run_phase_rows(run_folder: Path, trainings: list[tuple[str, int, str]]) -> pd.DataFrame:
    """Every training's phases of a run, for ``costs.parquet``: ``trainings`` lists (case, training seed,
    policy folder name); rows have ``stage`` ``train:<phase>``, ``case``, ``training_seed``, ``policy`` and
    :data:`PHASE_COLUMNS` but ``phase``."""
    from codesign_core.io import read_table
    from codesign_core.reporting.run_results import self_improvement_records, training_folder, warm_start_record

    frames = []
    for case, seed, policy in trainings:
        folder = training_folder(Path(run_folder), case, seed, policy)
        path = folder / "training_history.parquet"
        history = read_table(path, "training_history") if path.is_file() else pd.DataFrame()
        phases = training_phases(history, warm_start_record(folder), self_improvement_records(folder))
        frames.append(phases.assign(stage="train:" + phases["phase"], case=case, training_seed=seed, policy=policy))
    if not frames:
        return pd.DataFrame(columns=["stage", "case", "training_seed", "policy", *PHASE_COLUMNS[1:]])
    table = pd.concat(frames, ignore_index=True)
    return table[["stage", "case", "training_seed", "policy", *PHASE_COLUMNS[1:]]]


def phase_budget(costs: pd.DataFrame) -> pd.DataFrame:
    """Per case and phase, summed over the run's trainings (the ``train:<phase>`` rows of ``costs.parquet``):
    trainings, episodes, decisions (``decisions_estimated`` if any part is), wall and core seconds, and per
    training the episodes and decisions beside the paper's (NaN where the paper has no such phase). Empty
    without phase rows."""
    rows = costs[costs["stage"].astype(str).str.startswith("train:")] if "stage" in costs else costs.iloc[:0]
    if rows.empty:
        return pd.DataFrame(columns=["case", "phase", "trainings", "episodes", "decisions", "decisions_estimated",
                                     "wall_s", "cpu_s", "episodes_per_training", "paper_episodes",
                                     "decisions_per_training", "paper_decisions"])
    out = []
    for (case, stage), group in rows.groupby(["case", "stage"], sort=False):
        phase = stage.removeprefix("train:")
        paper = PAPER_PHASES.get(phase, (np.nan, np.nan))
        trainings = len(group)
        out.append({"case": case, "phase": phase, "trainings": trainings,
                    "episodes": float(group["episodes"].sum()), "decisions": float(group["decisions"].sum()),
                    "decisions_estimated": bool(group["decisions_estimated"].astype(bool).any()),
                    "wall_s": float(group["wall_s"].sum()), "cpu_s": float(group["cpu_s"].sum(min_count=1)),
                    "episodes_per_training": float(group["episodes"].mean()), "paper_episodes": paper[0],
                    "decisions_per_training": float(group["decisions"].mean()), "paper_decisions": paper[1]})
    table = pd.DataFrame(out)
    table["order"] = table["phase"].map({phase: i for i, phase in enumerate(PHASES)})
    return table.sort_values(["case", "order"], kind="stable").drop(columns="order").reset_index(drop=True)
