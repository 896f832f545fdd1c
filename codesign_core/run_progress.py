"""How far a reproduction has got: every training a run folder plans, read from its files (nothing is locked, loaded
with torch, or written), for ``codesign progress``.

A training is at PPO update N when its newest checkpoint is ``checkpoints/update_N.pt``
(:func:`~codesign_core.learning.checkpoint.latest_checkpoint`: the file name is enough), and past PPO at round K
when its ``self_improvement.json`` holds K rounds; it is finished when both reach its settings' budget. A training
whose folder exists without a checkpoint is in its warm start until ``imitation.json`` is written (the seconds of
each phase come from those records and the training history, and the time left in the current phase is that phase's
pace so far). The run plans per case and training seed one co-design and, once that has finished, one training per
fixed-talent baseline kind (:func:`~codesign_core.talents.baselines.baseline_kinds`); the baselines not yet picked
are counted, not named. The training time a run has left (:attr:`RunProgress.training_left_s`) is each unfinished
training's expected wall time, the mean of the finished trainings of its case and kind (co-design or baseline; while
there are none, of its case, else of all), less its time so far, shared among the trainings that run side by side.
The evaluation is done when the run's ``evaluation.parquet`` exists, and the report when ``report.md`` does.
Whether a command is writing the run now comes from the holder its lock file names
(:func:`~codesign_core.output_folder.active_writer`): a training "in PPO" of a run nobody writes is paused, and
resumes when the run's command is given again. While a command writes the run, a training it has started or resumed
is running (its ``training_started.json`` is newer than the command's lock), and an unfinished one it has not is
waiting for a free worker (the run resumes it once one is free).

The folders of ``codesign train`` (one training), ``ablate`` (per variant and seed) and ``nested`` (per candidate)
are read the same way; :func:`folder_progress` reads any of them, the command coming from the folder's marker.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

from codesign_core.config import TrainingConfig
from codesign_core.io import read_json_file, read_table
from codesign_core.learning.checkpoint import (
    CHECKPOINT_PATTERN,
    IMITATION_RECORD,
    SELF_IMPROVEMENT_RECORD,
    TRAINING_STARTED,
    latest_checkpoint,
)
from codesign_core.output_folder import LOCK, MARKER, active_writer, read_marker
from codesign_core.run_folder import RunFolderError, saved_config, seed_folder
from codesign_core.talents.baselines import baseline_kinds
from codesign_core.vocabulary import format_duration

#: the talent columns of a training history (km, km/h, packages)
_HISTORY_TALENTS = ("talent_range_km", "talent_speed_kmh", "talent_capacity")


@dataclass(frozen=True)
class TrainingProgress:
    """One planned training of a run: where it stands. ``talents`` (R km, v km/h, C) is the team it flew
    last (its history's last update, or its last round's team after a talent search); ``warm_start_s``,
    ``ppo_s`` and ``rounds_s`` the seconds its warm start, its PPO updates and its rounds took so far
    (``wall_s``: their sum); ``greedy`` and ``best`` its last round's greedy and kept completion on that
    round's instances (None before any round). ``started``: its folder exists; ``warm_start`` its settings'
    teacher (None: no warm start) and ``warmed`` whether that warm start has finished. ``running``: whether the
    command writing the run trains it now (None: unknown, when no command writes the run or the training has no
    :data:`~codesign_core.learning.checkpoint.TRAINING_STARTED` record, as a training of an earlier codesign)."""

    case: str
    training_seed: int
    policy: str
    updates: int
    total_updates: int
    rounds: int
    total_rounds: int
    talents: tuple[float, float, float] | None
    ppo_s: float = 0.0
    rounds_s: float = 0.0
    greedy: float | None = None
    best: float | None = None
    started: bool = False
    warm_start: str | None = None
    warmed: bool = False
    warm_start_s: float = 0.0
    running: bool | None = None

    @property
    def waiting(self) -> bool:
        """Started, unfinished and not trained now by the command writing the run: it waits for a free worker."""
        return self.started and not self.finished and self.running is False

    @property
    def wall_s(self) -> float:
        return self.warm_start_s + self.ppo_s + self.rounds_s

    @property
    def finished(self) -> bool:
        return self.updates >= self.total_updates and self.rounds >= self.total_rounds

    @property
    def state(self) -> str:
        if self.finished:
            return "finished"
        if self.updates == 0:
            if not self.started:
                return "not started"
            return "in its warm start" if self.warm_start is not None and not self.warmed else "in PPO"
        return "in PPO" if self.updates < self.total_updates else "self-improving"

    @property
    def phase_left_s(self) -> float | None:
        """Seconds left in its current phase at that phase's pace so far: PPO's remaining updates at its mean
        seconds per update, or the remaining rounds at their mean seconds per round; None when finished, not
        started, in its warm start or before the phase's first update or round."""
        if self.finished or self.updates == 0:
            return None
        if self.updates < self.total_updates:
            return self.ppo_s / self.updates * (self.total_updates - self.updates)
        return self.rounds_s / self.rounds * (self.total_rounds - self.rounds) if self.rounds else None

    @property
    def kind(self) -> str:
        """``codesign``, ``baseline`` or an ablation's variant (a nested search's candidates are all ``candidate``):
        trainings of one kind and case take about as long."""
        if self.policy.startswith("baseline-"):
            return "baseline"
        return "candidate" if self.policy.startswith("candidate-") else self.policy


@dataclass(frozen=True)
class RunProgress:
    """A run folder's trainings (those with a folder, in case, seed, policy order), the baselines still to
    be picked per case (they are picked when their seed's co-design finishes), whether the evaluation and the
    report are written, the command writing the run now (None: no command is, so nothing moves), and how
    many trainings run side by side (``parallel``: the run's workers, one training each)."""

    folder: Path
    preset: str | None
    trainings: list[TrainingProgress]
    unpicked: dict[str, int]
    evaluated: bool
    reported: bool
    writer: str | None = None
    parallel: int = 1
    command: str = "run"
    #: the folders of ``codesign lab ablate`` and ``nested`` inside a run (each has a progress of its own)
    inside: tuple[Path, ...] = ()

    @property
    def unpicked_baselines(self) -> int:
        return sum(self.unpicked.values())

    @property
    def planned(self) -> int:
        return len(self.trainings) + self.unpicked_baselines

    @property
    def finished(self) -> int:
        return sum(t.finished for t in self.trainings)

    def pace_s(self, case: str, kind: str) -> float | None:
        """Mean wall seconds of the finished trainings of ``case`` and ``kind``; while none has finished, of those
        of ``case``, else of all (None: no training has finished)."""
        finished = [t for t in self.trainings if t.finished]
        for same in (lambda t: t.case == case and t.kind == kind, lambda t: t.case == case, lambda t: True):
            if walls := [t.wall_s for t in finished if same(t)]:
                return sum(walls) / len(walls)
        return None

    @property
    def training_left_s(self) -> float | None:
        """Wall seconds of training the run has left: per unfinished training, the pace of its case and kind
        less its time so far (at least what its current phase has left), plus the pace of each baseline not
        yet picked, over ``parallel`` side by side (fewer when fewer are left). 0 when every training has
        finished; None before any has."""
        left = [(t.case, t.kind, t.wall_s, t.phase_left_s or 0.0) for t in self.trainings if not t.finished]
        left += [(case, "baseline", 0.0, 0.0) for case, n in self.unpicked.items() for _ in range(n)]
        total = 0.0
        for case, kind, so_far, phase_left in left:
            if (pace := self.pace_s(case, kind)) is None:
                return None
            total += max(pace - so_far, phase_left)
        return total / max(1, min(self.parallel, len(left))) if left else 0.0


def total_updates(settings: TrainingConfig) -> int:
    """PPO updates of a training with ``settings``: its decision budget in whole updates."""
    return math.ceil(settings.ppo.total_decisions / settings.ppo.decisions_per_update)


def training_progress(folder: Path, settings: TrainingConfig, case: str, training_seed: int,
                      writer_since: float | None = None) -> TrainingProgress:
    """Where the training in ``folder`` stands against ``settings``' budget (a folder not yet made: not
    started); ``writer_since`` (Unix seconds) is when the command writing the run took its lock (None: no
    command writes it). :class:`~codesign_core.io.CorruptFileError` naming the file if its history or its
    rounds' record is unreadable."""
    folder = Path(folder)
    checkpoint = latest_checkpoint(folder)
    updates = int(CHECKPOINT_PATTERN.search(checkpoint.name)[1]) if checkpoint is not None else 0
    talents, wall_s = None, 0.0
    history_path = folder / "training_history.parquet"
    if updates and history_path.is_file():
        history = read_table(history_path, "training_history")
        history = history[history["update"] <= updates]
        if len(history):
            wall_s = float(history["wall_s"].iloc[-1])
            if set(_HISTORY_TALENTS) <= set(history.columns):
                talents = tuple(float(history[c].iloc[-1]) for c in _HISTORY_TALENTS)
    rounds: list = []
    record_path = folder / SELF_IMPROVEMENT_RECORD
    if updates >= total_updates(settings) and record_path.is_file():
        rounds = read_json_file(record_path, "self-improvement record")
        if not isinstance(rounds, list) or not all(isinstance(r, dict) for r in rounds):
            raise RunFolderError(f"{record_path} is not a self-improvement record (a list of rounds)")
    last = rounds[-1] if rounds else {}
    if isinstance(last.get("talents"), list) and len(last["talents"]) == 3:
        talents = tuple(float(v) for v in last["talents"])
    warm = read_json_file(folder / IMITATION_RECORD, "warm-start record") if (folder / IMITATION_RECORD).is_file() \
        else None
    if warm is not None and not isinstance(warm, dict):
        raise RunFolderError(f"{folder / IMITATION_RECORD} is not a warm-start record (a JSON object)")
    return TrainingProgress(
        case, training_seed, folder.name, updates, total_updates(settings), len(rounds),
        settings.self_improvement.rounds, talents, wall_s, sum(float(r.get("wall_s", 0.0)) for r in rounds),
        float(last["greedy_completion"]) if "greedy_completion" in last else None,
        float(last["best_completion"]) if "best_completion" in last else None,
        started=folder.is_dir(), warm_start=settings.imitation.teacher if settings.imitation.decisions else None,
        warmed=warm is not None, warm_start_s=float(warm.get("wall_s", 0.0)) if warm else 0.0,
        running=_trained_since(folder, writer_since))


def _trained_since(folder: Path, writer_since: float | None) -> bool | None:
    """Whether the training in ``folder`` started or resumed after ``writer_since`` (None: no writer, or no
    start record). A record that cannot be read counts as absent: it says who trains, not what was trained."""
    if writer_since is None:
        return None
    try:
        since = float(json.loads((folder / TRAINING_STARTED).read_text())["since"])
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return None
    return since >= writer_since


def _writer(folder: Path) -> tuple[str | None, float | None]:
    """The command writing ``folder`` now (None: none) and when it took the lock (Unix seconds)."""
    writer = active_writer(folder)
    try:
        return writer, (folder / LOCK).stat().st_mtime if writer is not None else None  # written as it took the lock
    except OSError:
        return writer, None


def _side_by_side(cfg) -> int:
    """How many trainings a command with ``cfg`` runs side by side: its workers, one training each."""
    return cfg.execution.workers or os.cpu_count() or 1


def run_progress(folder: Path) -> RunProgress:
    """Every training run folder ``folder`` plans, with where it stands; :class:`RunFolderError` if the
    folder holds no run configuration."""
    folder = Path(folder)
    cfg = saved_config(folder)
    if cfg is None:
        raise RunFolderError(f"{folder} holds no config.yaml: not a run folder (from `codesign run`)")
    writer, writer_since = _writer(folder)
    trainings, unpicked = [], {}
    for case in cfg.cases:
        settings = cfg.for_case(case).training
        for training_seed in cfg.training_seeds():
            seed_dir = seed_folder(folder / case, training_seed)
            trainings.append(training_progress(seed_dir / "codesign", settings, case, training_seed, writer_since))
            picked = sorted(p for p in seed_dir.glob("baseline-*") if p.is_dir()) if seed_dir.is_dir() else []
            trainings += [training_progress(p, settings, case, training_seed, writer_since) for p in picked]
            unpicked[case] = unpicked.get(case, 0) + max(
                len(baseline_kinds(case, getattr(cfg, case).same_talents_baseline,
                                   getattr(cfg, case).sequential_baseline)) - len(picked), 0)
    inside = tuple(path for path in sorted(folder.glob("ablations*")) + [folder / "nested"]
                   if (path / MARKER).is_file())
    return RunProgress(folder, cfg.preset, trainings, unpicked, (folder / "evaluation.parquet").is_file(),
                       (folder / "report.md").is_file(), writer,
                       parallel=_side_by_side(cfg), inside=inside)


def ablation_progress(folder: Path) -> RunProgress:
    """Every training the ``codesign lab ablate`` folder ``folder`` (``RUN/ablations`` or ``RUN/ablations-srta``)
    plans, per variant and training seed, the default variant's reused ones in the run's own folder; its marker
    names the variants and seeds. "Evaluated": its evaluation of the last seed is written; "reported": its
    comparison (``ablations.parquet``)."""
    from codesign_core.learning.ablation import (
        CODESIGN_LABEL,
        DEFAULT,
        ablation_folder,
        training_plan,
        trains_as_run,
        variant_settings,
    )

    folder = Path(folder)
    cfg, run_cfg = saved_config(folder), saved_config(folder.parent)
    if cfg is None or run_cfg is None:
        raise RunFolderError(f"{folder} and its run folder must both hold a config.yaml (from `codesign lab ablate`)")
    arguments = (read_marker(folder) or {}).get("arguments", {})
    variants, seeds = arguments.get("variants"), arguments.get("seeds")
    if not (isinstance(variants, list) and isinstance(seeds, list) and all(isinstance(v, int) for v in seeds)):
        raise RunFolderError(f"{folder / MARKER} names no variants and seeds of `codesign lab ablate`")
    case = "srta" if folder.name == ablation_folder(folder.parent, "srta").name else "mrta"
    same_budget = trains_as_run(cfg.training, run_cfg, case)
    plan = training_plan(folder.parent, variants, seeds, run_cfg.training_seeds(), same_budget, case)
    writer, writer_since = _writer(folder)
    settings = cfg.training.model_dump(mode="json")
    trainings = []
    for item in plan:
        variant = TrainingConfig.model_validate(variant_settings(settings, item.variant))
        trainings.append(replace(training_progress(item.folder, variant, case, item.seed, writer_since),
                                 policy=CODESIGN_LABEL if item.variant == DEFAULT else item.variant))
    last_seed = folder / "evaluation" / f"seed-{seeds[-1]}" / "evaluation.parquet" if seeds else None
    return RunProgress(folder, cfg.preset, trainings, {}, last_seed is not None and last_seed.is_file(),
                       (folder / "ablations.parquet").is_file(), writer,
                       parallel=_side_by_side(cfg), command="ablate")


def nested_progress(folder: Path) -> RunProgress:
    """The candidate trainings of the ``codesign lab nested`` folder ``folder`` (``RUN/nested``): its marker's
    ``candidates``, fixed-talent trainings with its config's settings and seed. "Evaluated": its evaluation is
    written; "reported": its comparison (``nested.parquet``)."""
    folder = Path(folder)
    cfg = saved_config(folder)
    if cfg is None:
        raise RunFolderError(f"{folder} holds no config.yaml: not a `codesign lab nested` folder")
    candidates = (read_marker(folder) or {}).get("arguments", {}).get("candidates")
    if not isinstance(candidates, int) or candidates < 1:
        raise RunFolderError(f"{folder / MARKER} names no candidates of `codesign lab nested`")
    writer, writer_since = _writer(folder)
    trainings = [training_progress(folder / f"candidate-{i}", cfg.training, "mrta", cfg.seed, writer_since)
                 for i in range(candidates)]
    return RunProgress(folder, cfg.preset, trainings, {}, (folder / "evaluation" / "evaluation.parquet").is_file(),
                       (folder / "nested.parquet").is_file(), writer,
                       parallel=_side_by_side(cfg), command="nested")


@dataclass(frozen=True)
class TrainingFolderProgress:
    """A training folder (from ``codesign train``): its one training, its preset, its pinned talents (R km,
    v km/h, C; None: a co-design) and the command writing it now (None: none)."""

    folder: Path
    preset: str | None
    training: TrainingProgress
    pinned: tuple[float, float, float] | None = None
    writer: str | None = None


def training_folder_progress(folder: Path) -> TrainingFolderProgress:
    """Where the training in the ``codesign train`` folder ``folder`` stands (its saved config's training
    settings and seed); :class:`RunFolderError` if the folder holds no configuration."""
    folder = Path(folder)
    cfg = saved_config(folder)
    if cfg is None:
        raise RunFolderError(f"{folder} holds no config.yaml: not a training folder (from `codesign train`)")
    marker = read_marker(folder) or {}
    talents = marker.get("arguments", {}).get("talents")
    pinned = tuple(float(v) for v in talents) if isinstance(talents, list) and len(talents) == 3 else None
    writer, writer_since = _writer(folder)
    case = "srta" if cfg.training.n_uavs == 1 else "mrta"
    return TrainingFolderProgress(folder, cfg.preset, training_progress(folder, cfg.training, case, cfg.seed,
                                                                        writer_since), pinned, writer)


def folder_progress(folder: Path) -> RunProgress | TrainingFolderProgress:
    """The progress of the folder of ``codesign run``, ``train``, ``ablate`` or ``nested`` (its marker names the
    command; a folder without one is a run's); :class:`RunFolderError` for a folder of another command."""
    marker = read_marker(folder)
    command = marker["command"] if marker is not None else "run"  # a folder from before markers: a run's
    readers = {"run": run_progress, "train": training_folder_progress, "ablate": ablation_progress,
               "nested": nested_progress}
    if command not in readers:
        raise RunFolderError(f"{folder} holds the outputs of `codesign {command}`: `codesign progress` reads the "
                             "folder of `codesign run`, `train`, `ablate` or `nested`")
    return readers[command](folder)


def _left(training: TrainingProgress) -> str:
    left = training.phase_left_s
    if left is None:
        return ""
    return f", about {format_duration(left)} " + ("more of PPO" if training.state == "in PPO" else "left")


def training_state(t: TrainingProgress) -> str:
    """One training's state for ``codesign progress``: its phase, PPO updates and rounds against the budget, the
    team it flies, its wall time, its current phase's time left and its last round's completion."""
    if t.state in ("not started", "in its warm start"):
        if t.waiting:
            return f"waiting for a free worker (its warm start, cloning {t.warm_start}, starts again)"
        return t.state + (f" (cloning its teacher, {t.warm_start}; an interrupted warm start starts again)"
                          if t.state == "in its warm start" else "")
    team = (f"{t.talents[0]:.2f} km, {t.talents[1]:.1f} km/h, {t.talents[2]:.0f}" if t.talents else "-")
    rounds = f", rounds {t.rounds}/{t.total_rounds}" if t.total_rounds else ""
    last = (f", last round greedy {t.greedy:.3f} / best {t.best:.3f}" if t.greedy is not None and not t.finished
            else "")
    state = f"waiting for a free worker ({t.state} when it stopped)" if t.waiting else t.state
    return (f"{state}, PPO {t.updates}/{t.total_updates}{rounds}; team {team}; "
            f"{format_duration(t.wall_s)}{_left(t)}{last}")


def training_folder_lines(progress: TrainingFolderProgress) -> list[str]:
    """``codesign progress``'s text for a training folder: the training, then whether a command trains it now."""
    t = progress.training
    what = ("co-design" if progress.pinned is None else
            "fixed talents {:.2f} km, {:.1f} km/h, {:.0f}".format(*progress.pinned))
    crew = "a single robot" if t.case == "srta" else "a team"
    lines = [f"{progress.folder} (codesign train, {progress.preset} preset, seed {t.training_seed}, {what}, {crew})",
             f"  {training_state(t)}"]
    if progress.writer is not None:
        lines.append(f"  running: {progress.writer}")
    elif not t.finished:
        lines.append("  not running: no command trains it now; give its `codesign train` command again to resume "
                     "it (finished updates and rounds are kept)")
    return lines


def _stage_lines(progress: RunProgress) -> list[str]:
    """A run's stages against the estimate its command printed at the start (``run_stages.json``), where the
    folder has that record."""
    from codesign_core.io import CorruptFileError, read_json_file
    from codesign_core.run_estimate import STAGES_FILE, stage_lines

    path = progress.folder / STAGES_FILE
    if progress.command != "run" or not path.is_file():
        return []
    try:
        record = read_json_file(path, "stage record")
        return ["  stages (this invocation, against the estimate at its start):", *stage_lines(record)]
    except (CorruptFileError, TypeError, ValueError, AttributeError):
        return [f"  stages: {path.name} is unreadable"]


#: how a folder's command is typed: ``codesign run``, ``codesign lab ablate``, ``codesign lab nested``
COMMAND_LINE = {"run": "run", "ablate": "lab ablate", "nested": "lab nested"}


def progress_lines(progress: RunProgress) -> list[str]:
    """``codesign progress``'s text: a line per training, then the run's totals."""
    what = "" if progress.command == "run" else f"codesign {COMMAND_LINE[progress.command]}, "
    lines = [(f"{progress.folder} ({what}{progress.preset} preset): {progress.finished} of {progress.planned} "
              "trainings finished")]
    lines += [f"  {t.case} seed {t.training_seed} {t.policy}: {training_state(t)}" for t in progress.trainings]
    if progress.unpicked_baselines:
        lines.append(f"  {progress.unpicked_baselines} baseline training(s) not yet picked: a baseline is picked "
                     "from the front once its seed's co-design has finished")
    if progress.finished < progress.planned:
        left = progress.training_left_s
        lines.append(f"  training left: about {format_duration(left)}, at the pace of the finished trainings, "
                     f"{progress.parallel} side by side" if left is not None else
                     "  training left: estimated once a training has finished")
    lines += _stage_lines(progress)
    evaluation, last, last_file = {"run": ("evaluation.parquet", "report", "report.md"),
                                   "ablate": ("evaluation/", "comparison", "ablations.parquet"),
                                   "nested": ("evaluation/", "comparison", "nested.parquet")}[progress.command]
    lines.append("  evaluation: " + (f"written ({evaluation})" if progress.evaluated else "not yet written")
                 + f"; {last}: " + (f"written ({last_file})" if progress.reported else "not yet written"))
    if progress.writer is not None:
        lines.append(f"  running: {progress.writer}")
    elif not progress.reported:
        again = f"codesign {COMMAND_LINE[progress.command]}"
        lines.append(f"  not running: no command writes this folder now; give its `{again}` command again to resume "
                     "it (finished work is kept)")
    lines += [f"  {path.name}: its own trainings, `codesign progress {path}`" for path in progress.inside]
    return lines
