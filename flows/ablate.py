"""Flow ``ablate``: one case's co-design trained with a few settings changed (the paper's network, the
authors' talent log-prob, GAE lambda 0.95, the warm starts, the rounds...) against the run's own co-design,
over training seeds, on the same instances (docs/ablations.md)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from prefect import flow

from codesign_core.config import RunConfig, capacity_surface_settings
from codesign_core.io import atomic_write_text, read_table, write_table
from codesign_core.learning.ablation import (
    NEAREST,
    VARIANTS,
    ablation_comparison,
    ablation_folder,
    ablation_summary,
    baseline_comparison,
    continue_training,
    finished_baselines,
    label_nearest,
    label_variants,
    training_plan,
    variant_settings,
)
from codesign_core.reporting.run_results import ReportInputError, load_run, self_improvement_records
from codesign_core.talents.boundary import TalentBoundary
from flows.evaluate import evaluate_policies
from orchestration.executors import on_evaluation_executor
from tasks.pareto import fit_talent_boundary
from tasks.report import report
from tasks.reproduce import learned_talents
from tasks.train import train_policy


def variant_boundary(cfg: RunConfig, run: Path, case: str, variant: str) -> str:
    """The boundary file ``variant`` co-designs against: the run's own, or for a variant with its own
    ``capacity_model`` or speed quantiles the run's front refitted with them (the case's other boundary
    settings unchanged) into ``<ablation folder>/<variant>/boundary.json``, once."""
    spec = VARIANTS[variant]
    if not spec.own_boundary:
        return str(run / case / "boundary.json")
    path = ablation_folder(run, case) / variant / "boundary.json"
    if not path.is_file():
        surface = capacity_surface_settings(getattr(cfg, case))
        if spec.capacity_model is not None:
            surface["capacity_model"] = spec.capacity_model
        settings = cfg.boundary_settings(case)
        if spec.speed_quantiles is not None:
            settings["speed_quantiles"] = list(spec.speed_quantiles)
        fitted = fit_talent_boundary(read_table(run / case / "pareto.parquet", "pareto"),
                                     settings, surface, cfg.case_seed(case), case)
        TalentBoundary.from_dict(fitted).save(path)
    return str(path)


@flow(name="ablate", log_prints=True)
def ablate(cfg: RunConfig, run_dir: str, variants: list[str], seeds: list[int], run_seeds: list[int],
           same_budget: bool = True, case: str = "mrta") -> dict[str, str]:
    """Train every variant of ``case``'s co-design for every seed (side by side, on this flow's task runner;
    the run's own co-design is reused where it exists at the same settings), evaluate each seed's variants
    on the case's evaluation scales and the run's instances, write ``{ablations.parquet, summary.json}`` into
    the case's ablation folder (:func:`~codesign_core.learning.ablation.ablation_folder`) and rebuild the
    run's report. ``cfg``: the run's configuration as the case reads it (``RunConfig.for_case``);
    ``run_seeds``: the training seeds the run itself trained; ``same_budget``: whether ``cfg``'s training
    settings are the run's (else the default is retrained)."""
    run = Path(run_dir).absolute()  # the trainings may run on Ray workers in other working directories
    out = ablation_folder(run, case)
    plan = training_plan(run, variants, seeds, run_seeds, same_budget, case)
    settings = cfg.training.model_dump(mode="json")
    boundaries = {name: variant_boundary(cfg, run, case, name) for name in dict.fromkeys(i.variant for i in plan)}

    def train_all(items: list) -> None:
        futures = [train_policy.with_options(
            task_run_name=f"train-ablation-{case}-{item.variant}-seed{item.seed}").submit(
            variant_settings(settings, item.variant), str(item.folder), boundaries[item.variant], None, item.seed)
            for item in items]
        for future in futures:
            future.result()

    # a variant acting after PPO continues the PPO training of its seed it names, once that is there
    train_all([item for item in plan if not item.reused and VARIANTS[item.variant].continues is None])
    folders = {(item.variant, item.seed): item.folder for item in plan}
    continued = [item for item in plan if VARIANTS[item.variant].continues is not None]
    for item in continued:
        continue_training(folders[VARIANTS[item.variant].continues, item.seed], item.folder)
    train_all(continued)

    def evaluate(policies: list[str], talents: list[float], folder: Path) -> dict[str, str]:
        return on_evaluation_executor(evaluate_policies, cfg, policies)(cfg, policies, talents, str(folder))

    tables = []
    for seed in seeds:
        folders = [item.folder for item in plan if item.seed == seed]  # the default first
        # the run's own baselines of this seed, finished at the same settings, flying their talents
        baselines = finished_baselines(run, case, seed, settings) if same_budget else []
        paths = evaluate([str(f) for f in [*folders, *baselines]], learned_talents(str(folders[0])),
                         out / "evaluation" / f"seed-{seed}")
        table = label_variants(read_table(Path(paths["evaluation"]), "evaluation"))
        table.insert(0, "training_seed", seed)
        tables.append(table)
        for item in (item for item in plan if item.seed == seed):  # the greedy rule on each variant's team
            paths = evaluate([NEAREST], learned_talents(str(item.folder)),
                             out / "evaluation" / f"seed-{seed}" / f"{NEAREST}-{item.variant}")
            table = label_nearest(read_table(Path(paths["evaluation"]), "evaluation"), item.variant)
            table.insert(0, "training_seed", seed)
            tables.append(table)
    evaluation = pd.concat(tables, ignore_index=True)
    write_table(evaluation, out / "ablations.parquet", "ablations")
    wall: dict[str, dict[int, float]] = {}
    for item in plan:
        history = read_table(item.folder / "training_history.parquet", "training_history")
        rounds = self_improvement_records(item.folder)  # after PPO (a continued variant: the default's PPO)
        wall.setdefault(item.variant, {})[item.seed] = float(history["wall_s"].iloc[-1]) + sum(
            r["wall_s"] for r in rounds)
    comparison = ablation_comparison(evaluation)  # the report's bootstrap seed (0): the same intervals
    against = baseline_comparison(evaluation)
    summary = ablation_summary(comparison, wall, cfg.training.ppo.total_decisions)
    summary["against_baselines"] = ablation_summary(against)["variants"]
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    for row in comparison.itertuples():
        if row.variant != "default":
            print(f"ablation {row.variant}: IQM {row.iqm:.3f} (default minus it {row.default_minus_variant:+.3f} "
                  f"[{row.difference_low:+.3f}, {row.difference_high:+.3f}], P(default better) "
                  f"{row.p_default_better:.2f}; minus nearest-feasible on its team {row.minus_nearest:+.3f})")
    for row in against.itertuples():
        print(f"ablation {row.variant} against {row.baseline}: {row.variant_minus_baseline:+.3f} "
              f"[{row.difference_low:+.3f}, {row.difference_high:+.3f}] over {row.seeds} seed(s), P(better) "
              f"{row.p_variant_better:.2f}")
    try:
        load_run(run)  # only a finished run has a report to rebuild
    except ReportInputError as exc:
        print(f"the run's report is not rebuilt: the run is not finished ({exc}); it will include these "
              "ablations when `codesign run` finishes")
    else:
        report(str(run))  # the run's report gains its ablation section
    return {"ablations": str(out / "ablations.parquet"), "summary": str(out / "summary.json")}

