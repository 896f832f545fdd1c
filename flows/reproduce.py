"""Flow ``reproduce``: the paper's pipeline (Fig. 1) for the multi-robot and the single-robot case.

Per case: talent Pareto + boundary -> co-design training -> baselines picked from the front (paper 4.C)
-> baseline trainings in parallel -> evaluation of every trained policy, the heuristics and OR-Tools on
the same instances -> PSO morphology finalization of every trained design. The SRTA case trains one UAV
and is evaluated with one UAV at the MRTA scales' task counts. Then the run's tables:
``evaluation.parquet`` (with a ``case`` column), ``morphology.parquet``, ``costs.parquet`` (wall seconds
per stage).
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd
from prefect import flow

from codesign_core.config import CASES, RunConfig
from codesign_core.evaluation import parse_scales
from codesign_core.io import read_table
from flows.evaluate import evaluate_policies
from flows.executors import make_task_runner, with_executor
from flows.pareto import talent_pareto
from tasks.reproduce import finalize, learned_talents, pick_baselines, write_run_tables
from tasks.train import train_policy

HEURISTICS_AND_PLANNER = ["nearest", "edf", "feas-rnd", "ortools"]


def case_config(cfg: RunConfig, case: str) -> dict:
    """The run configuration for one case: SRTA trains and is evaluated with a single UAV."""
    config = cfg.model_dump(mode="json")
    if case == "srta":
        config["training"]["n_uavs"] = 1
        config["evaluation"]["scales"] = [f"{s.n_tasks}x1" for s in parse_scales(",".join(cfg.evaluation.scales))]
    return config


@flow(name="reproduce", log_prints=True)
def reproduce(config: dict, out_dir: str) -> dict[str, str]:
    """Every stage for both cases into ``out_dir``; returns the paths of the run's tables."""
    cfg = RunConfig.model_validate(config)
    out = Path(out_dir)
    costs, evaluations, designs = [], [], []

    def timed(case: str, stage: str, start: float) -> None:
        costs.append({"case": case, "stage": stage, "wall_s": time.perf_counter() - start})

    pareto_flow = with_executor(talent_pareto, cfg.execution)
    for case in CASES:
        start = time.perf_counter()
        pareto_flow(config, case, str(out / case))
        timed(case, "talent-pareto", start)

    for case in CASES:
        case_cfg = case_config(cfg, case)
        training, seed = case_cfg["training"], cfg.seed
        folder = out / case
        start = time.perf_counter()
        codesign_dir = str(folder / "codesign")
        train_policy(training, codesign_dir, str(folder / "boundary.json"), None, seed)
        timed(case, "train-codesign", start)
        talents = learned_talents(codesign_dir)
        baselines = pick_baselines(str(folder / "pareto.parquet"), talents, case)

        start = time.perf_counter()
        runs = {name: str(folder / f"baseline-{name}") for name in baselines}
        futures = [train_policy.submit(training, runs[name], None, t, seed) for name, t in baselines.items()]
        for future in futures:
            future.result()
        timed(case, "train-baselines", start)

        start = time.perf_counter()
        evaluate = evaluate_policies.with_options(task_runner=make_task_runner(
            cfg.evaluation.executor, cfg.execution.workers, cfg.execution.ray_address))
        paths = evaluate(case_cfg, [codesign_dir, *runs.values(), *HEURISTICS_AND_PLANNER], talents,
                         str(folder / "evaluation"))
        table = read_table(Path(paths["evaluation"]), "evaluation")
        table.insert(0, "case", case)
        evaluations.append(table)
        timed(case, "evaluate", start)

        start = time.perf_counter()
        bounds = cfg.case_bounds(case)
        bounds_arg = {"lower": list(bounds.lower), "upper": list(bounds.upper)}
        for policy, target in {"codesign": talents, **{f"baseline-{n}": t for n, t in baselines.items()}}.items():
            row = finalize(list(target), bounds_arg, seed)
            designs.append({"case": case, "policy": policy, **row})
        timed(case, "finalize-morphology", start)

    write_run_tables(str(out), pd.concat(evaluations, ignore_index=True), pd.DataFrame(designs), pd.DataFrame(costs))
    return {name: str(out / f"{name}.parquet") for name in ("evaluation", "morphology", "costs")}
