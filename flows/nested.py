"""Flow ``nested-codesign``: the nested alternative (outer search over Pareto designs, inner fixed-talent
trainings) against a finished reproduction's co-design, on the same instances (docs/design.md §8)."""

from __future__ import annotations

import json
from pathlib import Path

from prefect import flow

from codesign_core.config import RunConfig
from codesign_core.io import atomic_write_text, read_table, write_table
from codesign_core.learning.nested import nested_comparison, spread_designs
from codesign_core.run_folder import saved_config, seed_folder
from codesign_core.vocabulary import TALENT_COLUMNS
from flows.evaluate import evaluate_policies
from orchestration.executors import on_evaluation_executor
from tasks.report import report
from tasks.reproduce import learned_talents
from tasks.train import train_policy


@flow(name="nested-codesign", log_prints=True)
def nested_codesign(cfg: RunConfig, run_dir: str, candidates: int) -> dict[str, str]:
    """Train ``candidates`` fixed-talent policies on Pareto designs spread over the MRTA front of
    ``run_dir`` (in parallel, on this flow's task runner), evaluate them and the run's co-design at the
    training scale, write ``run_dir/nested/{nested.parquet, summary.json}`` and rebuild the run's report."""
    run = Path(run_dir).absolute()  # the trainings may run on Ray workers in other working directories
    out = run / "nested"
    front = read_table(run / "mrta" / "pareto.parquet", "pareto")
    designs = spread_designs(front, candidates)
    settings = cfg.training.model_dump(mode="json")
    folders = {f"candidate-{i}": out / f"candidate-{i}" for i in range(len(designs))}
    talents = {name: designs.iloc[i][list(TALENT_COLUMNS)].to_numpy(dtype=float) for i, name in enumerate(folders)}
    futures = [train_policy.with_options(task_run_name=f"train-nested-{name}").submit(
        settings, str(folder), None, talents[name].tolist(), cfg.seed) for name, folder in folders.items()]
    for future in futures:
        future.result()

    codesign_dir = seed_folder(run / "mrta", saved_config(run).training_seeds()[0]) / "codesign"  # its first seed
    scale = f"{cfg.training.n_tasks}x{cfg.training.n_uavs}"
    eval_config = cfg.model_copy(update={"evaluation": cfg.evaluation.model_copy(update={"scales": [scale]})})
    policies = [str(codesign_dir), *map(str, folders.values())]
    evaluate = on_evaluation_executor(evaluate_policies, eval_config, policies)
    # every policy here is a checkpoint flying its own talents; the talents argument is for heuristics
    paths = evaluate(eval_config, policies, learned_talents(str(codesign_dir)), str(out / "evaluation"))
    evaluation = read_table(Path(paths["evaluation"]), "evaluation")
    wall = {name: float(read_table(folder / "training_history.parquet", "training_history")["wall_s"].iloc[-1])
            for name, folder in {"codesign": codesign_dir, **folders}.items()}
    table, summary = nested_comparison(evaluation, "codesign", talents, wall, front, seed=cfg.seed)
    write_table(table, out / "nested.parquet", "nested")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    print(f"nested ({len(folders)} candidates) best {summary['best_candidate']} "
          f"{[round(x, 2) for x in summary['best_candidate_talents']]}; co-design "
          f"{[round(x, 2) for x in summary['codesign_talents']]}; co-design - best "
          f"{summary['codesign_minus_best_candidate']:+.3f}; cost ratio {summary['cost_ratio']:.1f} "
          f"(paper's estimate {summary['paper_estimated_cost_ratio']:.0f})")
    report(str(run))  # the run's report gains its nested section
    return {"nested": str(out / "nested.parquet"), "summary": str(out / "summary.json")}
