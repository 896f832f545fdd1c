"""Flow ``reproduce``: the paper's pipeline (Fig. 1) for the multi-robot and the single-robot case.

Per case: talent Pareto + boundary -> co-design training -> baselines picked from the front (paper 4.C)
-> baseline trainings in parallel -> evaluation of every trained policy, the heuristics and OR-Tools on
the same instances -> PSO morphology finalization of every trained design. The SRTA case trains one UAV
and is evaluated with one UAV at the MRTA scales' task counts. Then the run's tables:
``evaluation.parquet`` (with a ``case`` column), ``morphology.parquet``, ``costs.parquet`` (wall seconds
per stage), and the report (figures, report.md, report.html, Prefect artifacts).
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd
from prefect import flow
from prefect.futures import as_completed

from codesign_core.config import CASES, RunConfig, resolve_config
from codesign_core.evaluation import parse_scales
from codesign_core.io import atomic_write_text, read_table
from codesign_core.output_folder import claim_folder
from codesign_core.run_folder import TASK_RESULTS
from flows.evaluate import evaluate_policies
from flows.executors import task_results_in, with_executor
from flows.pareto import talent_pareto
from tasks.report import report
from tasks.reproduce import finalize, learned_talents, pick_baselines, write_run_tables
from tasks.train import train_policy

HEURISTICS_AND_PLANNER = ["nearest", "edf", "feas-rnd", "ortools"]
#: the ``case`` of a cost row whose stage ran both cases side by side
BOTH_CASES = "+".join(CASES)


def case_config(cfg: RunConfig, case: str) -> dict:
    """The run configuration for one case: SRTA trains and is evaluated with a single UAV."""
    config = cfg.model_dump(mode="json")
    if case == "srta":
        config["training"]["n_uavs"] = 1
        config["evaluation"]["scales"] = [f"{s.n_tasks}x1" for s in parse_scales(",".join(cfg.evaluation.scales))]
    return config


@flow(name="train-policies", log_prints=True)
def train_policies(cases: dict[str, dict]) -> dict[str, dict]:
    """Every training of the reproduction, as soon as it can start: each case's co-design first, and
    the moment one finishes, that case's baselines (picked from its front around the learned talents).

    Args:
        cases: case -> {"settings": training settings, "folder": the case folder (with pareto.parquet
            and boundary.json), "seed": training seed}.

    Returns:
        case -> {"talents": learned talents, "baselines": baseline name -> pinned talents}.
    """
    codesign = {}
    for case, spec in cases.items():
        future = train_policy.with_options(task_run_name=f"train-{case}-codesign").submit(
            spec["settings"], f"{spec['folder']}/codesign", f"{spec['folder']}/boundary.json", None, spec["seed"])
        codesign[future] = case
    results, baseline_futures = {}, []
    for future in as_completed(list(codesign)):
        future.result()
        case, spec = codesign[future], cases[codesign[future]]
        talents = learned_talents(f"{spec['folder']}/codesign")
        baselines = pick_baselines(f"{spec['folder']}/pareto.parquet", talents, case)
        results[case] = {"talents": talents, "baselines": baselines}
        for name, pinned in baselines.items():
            baseline_futures.append(train_policy.with_options(task_run_name=f"train-{case}-baseline-{name}").submit(
                spec["settings"], f"{spec['folder']}/baseline-{name}", None, pinned, spec["seed"]))
    for future in baseline_futures:
        future.result()
    return {case: results[case] for case in cases}


@flow(name="reproduce", log_prints=True)
def reproduce(config: dict, out_dir: str) -> dict[str, str]:
    """Every stage for both cases into ``out_dir``; returns the paths of the run's tables.

    All trainings run side by side on the runner that ``training.executor`` names (one training per
    worker, see :func:`train_policies`); evaluations then run case by case.
    """
    cfg = RunConfig.model_validate(config)
    out = Path(out_dir)
    costs, evaluations, designs = [], [], []
    case_cfgs = {case: case_config(cfg, case) for case in CASES}
    training = with_executor(train_policies, cfg.execution, cfg.training.executor)

    def timed(case: str, stage: str, start: float) -> None:
        costs.append({"case": case, "stage": stage, "wall_s": time.perf_counter() - start})

    pareto_flow = with_executor(talent_pareto, cfg.execution)
    for case in CASES:
        start = time.perf_counter()
        pareto_flow(config, case, str(out / case))
        timed(case, "talent-pareto", start)

    start = time.perf_counter()
    trained = training({case: {"settings": case_cfgs[case]["training"], "folder": str(out / case), "seed": cfg.seed}
                        for case in CASES})
    timed(BOTH_CASES, "train", start)
    codesign_dirs = {case: str(out / case / "codesign") for case in CASES}
    talents = {case: trained[case]["talents"] for case in CASES}
    baselines = {case: trained[case]["baselines"] for case in CASES}
    baseline_dirs = {case: {name: str(out / case / f"baseline-{name}") for name in baselines[case]} for case in CASES}

    for case in CASES:
        folder = out / case
        start = time.perf_counter()
        evaluate = with_executor(evaluate_policies, cfg.execution, cfg.evaluation.executor)
        paths = evaluate(case_cfgs[case], [codesign_dirs[case], *baseline_dirs[case].values(), *HEURISTICS_AND_PLANNER],
                         talents[case], str(folder / "evaluation"))
        table = read_table(Path(paths["evaluation"]), "evaluation")
        table.insert(0, "case", case)
        evaluations.append(table)
        timed(case, "evaluate", start)

        start = time.perf_counter()
        bounds = cfg.case_bounds(case)
        bounds_arg = {"lower": list(bounds.lower), "upper": list(bounds.upper)}
        targets = {"codesign": talents[case], **{f"baseline-{n}": t for n, t in baselines[case].items()}}
        for policy, target in targets.items():
            row = finalize(list(target), bounds_arg, seed=cfg.seed)
            designs.append({"case": case, "policy": policy, **row})
        timed(case, "finalize-morphology", start)

    write_run_tables(str(out), pd.concat(evaluations, ignore_index=True), pd.DataFrame(designs), pd.DataFrame(costs))
    paths = report(str(out))
    return {**{name: str(out / f"{name}.parquet") for name in ("evaluation", "morphology", "costs")}, **paths}


@flow(name="reproduce-preset", log_prints=True)
def reproduce_preset(preset: str = "quick", out_dir: str = "runs/quick", config_file: str | None = None,
                     seed: int | None = None, force: bool = False) -> dict[str, str]:
    """The reproduction by preset name, for deployments (``codesign serve``, ``deployments/prefect.yaml``).

    Same contract as ``codesign run``: the folder's configuration must match (or ``force``), a rerun
    resumes, task results persist inside ``out_dir``.
    """
    cfg = resolve_config(preset, Path(config_file) if config_file else None, {"seed": seed})
    out = Path(out_dir)
    with claim_folder(out, "run", cfg, force=force):
        atomic_write_text(out / "config.yaml", cfg.to_yaml())
        with task_results_in(out / TASK_RESULTS):
            return reproduce(cfg.model_dump(mode="json"), str(out))
