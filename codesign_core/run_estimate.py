"""How long a run will take, said before it starts: its budgets times unit costs, scaled to this machine.

The unit costs (:data:`REFERENCE_UNITS`) are core-seconds per unit of work, measured from the per-phase records
of trainings and the evaluation's timing tables on the reference machine (2 CPU cores, no GPU: the machine
kind this project's CI runs on; docs/reproduction.md names the run they come from). :func:`calibration_factor`
times a small fixed workload here (nearest-feasible on 1,000 instances of 50 tasks, a quarter of a second) against the
reference's time for it, so a faster or slower machine scales the estimate. :func:`estimate_run` adds up the
stages of a :class:`~codesign_core.config.RunConfig` (the trainings side by side on the run's workers, each
case's co-design before the baselines that wait for it) and returns minutes per stage.

An estimate, not a promise: OR-Tools' searches depend on the talents it flies, and a machine that also runs
other work runs slower (two trainings beside a test suite took 2.75x as long).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

from codesign_core.run_folder import STAGES_FILE  # the run folder's record of its stages

#: core-seconds per unit on the reference machine (see the module docstring)
REFERENCE_UNITS: dict[str, float] = {
    "teacher_decision_solution": 1.9e-4,  # warm start: OR-Tools per teacher decision and solution, co-design
    "teacher_decision_solution_fixed": 4.3e-5,  # the same for a fixed team (one team, the planner's easier case)
    "clone_decision_epoch": 1.3e-4,  # warm start: cloning, per decision and epoch
    "ppo_decision": 7.9e-4,  # PPO: per decision collected (16 envs x 128 steps: environment and inference)
    "ppo_decision_epoch": 4.0e-5,  # PPO: per decision and epoch of its update (minibatches of 512)
    "rollout_episode": 2.1e-3,  # rounds: per sampled rollout episode
    "round_instance": 4.4e-2,  # rounds: per round instance, its kept rollout's replay and cloning
    "search_episode": 5.5e-3,  # talent search: per greedy episode of a candidate team
    "landscape_episode": 9.0e-4,  # nearest-feasible, per episode of the landscape and the sequential pick
    "evaluation_case_seed": 300.0,  # the evaluation of one case and training seed at 100 instances per scale
    "generalization_seed": 420.0,  # one seed's generalization scales (OR-Tools capped at 30 s on 5 instances)
    "calibration": 0.176,  # this module's calibration workload (best of 3), seconds
}


@dataclass(frozen=True)
class RunEstimate:
    """Minutes per stage (``stages``) and in all (``total_min``), with the factor this machine was scaled by."""

    stages: dict[str, float]
    trainings: int
    workers: int
    factor: float

    @property
    def total_min(self) -> float:
        return float(sum(self.stages.values()))

    def line(self) -> str:
        parts = ", ".join(f"{stage} {minutes:.0f} min" for stage, minutes in self.stages.items())
        return (f"estimated time: about {self.total_min:.0f} min ({parts}; {self.trainings} trainings, "
                f"{self.workers} at a time; this machine at {self.factor:.2f}x the reference's time)")


def calibration_factor(repeats: int = 3) -> float:
    """This machine's time for the calibration workload over the reference's (1.0 = as fast; the best of
    ``repeats``), clipped to [0.25, 4]."""
    import numpy as np

    from codesign_core.env.instance import episode_seeds
    from codesign_core.evaluation.harness import evaluate_chunk
    from codesign_core.vocabulary import Scale

    seeds = episode_seeds(0, 50, 1000, "dev")
    evaluate_chunk("nearest", Scale(50, 5), np.array([9.4, 33.0, 3.0]), seeds[:4])  # compile and warm up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        evaluate_chunk("nearest", Scale(50, 5), np.array([9.4, 33.0, 3.0]), seeds)
        best = min(best, time.perf_counter() - start)
    return float(min(4.0, max(0.25, best / REFERENCE_UNITS["calibration"])))


def training_core_s(settings, codesign: bool, units: dict[str, float] = REFERENCE_UNITS) -> float:
    """Core-seconds of one training of ``settings`` (a :class:`~codesign_core.config.TrainingConfig`) at the
    reference, scaled by its task count over 50."""
    scale = settings.n_tasks / 50.0
    imitation, ppo, rounds = settings.imitation, settings.ppo, settings.self_improvement
    teacher = imitation.ortools_solutions if imitation.teacher == "ortools" else 1
    per_solution = units["teacher_decision_solution" if codesign else "teacher_decision_solution_fixed"]
    warm = imitation.decisions * (teacher * per_solution + imitation.epochs * units["clone_decision_epoch"])
    learning = ppo.total_decisions * (units["ppo_decision"] + ppo.n_epochs * units["ppo_decision_epoch"])
    rollouts = rounds.rounds * rounds.instances * rounds.rollouts
    candidates = (rounds.talent_candidates + rounds.front_candidates
                  if codesign and rounds.talent_candidates else 0)
    searched = rounds.talent_search_instances or rounds.instances
    search = rounds.rounds * searched * candidates * units["search_episode"]
    kept = rounds.rounds * rounds.instances * units["round_instance"]
    return scale * (warm + learning + rollouts * units["rollout_episode"] + kept + search)


def estimate_run(cfg, factor: float = 1.0, workers: int | None = None,
                 units: dict[str, float] = REFERENCE_UNITS) -> RunEstimate:
    """The estimate of ``cfg`` (a :class:`~codesign_core.config.RunConfig`) on ``workers`` cores (default: the
    run's ``execution.workers``, else this machine's CPU count), ``factor`` times the reference's time."""
    from codesign_core.talents.baselines import baseline_kinds

    workers = workers or cfg.execution.workers or os.cpu_count() or 1
    seeds = cfg.training.seeds
    ev = cfg.evaluation
    landscape = train = chain = evaluation = 0.0
    trainings = 0
    for case in cfg.cases:
        case_cfg = getattr(cfg, case)
        settings = cfg.for_case(case).training
        baselines = len(baseline_kinds(case, case_cfg.same_talents_baseline, case_cfg.sequential_baseline))
        codesign, baseline = training_core_s(settings, True, units), training_core_s(settings, False, units)
        train += seeds * (codesign + baselines * baseline)
        chain = max(chain, codesign + baseline)  # a baseline picked around a co-design waits for it
        trainings += seeds * (1 + baselines)
        points = ev.landscape_points ** 2 + (400 if case_cfg.sequential_baseline else 0)  # grid, and the front
        landscape += points * len(ev.scales) * ev.episodes * units["landscape_episode"]
        share = (ev.episodes / 100.0 + (ev.ortools_episodes or 0) / 20.0) / 2  # of the reference's evaluation
        evaluation += seeds * units["evaluation_case_seed"] * share
    if ev.generalization_scales and "mrta" in cfg.cases:
        evaluation += seeds * units["generalization_seed"] * ev.generalization_ortools_episodes / 5.0
    stages = {"fronts and landscape": factor * (60.0 + landscape) / 60.0,
              "trainings": factor * max(train / workers, chain) / 60.0,
              "evaluation": factor * evaluation / workers / 60.0,
              "PSO and report": factor * 90.0 / 60.0}
    return RunEstimate(stages, trainings, workers, factor)



__all__ = ["STAGES_FILE", "RunEstimate", "calibration_factor", "estimate_run", "record_stage", "stage_lines",
           "stage_record"]
#: the flow's stages (``costs.parquet``'s ``stage``) in the estimate's groups
STAGE_GROUPS: dict[str, str] = {"talent-pareto": "fronts and landscape", "talent-landscape": "fronts and landscape",
                                "sequential-design": "fronts and landscape", "train": "trainings",
                                "evaluate": "evaluation", "finalize-morphology": "PSO and report",
                                "report": "PSO and report"}


def stage_record(estimate: RunEstimate, since_unix_s: float) -> dict:
    """The content of :data:`STAGES_FILE` when a run starts: the estimate per stage group, none measured."""
    return {"started_unix_s": since_unix_s, "estimate_min": dict(estimate.stages), "factor": estimate.factor,
            "trainings": estimate.trainings, "workers": estimate.workers, "spent_s": {}, "running": None}


def record_stage(record: dict, stage: str, wall_s: float | None = None, running: str | None = None) -> dict:
    """``record`` with ``wall_s`` added to ``stage``'s group (a finished stage) and ``running`` the group now
    under way (None: none)."""
    spent = dict(record.get("spent_s", {}))
    if wall_s is not None:
        group = STAGE_GROUPS.get(stage, stage)
        spent[group] = float(spent.get(group, 0.0)) + float(wall_s)
    return {**record, "spent_s": spent, "running": running,
            "running_since_unix_s": time.time() if running else None}


def stage_lines(record: dict, now_unix_s: float | None = None) -> list[str]:
    """Per stage group: the time spent (finished, or under way) against the estimate made at the start."""
    from codesign_core.vocabulary import format_duration

    now = time.time() if now_unix_s is None else now_unix_s
    estimate, spent = record.get("estimate_min", {}), record.get("spent_s", {})
    lines = []
    for group, minutes in estimate.items():
        planned = f"estimated {format_duration(60.0 * float(minutes))}"
        if group == record.get("running"):
            so_far = float(spent.get(group, 0.0)) + now - float(record.get("running_since_unix_s") or now)
            left = max(0.0, 60.0 * float(minutes) - so_far)
            lines.append(f"  {group}: running for {format_duration(so_far)}, {planned} (about "
                         f"{format_duration(left)} left)")
        elif group in spent:
            lines.append(f"  {group}: {format_duration(float(spent[group]))} ({planned})")
        else:
            lines.append(f"  {group}: not started ({planned})")
    return lines
