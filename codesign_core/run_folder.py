"""The run folder's contract: one configuration per folder, so a rerun resumes and never mixes results.

A reproduction writes its resolved configuration to ``DIR/config.yaml`` before any stage. Rerunning on
the same folder with the same configuration resumes (finished stages are reused, training continues from
its checkpoints). A different configuration is refused, because the folder's tables, checkpoints and
cached results would then describe two experiments; ``--force`` removes the files the previous run
wrote first (``codesign_core.output_folder.discard_outputs``). Where the work runs (``execution``, the
evaluation and training executors) does not change results, so it may differ between the runs; so may a
setting of a stage the previous run left off (self-improvement's instances when it ran no rounds).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from codesign_core.config import CASES, ConfigError, RunConfig, validated_config
from codesign_core.errors import InputError
from codesign_core.io import read_yaml_file

#: sub-folder of a run folder holding Prefect's persisted task results (the resume cache)
TASK_RESULTS = ".task-results"
#: what a reproduction writes into its folder
#: a run's record of its stages: the estimate made at its start and the time each stage took
#: (:mod:`codesign_core.run_estimate`)
STAGES_FILE = "run_stages.json"
RUN_OUTPUTS: tuple[str, ...] = (*CASES, "figures", TASK_RESULTS, "evaluation.parquet", "teams.parquet",
                                "morphology.parquet", "costs.parquet", "generalization.parquet", "report.md",
                                "report.html", "headline.json", STAGES_FILE, "config.yaml")
#: settings that say where work runs or how often a training saves itself, not what is computed (a training
#: resumed from any checkpoint ends as an uninterrupted one does)
PLACEMENT_KEYS: tuple[tuple[str, ...], ...] = (("execution",), ("evaluation", "executor"), ("evaluation", "device"),
                                               ("training", "execution"))


def seed_folder(case_folder: Path | str, training_seed: int) -> Path:
    """Where a reproduction keeps one training seed's policies of a case: ``<case>/seed-<s>/`` (with
    ``codesign/``, ``baseline-<name>/`` and ``evaluation/``)."""
    return Path(case_folder) / f"seed-{int(training_seed)}"


class RunFolderError(InputError):
    """The folder holds a run of another configuration, or an unreadable one (one-line message)."""


def _comparable(config: RunConfig) -> dict[str, Any]:
    """``config`` as a rerun is compared with it: its dump with the single robot's training as the settings
    it trains with (``srta.training`` holds only overrides, so an override equal to the inherited value
    changes nothing), without the placement settings (:data:`PLACEMENT_KEYS`, in both training sections)."""
    dump = config.model_dump(mode="json")
    data = {key: dict(value) if isinstance(value, dict) else value for key, value in dump.items()}
    data["srta"]["training"] = config.case_training("srta").model_dump(mode="json")
    for path in (*PLACEMENT_KEYS, *(("srta", *path) for path in PLACEMENT_KEYS if path[0] == "training")):
        holder = data
        for key in path[:-1]:
            holder = holder.get(key, {})
        holder.pop(path[-1], None)
    return data


def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(dict.fromkeys([*old, *new]))
        return [d for key in keys for d in _differences(old.get(key), new.get(key), f"{prefix}{key}.")]
    return [] if old == new else [prefix.rstrip(".")]


def saved_config(folder: Path) -> RunConfig | None:
    """The configuration a previous run wrote into ``folder`` (None: no previous run)."""
    path = Path(folder) / "config.yaml"
    if not path.exists() and not path.is_symlink():
        return None
    try:  # a regular file of bounded size only: a FIFO planted as config.yaml must not block
        return validated_config(read_yaml_file(path, "configuration", error=RunFolderError))
    except (RunFolderError, ConfigError):
        raise RunFolderError(f"{path} is unreadable or not a codesign configuration; "
                             "use another --out, or --force to replace that run") from None


def check_run_folder(folder: Path, config: RunConfig, allowed: tuple[str, ...] = ()) -> None:
    """Refuse ``folder`` if it holds a run made with a configuration other than ``config``.

    Placement settings (:data:`PLACEMENT_KEYS`), the dotted keys in ``allowed`` (a section's name allows
    every key in it) and the settings that changed nothing in the previous run
    (:meth:`RunConfig.inert_settings`: a changed default of a stage it left off) may differ, and ``cases``
    may gain a case (``codesign run --case srta`` first, both cases later, in the same folder).
    """
    previous = saved_config(folder)
    if previous is None:
        return
    changed = _differences(_comparable(previous), _comparable(config))
    tolerated = (*allowed, *previous.inert_settings())

    def is_tolerated(key: str) -> bool:  # the single robot's training inherits what the training section allows
        if key == "cases":  # a rerun may add a case: a case's results do not depend on the other's
            return set(previous.cases) <= set(config.cases) or "cases" in tolerated
        names = (key, key.removeprefix("srta.")) if key.startswith("srta.training.") else (key,)
        return any(name == t or name.startswith(f"{t}.") for name in names for t in tolerated)

    # a change of the training section shows in the single robot's training too: name it once
    changed = [key for key in changed if not is_tolerated(key)
               and not (key.startswith("srta.training.") and key.removeprefix("srta.") in changed)]
    if changed:
        shown = ", ".join(changed[:4]) + (f" and {len(changed) - 4} more" if len(changed) > 4 else "")
        raise RunFolderError(f"{folder} holds a run made with another configuration ({shown} differ); "
                             "use another --out, a --config file setting them as that run's config.yaml does "
                             "(to resume it after a preset changed), or --force to replace that run")
