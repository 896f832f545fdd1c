"""Ablations of the co-design training (docs/ablations.md): what this project's defaults change against
the paper and the authors' code, measured over training seeds on the same evaluation instances.

A *variant* is the run's training configuration with a few :class:`~codesign_core.config.TrainingConfig`
settings overridden (:data:`VARIANTS`, read from ``codesign_core/presets/ablations.yaml``); the ``default``
variant is the run's own co-design. Every variant is trained for the same training seeds and evaluated on the
same instances, and :func:`ablation_comparison` compares each with the default:

* IQM and mean completion over training seeds x evaluation cells, with stratified-bootstrap intervals over
  training seeds (:func:`codesign_core.evaluation.statistics.aggregate_table`);
* the probability that the default completes more than the variant, with its interval
  (:func:`codesign_core.evaluation.statistics.improvement_table`);
* the paired mean difference default minus variant over the same (training seed, instance) pairs, with a
  t interval of the crossed design
  (:func:`codesign_core.evaluation.statistics.paired_seed_difference`: the variance of the seed means and of the
  instance means), so that it reflects both the instances and the seeds.

No Prefect, no Ray: the flow (``flows/ablate.py``) trains and evaluates, this module only plans folders and
compares tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from pydantic import ValidationError

from codesign_core.config import (
    RunConfig,
    TrainingConfig,
    deep_merge,
    dotted_items,
    format_validation_error,
    grouped_training,
)
from codesign_core.errors import InputError
from codesign_core.evaluation.statistics import paired_seed_difference
from codesign_core.learning.checkpoint import IMITATION_RECORD
from codesign_core.run_folder import seed_folder

#: the run's own co-design, the reference every ablation is compared with
DEFAULT = "default"
#: the evaluation label of a co-design training folder (the run's ``seed-<s>/codesign``)
CODESIGN_LABEL = "codesign"
#: the columns the comparison reads from an ablation evaluation table
EVALUATION_COLUMNS: tuple[str, ...] = ("policy", "training_seed", "n_tasks", "n_uavs", "episode_seed",
                                       "completion_rate")
#: the strata of the over-seeds aggregates: evaluation scales (a run's score on a scale is its mean
#: completion over that scale's instances, as rliable scores a run on a task by its mean return)
TASK_COLUMNS: tuple[str, ...] = ("n_tasks", "n_uavs")
#: the greedy rule each variant is also compared with, flying that variant's learned talents
NEAREST = "nearest"
#: the label prefix of the run's fixed-talent baselines, which an ablation also evaluates where trained
BASELINE_PREFIX = "baseline-"
#: columns of :func:`baseline_comparison`'s table
BASELINE_COLUMNS: tuple[str, ...] = (
    "variant", "baseline", "seeds", "pairs", "variant_minus_baseline", "difference_low", "difference_high",
    "p_variant_better", "p_variant_better_low", "p_variant_better_high",
)
#: columns of :func:`ablation_comparison`'s table
COMPARISON_COLUMNS: tuple[str, ...] = (
    "variant", "description", "overrides", "seeds", "cells", "iqm", "iqm_low", "iqm_high", "mean", "mean_low",
    "mean_high", "pairs", "default_minus_variant", "difference_low", "difference_high",
    "p_default_better", "p_default_better_low", "p_default_better_high",
    "nearest_mean", "minus_nearest", "minus_nearest_low", "minus_nearest_high",
)


@dataclass(frozen=True)
class Variant:
    """One ablation: the training settings it overrides and, in one line, what that changes."""

    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    #: the variant whose finished PPO training of the same seed this one continues (:func:`continue_training`),
    #: when its own overrides act only after PPO (``self_improvement``), so the two differ in that stage
    #: alone: the default for the self-improvement variants; None: trained from scratch
    continues: str | None = None
    #: the boundary's capacity decoder the variant co-designs against (``codesign_core.talents.boundary``,
    #: refitted on the run's front into the variant's folder); None: the run's own boundary
    capacity_model: str | None = None
    #: the speed band's quantile levels (low, high) of the refitted boundary (``boundary.speed_quantiles``);
    #: None: the run's
    speed_quantiles: tuple[float, float] | None = None

    @property
    def own_boundary(self) -> bool:
        """Whether the variant co-designs against the run's front refitted with settings of its own."""
        return self.capacity_model is not None or self.speed_quantiles is not None


#: the variants' file, beside the presets
VARIANTS_FILE = "presets/ablations.yaml"
#: the boundary decoders a variant may refit the run's front with
CAPACITY_MODELS = ("surface", "front_envelope")


def variants_from(data: Any, source: str = VARIANTS_FILE) -> dict[str, Variant]:
    """The variants of ``data`` (the mapping of :data:`VARIANTS_FILE`: name -> description, overrides,
    continues, capacity_model, speed_quantiles), checked: a :data:`DEFAULT` variant without overrides, only
    known keys, overrides that are a training section's settings (grouped as in a configuration file:
    ``network: {decision_features: false}``) and validate as one, a ``continues`` that names a variant trained
    from scratch. Raises ``ValueError`` naming the variant otherwise."""
    if not isinstance(data, dict) or DEFAULT not in data:
        raise ValueError(f"{source} must map variant names to their settings, the '{DEFAULT}' variant first")
    variants: dict[str, Variant] = {}
    for name, entry in data.items():
        if not isinstance(entry, dict) or not isinstance(entry.get("description"), str):
            raise ValueError(f"{source}: variant '{name}' needs a description")  # noqa: TRY004 - one error type
        unknown = set(entry) - {"description", "overrides", "continues", "capacity_model", "speed_quantiles"}
        overrides = entry.get("overrides") or {}
        if unknown or not isinstance(overrides, dict):
            wrong = sorted(unknown | (set() if isinstance(overrides, dict) else {"overrides"}))
            raise ValueError(f"{source}: variant '{name}' has unknown key(s) {', '.join(wrong)}")
        try:  # every key known and every value valid on its own
            overrides = grouped_training(overrides)
            TrainingConfig.model_validate(overrides)
        except ValueError as exc:
            detail = format_validation_error(exc, "overrides", None) if isinstance(exc, ValidationError) else exc
            raise ValueError(f"{source}: variant '{name}': {detail}") from None
        quantiles = entry.get("speed_quantiles")
        variant = Variant(str(name), dict(overrides), entry["description"], entry.get("continues"),
                          entry.get("capacity_model"), tuple(quantiles) if quantiles is not None else None)
        if variant.capacity_model not in (None, *CAPACITY_MODELS):
            raise ValueError(f"{source}: variant '{name}': capacity_model must be one of {', '.join(CAPACITY_MODELS)}")
        if variant.continues is not None and (variant.continues not in variants
                                              or variants[variant.continues].continues is not None):
            raise ValueError(f"{source}: variant '{name}' continues '{variant.continues}', which is not a variant "
                             "listed before it and trained from scratch")
        variants[variant.name] = variant
    if variants[DEFAULT].overrides:
        raise ValueError(f"{source}: the '{DEFAULT}' variant is the run's own training: it overrides nothing")
    return variants


def load_variants() -> dict[str, Variant]:
    """The shipped variants (:data:`VARIANTS_FILE`), read with the core-schema YAML loader and checked."""
    from importlib import resources

    from codesign_core.io import read_yaml_text

    return variants_from(read_yaml_text(resources.files("codesign_core").joinpath(VARIANTS_FILE).read_text()))


#: the registry: variant name -> what it overrides in the run's training settings (docs/ablations.md)
VARIANTS: dict[str, Variant] = load_variants()
#: the ablations a user may ask for (the default variant is always trained and compared)
ABLATIONS: tuple[str, ...] = tuple(name for name in VARIANTS if name != DEFAULT)


def parse_variants(text: str | None) -> list[str]:
    """``--variants`` (comma-separated names, None: all) -> the ablation names in registry order.

    Raises ``ValueError`` (one line, listing the valid names) for an unknown or empty name."""
    if text is None:
        return list(ABLATIONS)
    names = [name.strip() for name in text.split(",")]
    unknown = [name for name in names if name not in ABLATIONS]
    if unknown or not names:
        shown = ", ".join(repr(name) for name in unknown) or "''"
        raise InputError(f"unknown variant(s) {shown} (choose from {', '.join(ABLATIONS)}; the default variant, "
                         "the run's own co-design, is always compared)")
    return [name for name in ABLATIONS if name in names]


def variant_settings(training: dict[str, Any], name: str) -> dict[str, Any]:
    """The training settings (a ``TrainingConfig`` dump) of variant ``name``, from the run's settings."""
    return deep_merge(training, VARIANTS[name].overrides)


def acting_settings(training: dict[str, Any]) -> dict[str, Any]:
    """``training`` (a ``TrainingConfig`` dump) less the settings that change nothing in it
    (:meth:`~codesign_core.config.TrainingConfig.inert_settings`: those of rounds or of a warm start it does
    not have)."""
    settings = TrainingConfig.model_validate(training)
    acting = settings.model_dump(mode="json")
    for dotted in settings.inert_settings():
        group, name = dotted.split(".")
        acting[group].pop(name)
    return acting


def unchanged_variants(training: dict[str, Any], names: list[str], capacity_model: str = "surface",
                       speed_quantiles: tuple[float, float] | None = None) -> list[str]:
    """The variants among ``names`` that would only repeat the default: their training settings act as the
    run's do (:func:`acting_settings`: a setting of rounds or of a warm start the run does not have changes
    nothing), and their boundary's ``capacity_model`` and speed quantiles are the run's."""
    run = acting_settings(training)
    return [name for name in names if acting_settings(variant_settings(training, name)) == run
            and VARIANTS[name].capacity_model in (None, capacity_model)
            and VARIANTS[name].speed_quantiles in (None, speed_quantiles)]


def trains_as_run(training: TrainingConfig, run: RunConfig, case: str) -> bool:
    """Whether an ablation of ``case`` whose default trains with ``training`` (the case's settings, the
    ablation's budget applied) trains it as the run did, so the run's own co-designs are its default (reused).
    The case's own settings decide: a budget that ``srta.training`` pins is not changed by --total-decisions."""
    return training == run.for_case(case).training


def ablation_seeds(run_seed: int, run_seeds: int, seeds: int | None = None) -> list[int]:
    """The training seeds of an ablation: ``seeds`` of them (default: the run's count, at least 2), numbered
    like a dev run's :meth:`codesign_core.config.RunConfig.training_seeds` (``run_seed``, ``run_seed + 1``, ...):
    a selection never trains with a test run's seeds."""
    from codesign_core.config import training_seed_numbers

    count = max(2, run_seeds) if seeds is None else int(seeds)
    if count < 2:
        raise InputError("an ablation needs at least 2 training seeds")
    return training_seed_numbers(run_seed, count, "dev")


@dataclass(frozen=True)
class PlannedTraining:
    """One training of an ablation: variant, seed, its folder, and whether it is the run's own (reused)."""

    variant: str
    seed: int
    folder: Path
    reused: bool


def ablation_folder(run_dir: Path, case: str = "mrta") -> Path:
    """Where the ablations of ``case``'s co-design live in a run folder: ``RUN/ablations`` for MRTA (the
    first case ablated, so older runs keep their folder), ``RUN/ablations-srta`` for SRTA."""
    return Path(run_dir) / ("ablations" if case == "mrta" else f"ablations-{case}")


def training_plan(run_dir: Path, variants: list[str], seeds: list[int], run_training_seeds: list[int],
                  same_budget: bool = True, case: str = "mrta") -> list[PlannedTraining]:
    """Where each (variant, seed) training lives, the default first, and each variant that another one
    continues (:attr:`Variant.continues`) before it, asked for or not.

    The default variant of a seed the run trained, at the run's own settings (``same_budget``), is the
    run's co-design ``RUN/<case>/seed-<s>/codesign`` (reused, not retrained); any other default seed is
    trained into ``ABL/default/seed-<s>/codesign``, ``ABL`` being :func:`ablation_folder`. Variant ``v``
    lives in ``ABL/<v>/seed-<s>/<v>``, so each folder's name is its evaluation label (``codesign`` for the
    default)."""
    run_dir, out = Path(run_dir), ablation_folder(run_dir, case)
    plan = []
    for seed in seeds:
        if same_budget and seed in run_training_seeds:
            plan.append(PlannedTraining(DEFAULT, seed, seed_folder(run_dir / case, seed) / CODESIGN_LABEL, True))
        else:
            plan.append(PlannedTraining(DEFAULT, seed, seed_folder(out / DEFAULT, seed) / CODESIGN_LABEL, False))
    continued = [VARIANTS[name].continues for name in variants]
    names = [name for name in ABLATIONS if name in variants or name in continued]
    for name in names:
        plan += [PlannedTraining(name, seed, seed_folder(out / name, seed) / name, False) for seed in seeds]
    return plan


def finished_baselines(run_dir: Path, case: str, seed: int, training: dict[str, Any]) -> list[Path]:
    """The run's fixed-talent baseline trainings of ``case`` and ``seed`` that are finished at the
    ``training`` settings (a ``TrainingConfig`` dump: every PPO update and every self-improvement round
    done), sorted; an interrupted run's unfinished baselines are left out."""
    from codesign_core.learning.checkpoint import latest_checkpoint, load_checkpoint

    settings = TrainingConfig.model_validate(training)
    updates = settings.ppo.total_decisions // settings.ppo.decisions_per_update
    found = []
    for folder in sorted(seed_folder(Path(run_dir) / case, seed).glob(f"{BASELINE_PREFIX}*")):
        checkpoint = latest_checkpoint(folder)
        if checkpoint is None:
            continue
        state = load_checkpoint(checkpoint)
        if int(state["updates"]) >= updates and \
                len(state.get("self_improvement", [])) >= settings.self_improvement.rounds:
            found.append(folder)
    return found


#: what a continued variant takes over from the training folder it continues
CONTINUED_FILES: tuple[str, ...] = ("training_history.parquet", IMITATION_RECORD)


def continue_training(source_folder: Path, folder: Path) -> bool:
    """Give a continuing variant's training ``folder`` the final PPO checkpoint and history
    (:data:`CONTINUED_FILES`) of ``source_folder`` (the variant it continues), so that its training resumes
    after PPO; returns whether it did. A folder that already holds a checkpoint (its own progress) is left
    alone; ``ValueError`` if the source has none."""
    from codesign_core.io import atomic_write_bytes
    from codesign_core.learning.checkpoint import latest_checkpoint, ppo_checkpoint

    folder = Path(folder)
    if latest_checkpoint(folder) is not None:
        return False
    checkpoint = latest_checkpoint(source_folder)
    if checkpoint is None:
        raise InputError(f"{source_folder} holds no checkpoint to continue")
    # a source that self-improved itself (a run configured with rounds) is continued from before its rounds
    source = ppo_checkpoint(source_folder) or checkpoint
    for name in CONTINUED_FILES:  # history first, then the checkpoint: the folder resumes only once both are in
        if (Path(source_folder) / name).is_file():
            atomic_write_bytes(folder / name, (Path(source_folder) / name).read_bytes())
    atomic_write_bytes(folder / "checkpoints" / checkpoint.name, source.read_bytes())
    return True


def label_variants(evaluation: pd.DataFrame) -> pd.DataFrame:
    """An evaluation table of one ablation seed with its policy labels made variant names (the default's
    training folder is labelled ``codesign``); ``talents_of`` says whose talents each row flies (its own)."""
    policy = evaluation["policy"].replace({CODESIGN_LABEL: DEFAULT})
    return evaluation.assign(policy=policy, talents_of=policy)


def label_nearest(evaluation: pd.DataFrame, variant: str) -> pd.DataFrame:
    """An evaluation table of nearest-feasible flying ``variant``'s learned talents (``talents_of``)."""
    return evaluation.assign(talents_of=variant)


# ------------------------------------------------------------------------------------------ comparison
def _check_evaluation(evaluation: pd.DataFrame) -> None:
    missing = [column for column in EVALUATION_COLUMNS if column not in evaluation.columns]
    if missing:
        raise ValueError(f"the ablation table lacks the column(s) {', '.join(missing)}")
    if evaluation.empty:
        raise ValueError("the ablation table has no rows")
    if DEFAULT not in set(evaluation["policy"]):
        raise ValueError(f"the ablation table has no rows of the '{DEFAULT}' variant")


def ablation_comparison(evaluation: pd.DataFrame, n_resamples: int = 2000, confidence: float = 0.95,
                        seed: int = 0) -> pd.DataFrame:
    """Every variant of an ablation table against the default, one row per variant (default first).

    ``evaluation``: columns :data:`EVALUATION_COLUMNS`, ``policy`` holding variant names (the default as
    ``default``), every variant scored for the same training seeds on the same instances. Per variant: the
    seeds and evaluation scales (a seed's score on a scale: its mean completion there), IQM and mean with
    stratified-bootstrap intervals over training seeds (scales as strata), and, for the ablations, the paired
    mean difference default minus variant (:func:`paired_seed_difference`) and P(default > variant) with its
    interval. The default's own row has NaN there. Where the table also holds nearest-feasible rows
    (``policy == "nearest"``, ``talents_of`` the variant whose talents they fly), every variant gets its
    paired difference to the greedy rule on its own team (``minus_nearest``, :func:`_against_nearest`).
    Columns :data:`COMPARISON_COLUMNS`.
    """
    from codesign_core.evaluation.statistics import aggregate_table, improvement_table

    _check_evaluation(evaluation)
    greedy = evaluation[evaluation["policy"] == NEAREST]
    evaluation = evaluation[(evaluation["policy"] != NEAREST) & ~evaluation["policy"].str.startswith(BASELINE_PREFIX)]
    keys = {"policy_col": "policy", "run_col": "training_seed", "task_cols": TASK_COLUMNS,
            "score_col": "completion_rate", "n_resamples": n_resamples, "confidence": confidence, "seed": seed}
    aggregates = aggregate_table(evaluation, **keys).set_index("policy")
    improvements = improvement_table(evaluation, DEFAULT, **keys).set_index("policy")
    names = [name for name in VARIANTS if name in aggregates.index]
    names += sorted(name for name in aggregates.index if name not in VARIANTS)  # from an older registry
    rows = []
    for name in names:
        stats = aggregates.loc[name]
        variant = VARIANTS.get(name, Variant(name, {}, "(not in this version's registry)"))
        row = {"variant": name, "description": variant.description,
               "overrides": ", ".join(f"{k}={v}" for k, v in dotted_items(variant.overrides)),
               "seeds": int(stats["n_runs"]), "cells": int(stats["n_tasks"]),
               **{k: float(stats[k]) for k in ("iqm", "iqm_low", "iqm_high", "mean", "mean_low", "mean_high")},
               "pairs": 0, "default_minus_variant": np.nan, "difference_low": np.nan, "difference_high": np.nan,
               "p_default_better": np.nan, "p_default_better_low": np.nan, "p_default_better_high": np.nan,
               **_against_nearest(evaluation, greedy, name, n_resamples, confidence, seed)}
        if name != DEFAULT:
            difference = paired_seed_difference(evaluation, DEFAULT, name, n_resamples, confidence, seed)
            better = improvements.loc[name]
            row |= {"pairs": difference["pairs"], "default_minus_variant": difference["mean_difference"],
                    "difference_low": difference["ci_low"], "difference_high": difference["ci_high"],
                    "p_default_better": float(better["probability_of_improvement"]),
                    "p_default_better_low": float(better["poi_low"]),
                    "p_default_better_high": float(better["poi_high"])}
        rows.append(row)
    return pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS))


def baseline_comparison(evaluation: pd.DataFrame, n_resamples: int = 2000, confidence: float = 0.95,
                        seed: int = 0) -> pd.DataFrame:
    """Every variant against each of the run's fixed-talent baselines in the ablation table (rows whose
    ``policy`` starts with ``baseline-``: the run's trained baselines of the same training seeds, each
    flying its own talents), on the training seeds and instances both have. One row per (variant,
    baseline): the paired mean difference variant minus baseline (:func:`paired_seed_difference`) and
    P(variant > baseline) over seeds with its interval (rliable). No rows without baseline rows. Columns
    :data:`BASELINE_COLUMNS`."""
    from codesign_core.evaluation.statistics import improvement_table

    _check_evaluation(evaluation)
    baselines = sorted(p for p in set(evaluation["policy"]) if p.startswith(BASELINE_PREFIX))
    names = [name for name in VARIANTS if name in set(evaluation["policy"])]
    keys = {"policy_col": "policy", "run_col": "training_seed", "task_cols": TASK_COLUMNS,
            "score_col": "completion_rate", "n_resamples": n_resamples, "confidence": confidence, "seed": seed}
    rows = []
    for baseline in baselines:
        seeds = set(evaluation.loc[evaluation["policy"] == baseline, "training_seed"])
        for name in names:
            pair = evaluation[evaluation["policy"].isin([name, baseline]) & evaluation["training_seed"].isin(seeds)]
            difference = paired_seed_difference(pair, name, baseline, n_resamples, confidence, seed)
            better = improvement_table(pair, name, **keys).iloc[0]
            rows.append({"variant": name, "baseline": baseline, "seeds": len(seeds), "pairs": difference["pairs"],
                         "variant_minus_baseline": difference["mean_difference"],
                         "difference_low": difference["ci_low"], "difference_high": difference["ci_high"],
                         "p_variant_better": float(better["probability_of_improvement"]),
                         "p_variant_better_low": float(better["poi_low"]),
                         "p_variant_better_high": float(better["poi_high"])})
    return pd.DataFrame(rows, columns=list(BASELINE_COLUMNS))


def _against_nearest(evaluation: pd.DataFrame, greedy: pd.DataFrame, name: str, n_resamples: int,
                     confidence: float, seed: int) -> dict[str, float]:
    """Variant ``name`` minus nearest-feasible flying its talents, paired by (training seed, instance), with
    :func:`paired_seed_difference`'s interval; NaN where the table has no such nearest rows."""
    empty = {"nearest_mean": np.nan, "minus_nearest": np.nan, "minus_nearest_low": np.nan,
             "minus_nearest_high": np.nan}
    if "talents_of" not in greedy or not (greedy["talents_of"] == name).any():
        return empty
    rows = pd.concat([evaluation[evaluation["policy"] == name], greedy[greedy["talents_of"] == name]])
    difference = paired_seed_difference(rows, name, NEAREST, n_resamples, confidence, seed)
    return {"nearest_mean": float(greedy.loc[greedy["talents_of"] == name, "completion_rate"].mean()),
            "minus_nearest": difference["mean_difference"], "minus_nearest_low": difference["ci_low"],
            "minus_nearest_high": difference["ci_high"]}


def ablation_summary(comparison: pd.DataFrame, training_wall_s: dict[str, dict[int, float]] | None = None,
                     total_decisions: int | None = None) -> dict[str, Any]:
    """A JSON-safe summary of a comparison (summary.json): one record per variant, and the budget."""
    records = [{key: (None if isinstance(value, float) and not np.isfinite(value) else
                      value.item() if hasattr(value, "item") else value) for key, value in row.items()}
               for row in comparison.to_dict("records")]
    walls = {name: {str(s): float(w) for s, w in per_seed.items()}
             for name, per_seed in (training_wall_s or {}).items()}
    return {"total_decisions": total_decisions, "variants": records, "training_wall_s": walls}
