"""Flow ``reproduce``: the paper's pipeline (Fig. 1) for the multi-robot and the single-robot case.

Per case: talent Pareto + boundary -> co-design training -> baselines picked from the front (paper 4.C)
-> baseline trainings in parallel -> evaluation of every trained policy, the heuristics and OR-Tools on
the same instances -> PSO morphology finalization of every trained design. The SRTA case trains one UAV
and is evaluated with one UAV at the MRTA scales' task counts. Then the run's tables:
``evaluation.parquet`` (with a ``case`` column), ``teams.parquet`` (nearest-feasible flying each
baseline's talents, so the report can tell talents from policy), ``morphology.parquet``, ``costs.parquet``
(wall seconds per stage), and the report (figures, report.md, report.html, Prefect artifacts).
"""

from __future__ import annotations

import heapq
import itertools
import json
import os
import time
from pathlib import Path

import pandas as pd
from prefect import flow
from prefect.futures import as_completed

from codesign_core.config import RunConfig, resolve_config
from codesign_core.evaluation.landscape import LANDSCAPE_COLUMNS
from codesign_core.evaluation.policies import policy_label
from codesign_core.io import atomic_write_text, read_table
from codesign_core.learning.checkpoint import ppo_checkpoint
from codesign_core.output_folder import prepared_folder
from codesign_core.reporting.budget import run_phase_rows
from codesign_core.reporting.teams import TEAM_HEURISTIC
from codesign_core.run_estimate import STAGE_GROUPS, calibration_factor, estimate_run, record_stage, stage_record
from codesign_core.run_folder import STAGES_FILE, TASK_RESULTS, seed_folder
from codesign_core.talents.baselines import SEQUENTIAL, same_team
from codesign_core.talents.boundary import TalentBoundary
from flows.evaluate import EvaluationJob, evaluate_jobs
from flows.pareto import talent_pareto
from orchestration.executors import evaluation_jobs_executor, task_results_in, with_executor
from tasks.evaluate import sequential_design_task, talent_landscape_task
from tasks.report import render_case_episode, report
from tasks.reproduce import finalize, learned_talents, pick_baselines, write_run_tables
from tasks.train import copy_training, train_policy

HEURISTICS_AND_PLANNER = ["nearest", "edf", "feas-rnd", "ortools"]


#: the order in which ready trainings start: the co-designs (the longest, and the ones the picked baselines
#: wait for), then the sequential-design baselines (their talents are known before any training), then the
#: baselines a finished co-design picked
CODESIGN_FIRST, SEQUENTIAL_NEXT, PICKED_LAST = 0, 1, 2


@flow(name="train-policies", log_prints=True)
def train_policies(cases: dict[str, dict], slots: int | None = None) -> list[dict]:
    """Every training of the reproduction, as soon as it can start and in :data:`CODESIGN_FIRST` order: each
    case's co-design for every training seed, the sequential-design baseline of every seed where the run has
    one, and the moment a co-design finishes, the baselines of that case and seed (picked from the case's
    front around the talents that seed learned), trained with the same seed.

    At most ``slots`` trainings are submitted at a time (None: all that are ready), so the order holds: a task
    runner (Ray's, notably) need not start queued tasks in the order they were submitted, and a co-design that
    starts last leaves its baselines, and an idle core, to the end of the run.

    Args:
        cases: case -> {"settings": training settings, "folder": the case folder (with pareto.parquet
            and boundary.json), "seeds": the training seeds, and optionally "same_talents": also train the
            baseline at the co-design's own talents, "sequential": the talents of the sequential-design
            baseline (None: none)}.
        slots: trainings in flight at once (the workers of the runner; None: no limit).

    Returns:
        one record per case and seed: {"case", "training_seed", "talents": learned talents,
        "baselines": baseline name -> pinned talents}.
    """
    ready: list[tuple[int, int, tuple]] = []  # (order, when it became ready, training): a heap
    in_flight, teams, results, arrivals = {}, {}, {}, itertools.count()

    def enqueue(order: int, training: tuple) -> None:
        heapq.heappush(ready, (order, next(arrivals), training))

    for case, spec in cases.items():
        for seed in spec["seeds"]:
            enqueue(CODESIGN_FIRST, ("codesign", case, seed))
    for case, spec in cases.items():
        for seed in spec["seeds"] if spec.get("sequential") is not None else ():
            if _plans_baseline(spec, case, seed, SEQUENTIAL, spec["sequential"], teams):
                enqueue(SEQUENTIAL_NEXT, ("baseline", case, seed, SEQUENTIAL, list(spec["sequential"])))
    while ready or in_flight:
        while ready and (slots is None or len(in_flight) < slots):
            training = heapq.heappop(ready)[2]
            in_flight[_submit(cases, training)] = training
        finished = next(as_completed(list(in_flight)))
        finished.result()
        kind, case, seed, *_ = in_flight.pop(finished)
        if kind != "codesign":
            continue
        spec, folder = cases[case], seed_folder(cases[case]["folder"], seed)
        talents = learned_talents(f"{folder}/codesign")
        baselines = pick_baselines(f"{spec['folder']}/pareto.parquet", talents, case, spec.get("same_talents", False))
        for name, pinned in baselines.items():
            if _plans_baseline(spec, case, seed, name, pinned, teams):
                enqueue(PICKED_LAST, ("baseline", case, seed, name, list(pinned)))
        if spec.get("sequential") is not None:
            baselines[SEQUENTIAL] = list(spec["sequential"])
        results[case, seed] = {"case": case, "training_seed": seed, "talents": talents, "baselines": baselines}
    for (case, seed), trained in teams.items():  # a team another baseline of its seed flies: the same training
        for team, source, copies in trained:
            for name, target in copies:
                copy_training(source, target)
                results[case, seed]["baselines"][name] = team  # it flies the team of the training it is
    return [results[case, seed] for case, spec in cases.items() for seed in spec["seeds"]]


def _baseline_folder(spec: dict, seed: int, name: str) -> str:
    return f"{seed_folder(spec['folder'], seed)}/baseline-{name}"


def _plans_baseline(spec: dict, case: str, seed: int, name: str, pinned: list[float], teams: dict) -> bool:
    """Whether the fixed-talent baseline ``name`` flying ``pinned`` is a training of its own. A baseline of a
    team that an earlier baseline of the same case and seed already flies (:func:`same_team`) is that training:
    it is not trained again but copied from it once it has finished, and flies its team (``teams``: (case, seed)
    -> [(team, trained folder, [(name, copy folder), ...]), ...])."""
    folder = _baseline_folder(spec, seed, name)
    for team, _, copies in teams.setdefault((case, seed), []):
        if same_team(pinned, team):
            copies.append((name, folder))
            return False
    teams[case, seed].append((list(pinned), folder, []))
    return True


def _submit(cases: dict[str, dict], training: tuple):
    """Submit one training: ("codesign", case, seed) or ("baseline", case, seed, name, pinned talents)."""
    kind, case, seed, *baseline = training
    spec = cases[case]
    if kind == "codesign":
        folder = seed_folder(spec["folder"], seed)
        return train_policy.with_options(task_run_name=f"train-{case}-seed{seed}-codesign").submit(
            spec["settings"], f"{folder}/codesign", f"{spec['folder']}/boundary.json", None, seed)
    name, pinned = baseline
    return train_policy.with_options(task_run_name=f"train-{case}-seed{seed}-baseline-{name}").submit(
        spec["settings"], _baseline_folder(spec, seed, name), None, pinned, seed)


def evaluation_jobs(case_cfgs: dict[str, RunConfig], out: Path,
                    trained: list[dict]) -> list[tuple[str, dict, EvaluationJob]]:
    """Every evaluation of the reproduction, as (table, training record, job): per case and training seed,
    that seed's trained policies (and the co-design's PPO checkpoint before its rounds, as ``codesign-ppo``,
    where it had rounds) with the heuristics, OR-Tools and the best-of-K planners flying its learned
    talents, into ``seed-<s>/evaluation/`` (table ``evaluation``); nearest-feasible flying each baseline's
    talents and the PPO checkpoint's, into ``seed-<s>/teams/<label>/`` (table ``teams``; the record gains
    ``talents_of``, the policy whose team it flies); and, at ``evaluation.generalization_scales``, each
    seed's MRTA co-design, nearest-feasible and OR-Tools (first instances only), into
    ``seed-<s>/generalization/`` (table ``generalization``)."""
    jobs = []
    for record in trained:
        case, folder = record["case"], seed_folder(out / record["case"], record["training_seed"])
        ppo = ppo_checkpoint(folder / "codesign")
        learned = [str(folder / "codesign"), *([str(ppo)] if ppo else []),
                   *(str(folder / f"baseline-{name}") for name in record["baselines"])]
        planners = best_of_rollouts(folder / "codesign", case_cfgs[case].evaluation)
        job = EvaluationJob(cfg=case_cfgs[case], policies=[*learned, *HEURISTICS_AND_PLANNER, *planners],
                            talents=record["talents"], out_dir=str(folder / "evaluation"))
        jobs.append(("evaluation", record, job))
        teams = {f"baseline-{name}": list(pinned) for name, pinned in record["baselines"].items()}
        if ppo:
            teams[policy_label(str(ppo))] = learned_talents(str(ppo))
        for label, team in teams.items():
            job = EvaluationJob(cfg=case_cfgs[case], policies=[TEAM_HEURISTIC], talents=team,
                                out_dir=str(folder / "teams" / label))
            jobs.append(("teams", {**record, "talents_of": label}, job))
    ev = case_cfgs["mrta"].evaluation if "mrta" in case_cfgs else None
    if ev is not None and ev.generalization_scales:
        cfg = case_cfgs["mrta"].model_copy(update={"evaluation": ev.generalization()})
        for record in (r for r in trained if r["case"] == "mrta"):
            folder = seed_folder(out / "mrta", record["training_seed"])
            solver = ["ortools"] if ev.generalization_ortools_episodes else []
            job = EvaluationJob(cfg=cfg, policies=[str(folder / "codesign"), "nearest", *solver],
                                talents=record["talents"], out_dir=str(folder / "generalization"))
            jobs.append(("generalization", record, job))
    return jobs


def best_of_rollouts(codesign: Path, evaluation) -> list[str]:
    """The co-design and Feas-RND as best-of-K planners (``evaluation.best_of_rollouts`` K; none when 0), and
    the co-design's greedy plan over S images of each instance (``evaluation.augmented_symmetries`` S)."""
    k, s = evaluation.best_of_rollouts, evaluation.augmented_symmetries
    return [*([f"{codesign}@best-of-{k}", f"feas-rnd@best-of-{k}"] if k else []),
            *([f"{codesign}@aug-{s}"] if s else [])]


@flow(name="reproduce", log_prints=True)
def reproduce(cfg: RunConfig, out_dir: str, calibration: float | None = None) -> dict[str, str]:
    """Every stage for each of the run's cases (``cfg.cases``: both by default) into ``out_dir``; returns the
    paths of the run's tables.

    Every learned policy (co-design and baselines) is trained once per training seed
    (``training.seeds``), in ``<case>/seed-<s>/``; all trainings run side by side on the runner that
    ``training.execution.executor`` names (one training per worker, see :func:`train_policies`). Each seed's
    policies are then evaluated with the heuristics and OR-Tools flying that seed's learned talents, on
    the same instances for every seed and policy (rows carry ``training_seed``). ``calibration``: this
    machine's factor for the run's estimate (:func:`~codesign_core.run_estimate.calibration_factor`; measured
    here when None).
    """
    out = Path(out_dir).absolute()  # the trainings and chunks may run on Ray workers in other working directories
    costs, designs = [], []
    tables: dict[str, list[pd.DataFrame]] = {"evaluation": [], "teams": [], "generalization": []}
    case_cfgs = {case: cfg.for_case(case) for case in cfg.cases}
    side_by_side = "+".join(cfg.cases)  # the case of a cost row whose stage ran the cases side by side
    training = with_executor(train_policies, cfg.execution, cfg.training.execution.executor)
    seeds = cfg.training_seeds()

    estimate = estimate_run(cfg, calibration_factor() if calibration is None else calibration)
    print(estimate.line())
    stages = stage_record(estimate, time.time())

    def running(group: str | None, stage: str | None = None, wall_s: float | None = None) -> None:
        # the run's stages as `codesign progress` reads them: the estimate, what each took, what runs now
        nonlocal stages
        stages = record_stage(stages, stage or "", wall_s, group)
        atomic_write_text(out / STAGES_FILE, json.dumps(stages, indent=2) + "\n")

    def timed(case: str, stage: str, start: float, then: str = "") -> None:
        # wall-clock ends too, so a memory sampler's timeline (benchmarks/reproduction_profile.py) can be cut by stage
        wall_s = time.perf_counter() - start
        finished = time.time()
        costs.append({"case": case, "stage": stage, "wall_s": wall_s,
                      "started_unix_s": finished - wall_s, "finished_unix_s": finished})
        running(then or STAGE_GROUPS[stage], stage, wall_s)  # by default its group goes on

    running("fronts and landscape")

    pareto_flow = with_executor(talent_pareto, cfg.execution)
    for case in cfg.cases:
        start = time.perf_counter()
        pareto_flow(cfg, case, str(out / case))
        timed(case, "talent-pareto", start)

    # before any training: the greedy rule over the boundary (the report's landscape) and, where the run has
    # the control, the talents a sequential designer would fix with it, both on dev instances
    landscapes, sequential = {}, {}
    for case in cfg.cases if cfg.evaluation.landscape_points else ():
        start, ev = time.perf_counter(), case_cfgs[case].evaluation
        boundary = TalentBoundary.load(out / case / "boundary.json").to_dict()
        landscapes[case] = talent_landscape_task(boundary, list(ev.scales), ev.episodes, cfg.seed,
                                                 ev.landscape_points, ev.allow_late_arrivals, "dev")
        timed(case, "talent-landscape", start)
    for case in (case for case in cfg.cases if getattr(cfg, case).sequential_baseline):
        start, ev = time.perf_counter(), case_cfgs[case].evaluation
        grid = landscapes.get(case, pd.DataFrame(columns=list(LANDSCAPE_COLUMNS)))
        sequential[case] = sequential_design_task(grid, read_table(out / case / "pareto.parquet", "pareto"),
                                                  list(ev.scales), ev.episodes, cfg.seed, ev.allow_late_arrivals)
        print(f"{case} sequential design: {[round(x, 2) for x in sequential[case]['talents']]} "
              f"({sequential[case]['source']}, nearest-feasible {sequential[case]['completion']:.3f} on dev, "
              f"best of {sequential[case]['candidates']} teams)")
        timed(case, "sequential-design", start)
    running("trainings")

    start = time.perf_counter()
    # as many trainings in flight as the runner has workers (a Ray cluster of its own size: no limit)
    cluster = cfg.execution.ray_address or os.environ.get("RAY_ADDRESS")
    slots = cfg.execution.workers or (None if cluster else os.cpu_count())
    trained = training({case: {"settings": case_cfgs[case].training.model_dump(mode="json"), "folder": str(out / case),
                               "seeds": seeds, "same_talents": getattr(cfg, case).same_talents_baseline,
                               "sequential": sequential[case]["talents"] if case in sequential else None}
                        for case in cfg.cases}, slots)
    timed(side_by_side, "train", start, then="evaluation")

    # every seed of every case (and the generalization scales) as one pool of chunks
    start = time.perf_counter()
    jobs = evaluation_jobs(case_cfgs, out, trained)
    evaluate = with_executor(evaluate_jobs, cfg.execution, evaluation_jobs_executor([job for *_, job in jobs]))
    for (table_name, record, _), paths in zip(jobs, evaluate([job for *_, job in jobs])):
        table = read_table(Path(paths["evaluation"]), "evaluation")
        table.insert(0, "case", record["case"])
        table.insert(1, "training_seed", record["training_seed"])
        if table_name == "teams":
            table.insert(2, "talents_of", record["talents_of"])
        tables[table_name].append(table)
    timed(side_by_side, "evaluate", start, then="PSO and report")

    for case in cfg.cases:
        start = time.perf_counter()
        bounds = cfg.case_bounds(case)
        bounds_arg = {"lower": list(bounds.lower), "upper": list(bounds.upper)}
        for record in (r for r in trained if r["case"] == case):
            targets = {"codesign": record["talents"],
                       **{f"baseline-{n}": t for n, t in record["baselines"].items()}}
            for policy, target in targets.items():
                row = finalize(list(target), bounds_arg, cfg.uav, seed=cfg.seed)
                designs.append({"case": case, "training_seed": record["training_seed"], "policy": policy, **row})
        timed(case, "finalize-morphology", start)

    if cfg.evaluation.animation_frames:  # one animation per case for the report (docs/render.md)
        for case in cfg.cases:
            training = case_cfgs[case].training
            render_case_episode(str(seed_folder(out / case, seeds[0]) / "codesign"),
                                f"{training.n_tasks}x{training.n_uavs}", cfg.seed,
                                cfg.evaluation.animation_frames, str(out / "figures" / f"episode_{case}.gif"))
    optional = {name: pd.concat(tables[name], ignore_index=True) if tables[name] else None
                for name in ("teams", "generalization")}
    trainings = [(r["case"], r["training_seed"], name) for r in trained
                 for name in ["codesign", *(f"baseline-{b}" for b in r["baselines"])]]
    costs_table = pd.concat([pd.DataFrame(costs), run_phase_rows(out, trainings)], ignore_index=True)
    write_run_tables(str(out), pd.concat(tables["evaluation"], ignore_index=True), pd.DataFrame(designs),
                     costs_table, **optional, landscapes=landscapes)
    start = time.perf_counter()
    paths = report(str(out))
    running(None, "report", time.perf_counter() - start)
    return {**{name: str(out / f"{name}.parquet") for name in ("evaluation", "morphology", "costs")}, **paths}


@flow(name="reproduce-preset", log_prints=True)
def reproduce_preset(preset: str = "quick", out_dir: str = "runs/quick", config_file: str | None = None,
                     seed: int | None = None, force: bool = False, split: str = "test") -> dict[str, str]:
    """The reproduction by preset name, for deployments (``codesign serve``, ``deployments/prefect.yaml``).

    Same contract as ``codesign run``: the folder's configuration must match (or ``force``), a rerun
    resumes, task results persist inside ``out_dir``; ``split`` as ``codesign run --split`` (test by default).
    """
    cfg = resolve_config(preset, Path(config_file) if config_file else None, {"seed": seed, "split": split})
    out = Path(out_dir)
    with prepared_folder(out, "run", cfg, force=force), task_results_in(out / TASK_RESULTS):
        return reproduce(cfg, str(out))
