"""Checks and resolves each ``codesign`` command's own input before anything is written.

Every function here only reads: bad input raises :class:`~codesign_cli.options.UsageError` (or the
``ValueError`` of a parser, e.g. ``parse_talents``), which the CLI prints as one line with exit code 2,
before the command creates anything. Heavy modules are imported inside the functions that need them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from codesign_cli.options import Rollout, UsageError
from codesign_core.config import RunConfig, TrainingConfig, format_validation_error, validated_config
from codesign_core.output_folder import check_out_path, read_marker
from codesign_core.run_folder import saved_config

if TYPE_CHECKING:
    from codesign_core.reporting.run_results import RunResults


def finished_run_config(run_dir: Path, total_decisions: int | None) -> tuple[RunConfig, RunConfig]:
    """(the configuration of the run in ``run_dir``, the same on the dev split and with ``total_decisions`` if
    given), for the commands that train more policies beside a finished run (``nested``, ``ablate``)."""
    previous = saved_config(run_dir) if run_dir.is_dir() else None
    if previous is None:
        raise UsageError(f"{run_dir} is not a run folder (no config.yaml)")
    data = previous.model_dump(mode="json")
    data["split"] = "dev"  # what these commands train and play is a selection: never the test split's
    if total_decisions is not None:
        data["training"]["ppo"]["total_decisions"] = total_decisions
    return previous, validated_config(data)


def evaluation_policies(policy: list[str], talents: str | None) -> tuple[list[str], list[float]]:
    """(the policies of ``evaluate --policy``, each once and in order; the talents of the team they play).

    Each policy is resolved now (``codesign_core.evaluation.policies.resolve_policy``): a word of the
    registry, or the path of a checkpoint or training folder, loaded so that a corrupt or foreign file is
    refused before any work. The team is ``--talents``, else the first trained policy's talents; without
    either the heuristics and OR-Tools have no team, which is bad input.
    """
    from codesign_core.evaluation.policies import check_policy_labels, resolve_policy
    from codesign_core.vocabulary import parse_talents

    specs = []
    for name in policy:
        try:
            specs.append(resolve_policy(name))
        except ValueError as exc:
            if type(exc) is ValueError:  # an unknown word: bad input; a corrupt checkpoint keeps its own error
                raise UsageError(str(exc)) from None
            raise
    check_policy_labels(policy)  # two policies with one label would merge their rows
    learned = [spec for spec in specs if spec.learned]
    if talents is None and not learned:
        raise UsageError("--talents fixed:RANGE_KM,SPEED_KMH,CAPACITY is required for heuristic and OR-Tools policies")
    team = parse_talents(talents) if talents is not None else learned[0].loaded.talents
    return list(dict.fromkeys(policy)), [float(x) for x in team]


def evaluation_identity(policies: list[str], team: list[float]) -> dict[str, Any]:
    """What identifies an evaluation's results beside its configuration: the policies (checkpoints by
    absolute path, so that the same folder named from elsewhere is the same policy) and the team."""
    from codesign_core.evaluation.policies import POLICIES

    return {"policies": [name if name in POLICIES else os.path.abspath(name) for name in policies], "talents": team}


def scale_labels(scales: str | None) -> list[str] | None:
    """``evaluate --scales`` (comma-separated ``TASKSxUAVS``) -> checked scale labels; None: the config's."""
    from codesign_core.vocabulary import parse_scales

    return [s.label for s in parse_scales(scales)] if scales is not None else None


def training_talents(talents: str | None, boundary: Path | None) -> tuple[list[float] | None, Path | None]:
    """(the talents ``train --talents`` pins, None: co-design; the boundary to co-design against, None:
    the preset's).

    A ``--boundary`` is loaded now, so that a missing or corrupt file fails with a clear message before any
    work. With pinned talents it is only checked against: talents outside it print a warning, and no
    boundary is returned (a fixed-talent training decodes nothing).
    """
    from codesign_core.vocabulary import parse_talents

    pinned = parse_talents(talents).tolist() if talents is not None else None
    if boundary is not None:
        import numpy as np

        from codesign_core.talents.boundary import TalentBoundary

        fitted = TalentBoundary.load(boundary)  # fail now, with a clear message, if it is missing or corrupt
        if pinned is not None:
            # a warning, not a refusal: Pareto points outside the 5-95 % speed band are achievable designs
            if not fitted.within(np.asarray(pinned))[0]:
                typer.echo(f"warning: talents {talents} lie outside the boundary model of {boundary}", err=True)
            boundary = None
    return pinned, boundary


def rollout_spec(rollout: Rollout, workers: int, ray_address: str | None, n_envs: int) -> dict[str, Any] | None:
    """Where a training's episodes live: None in-process, else its Ray actors (``workers`` of them, which
    must divide the ``n_envs`` training envs) and the cluster they join."""
    if rollout == Rollout.ray:
        if workers < 1 or n_envs % workers:
            raise UsageError(f"--workers must divide the {n_envs} training envs (training.ppo.n_envs)")
        return {"workers": workers, "ray_address": ray_address}
    if ray_address is not None:
        raise UsageError("--ray-address needs --rollout ray")
    return None


def require_case(run: RunConfig, run_dir: Path, case: str, purpose: str) -> None:
    """Refuse (:class:`UsageError`) a run whose configuration leaves ``case`` out (``codesign run --case``)."""
    if case not in run.cases:
        raise UsageError(f"{run_dir} reproduced {' and '.join(run.cases)} only: it has no {case} co-design "
                         f"{purpose} (`codesign run --case {case}` reproduces it)")


def nested_config(run_dir: Path, total_decisions: int | None) -> RunConfig:
    """The configuration of ``nested`` beside the finished run in ``run_dir`` (its own, with another
    training budget if given); refuses a run without its MRTA front and co-design training."""
    from codesign_core.learning.checkpoint import latest_checkpoint
    from codesign_core.run_folder import seed_folder

    previous, cfg = finished_run_config(run_dir, total_decisions)
    require_case(previous, run_dir, "mrta", "to nest")
    codesign_dir = seed_folder(run_dir / "mrta", previous.training_seeds()[0]) / "codesign"
    if not (run_dir / "mrta" / "pareto.parquet").is_file() or latest_checkpoint(codesign_dir) is None:
        raise UsageError(f"{run_dir} has no MRTA front and co-design training yet; finish `codesign run` first")
    return cfg


@dataclass(frozen=True)
class AblationInputs:
    """What ``ablate`` trains beside a finished run."""

    names: list[str]  #: the variants, in registry order
    cfg: RunConfig  #: the run's configuration, with the ablation's training budget
    seeds: list[int]  #: the training seeds of every variant
    run_seeds: list[int]  #: the run's own training seeds (their default trainings are reused)
    same_budget: bool  #: whether the case's training settings are the run's (else the default is retrained)
    case: str = "mrta"  #: whose co-design is ablated


def ablation_inputs(run_dir: Path, variants: str | None, seeds: int | None,
                    total_decisions: int | None, case: str = "mrta") -> AblationInputs:
    """The checked input of ``ablate``: refuses unknown variants, variants whose settings do not hold
    together with the case's training settings, variants that change nothing in them (a setting of rounds
    or of a warm start the run does not have changes nothing; without ``--variants``, both kinds are left
    out), and a run without the case's boundary or without the co-design trainings the plan reuses. ``cfg``
    is the run's configuration as the case reads it (:meth:`RunConfig.for_case`: SRTA's own training
    settings, one UAV)."""
    from pydantic import ValidationError

    from codesign_core.learning.ablation import (
        ablation_seeds,
        parse_variants,
        training_plan,
        trains_as_run,
        unchanged_variants,
        variant_settings,
    )
    from codesign_core.learning.checkpoint import latest_checkpoint

    names = parse_variants(variants)  # before anything is read or written
    previous, cfg = finished_run_config(run_dir, total_decisions)
    require_case(previous, run_dir, case, "to ablate")
    if not (run_dir / case / "boundary.json").is_file():
        raise UsageError(f"{run_dir} has no {case.upper()} boundary yet; finish `codesign run` first")
    run_training = previous.for_case(case).training.model_dump(mode="json")
    misfits = {}  # variants whose settings do not hold together with the run's (before anything is trained)
    for name in names:
        try:
            TrainingConfig.model_validate(variant_settings(run_training, name))
        except ValidationError as exc:
            misfits[name] = format_validation_error(exc, f"variant {name} does not fit this run's training "
                                                    "settings", top=None)
    if misfits and variants is not None:
        raise UsageError(next(iter(misfits.values())))
    names = [name for name in names if name not in misfits]  # all variants: those that fit
    same = unchanged_variants(run_training, names, getattr(previous, case).capacity_model,
                              tuple(previous.boundary_settings(case)["speed_quantiles"]))
    if same and variants is None:  # all variants: those the run's own settings already hold are its default
        names = [name for name in names if name not in same]
    elif same:
        raise UsageError(f"variant(s) {', '.join(same)} change nothing in this run's training settings (or only "
                         "those of rounds or a warm start it does not have); leave them out of --variants")
    seed_list = ablation_seeds(previous.seed, previous.training.seeds, seeds)
    cfg = cfg.for_case(case)
    same_budget = trains_as_run(cfg.training, previous, case)
    plan = training_plan(run_dir, names, seed_list, previous.training_seeds(), same_budget, case)
    missing = [str(item.folder) for item in plan if item.reused and latest_checkpoint(item.folder) is None]
    if missing:
        raise UsageError(f"{run_dir} has no co-design training in {missing[0]} yet; finish `codesign run` first")
    return AblationInputs(names, cfg, seed_list, previous.training_seeds(), same_budget, case)


def finished_run(run_dir: Path) -> RunResults:
    """The run in ``run_dir`` loaded for its report (``codesign_core.reporting.run_results.load_run``, every table
    checked), before anything is written; refuses a path that is not a writable run folder."""
    from codesign_core.reporting.run_results import load_run

    if not run_dir.is_dir():
        raise UsageError(f"run folder not found: {run_dir}" if not run_dir.exists() else f"{run_dir} is not a folder")
    if (marker := read_marker(run_dir)) is not None and marker["command"] != "run":
        raise UsageError(f"{run_dir} holds the outputs of `codesign {marker['command']}`, not a run")
    check_out_path(run_dir, "RUN_DIR")  # writable
    return load_run(run_dir)  # and every table checked, before anything is written


def compared_groups(groups: list[str]) -> dict[str, list]:
    """``codesign lab compare``'s GROUP arguments (``NAME=FOLDER[@SEED][,FOLDER[@SEED]...]``) read into
    :func:`codesign_core.reporting.comparison.read_evaluated_policy` records, every folder checked first."""
    from codesign_core.reporting.comparison import read_evaluated_policy

    read: dict[str, list] = {}
    for text in groups:
        name, sep, folders = text.partition("=")
        name = name.strip()
        if not sep or not name or not folders.strip():
            raise UsageError(f"group '{text}': write NAME=FOLDER[,FOLDER...] (one `codesign evaluate` folder per "
                             "training seed)")
        if name in read:
            raise UsageError(f"group '{name}' is given twice")
        members = []
        for item in (f.strip() for f in folders.split(",")):
            folder, at, seed = item.rpartition("@")
            if not (at and seed.isdigit()):
                folder, seed = item, None
            if not folder:  # never the current folder (what an unset shell variable gives)
                raise UsageError(f"group '{name}': an evaluation folder is empty; name it")
            if not Path(folder).is_dir():
                raise UsageError(f"group '{name}': evaluation folder not found: {folder}")
            members.append(read_evaluated_policy(Path(folder), None if seed is None else int(seed)))
        read[name] = members
    return read


def check_serve_inputs(runs_root: Path, paper_cron: str) -> None:
    """Refuse a bad ``serve --paper-cron``, an unusable ``--runs-root``, and a missing Prefect server (neither
    ``PREFECT_API_URL`` nor a running ``codesign ui``: :func:`orchestration.prefect_api.lasting_server`)."""
    from prefect.client.schemas.schedules import CronSchedule
    from pydantic import ValidationError

    from orchestration.prefect_api import lasting_server

    try:
        CronSchedule(cron=paper_cron)
    except ValidationError:
        raise UsageError(f"--paper-cron '{paper_cron}' is not a valid cron expression") from None
    check_out_path(runs_root, "--runs-root")
    if lasting_server() is None:
        raise UsageError("no Prefect server: start one with `codesign ui` (or export PREFECT_API_URL)")


def check_devices(cfg: RunConfig) -> RunConfig:
    """Refuse (``UsageError``, one line) a training or evaluation device this machine lacks (``cuda`` without
    a CUDA device), from an option or a --config file alike, before anything is written; returns ``cfg``."""
    from codesign_core.policy.device import resolve_device

    for name, device in (("training.execution.device", cfg.training.execution.device),
                         ("evaluation.device", cfg.evaluation.device)):
        try:
            resolve_device(device)
        except ValueError as exc:
            raise UsageError(f"--device / {name} {device}: {exc}") from None
    return cfg
