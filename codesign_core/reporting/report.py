"""The run report: the paper's figures and tables, rebuilt from the tables of one run folder.

``build_report(folder)`` reads the run (:func:`~codesign_core.reporting.run_results.load_run`), derives its
tables (:mod:`codesign_core.reporting.tables`) and its headline (:mod:`codesign_core.reporting.headline`),
and writes ``figures/*.png``, ``report.md``, ``report.html`` (the same content) and ``headline.json``,
atomically. Nothing here trains or evaluates: the report of a finished run can be rebuilt at any time
(``codesign report DIR``).
"""

from __future__ import annotations

import html
import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from codesign_core.evaluation.landscape import landscape_over_scales
from codesign_core.io import atomic_write_text
from codesign_core.learning.ablation import ablation_folder, baseline_comparison
from codesign_core.reporting import report_sections as sections
from codesign_core.reporting.budget import phase_budget
from codesign_core.reporting.figures import (
    plot_completion_by_scale,
    plot_talent_front,
    plot_talent_landscape,
    plot_training_comparison,
    plot_training_history,
)
from codesign_core.reporting.headline import (
    HEADLINE_FILE,
    attribution_tables,
    evaluation_split,
    headline_record,
    headline_tables,
)
from codesign_core.reporting.run_results import (
    CODESIGN,
    RunResults,
    check_table,
    first_seed_histories,
    load_run,
    self_improvement_records,
    training_folder,
)
from codesign_core.reporting.tables import (
    MIN_CEILING_GAP_TASKS,
    ceiling_table,
    codesign_advantage,
    completion_table,
    cost_table,
    design_table,
    generalization_table,
    over_training_seeds,
    single_vs_multi_robot,
)
from codesign_core.reporting.teams import team_comparison


def write_figures(run: RunResults) -> dict[str, Path]:
    """The paper's figures from this run, under ``folder/figures``; returns name -> path."""
    figures = run.folder / "figures"
    paths: dict[str, Path] = {}
    for case in run.cases:
        label = case.upper()
        paths[f"pareto_{case}"] = figures / f"pareto_{case}.png"
        plot_talent_front(run.fronts[case], run.boundaries[case], paths[f"pareto_{case}"],
                          f"{label} talent Pareto front and boundary model (paper Fig. 3)")
        histories = first_seed_histories(run.histories[case])
        if CODESIGN in histories:
            paths[f"training_{case}"] = figures / f"training_{case}.png"
            plot_training_history(histories[CODESIGN], paths[f"training_{case}"],
                                  f"{label} co-design training history (paper Fig. {4 if case == 'mrta' else 5})",
                                  run.boundaries[case])
        if histories:
            paths[f"training_compared_{case}"] = figures / f"training_compared_{case}.png"
            plot_training_comparison(histories, paths[f"training_compared_{case}"],
                                     f"{label}: co-design and fixed-talent baselines during training")
        if case in run.landscapes:
            paths[f"landscape_{case}"] = figures / f"landscape_{case}.png"
            plot_talent_landscape(landscape_over_scales(run.landscapes[case]), sections.trained_teams(run, case),
                                  paths[f"landscape_{case}"], f"{label}: nearest-feasible over the talent boundary")
        paths[f"completion_{case}"] = figures / f"completion_{case}.png"
        plot_completion_by_scale(run.evaluation[run.evaluation["case"] == case], paths[f"completion_{case}"],
                                 f"{label} task completion on unseen instances "
                                 f"(paper Fig. {6 if case == 'mrta' else 7})")
    return paths


def report_markdown(run: RunResults, figures: dict[str, Path], seed: int = 0,
                    headline: dict[str, tuple[pd.DataFrame, pd.DataFrame]] | None = None,
                    attribution: dict[str, pd.DataFrame] | None = None) -> str:
    """The report as Markdown; figures are linked relative to the run folder."""
    cfg = run.config
    training, evaluation = cfg.get("training", {}), cfg.get("evaluation", {})
    pareto = cfg.get("pareto", {})
    generated = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"# Co-design reproduction report: preset `{cfg.get('preset', '?')}`, seed {cfg.get('seed', '?')}",
        "",
        (f"Run folder `{run.folder}`, report generated {generated}. Budgets: NSGA-II {pareto.get('runs')} runs x "
        f"population {pareto.get('pop_size')} x {pareto.get('generations')} generations; "
        f"{int((training.get('ppo') or {}).get('total_decisions', 0)):,} training decisions per policy "
        f"({sections.teams_trained(run.cases, training)}); "
        f"{evaluation.get('episodes')} unseen evaluation episodes per scale, the same instances for every policy; "
        f"OR-Tools {sections.ortools_budget(evaluation)} per instance. The paper: 6 x 120 x 40, about 20M "
        "decisions, 250 episodes."),
        "",
        sections.network_statement(training) + sections.single_robot_training(cfg),
        "",
        ("Completion rate = tasks served before their deadline / tasks. *bound* = the mean reachability bound "
        "(tasks a UAV could serve flying straight from the depot, on time and with range to return). "
        "Intervals are 95 % bootstrap intervals of the mean over episodes; differences are paired on the same "
        "instances."),
        "",
    ]
    lines += sections.split_markdown(evaluation_split(run.evaluation))
    lines += sections.headline_markdown(headline_tables(run, seed) if headline is None else headline, run.evaluation)
    lines += sections.attribution_markdown(attribution_tables(run) if attribution is None else attribution)
    for case in run.cases:
        title = sections.CASE_TITLES[case]
        lines += [f"## {title}", "", "### Talent Pareto front", "",
                  sections.front_summary(run.fronts[case], run.boundaries[case]), ""]
        if f"pareto_{case}" in figures:
            lines += [f"![{case} Pareto front](figures/{figures[f'pareto_{case}'].name})", ""]
        lines += ["### Training", ""]
        for (training_seed, name), history in run.histories[case].items():
            if len(history):
                seed_text = f" (training seed {training_seed})" if training_seed >= 0 else ""
                rounds = self_improvement_records(training_folder(run.folder, case, training_seed, name))
                completion = history["completion_rate"].iloc[-1]
                lines.append(f"- `{name}`{seed_text}: {sections.learned_talents(history)}; last update's training "
                             f"completion {completion:.3f}.{sections.self_improvement_text(rounds)}")
        lines.append("")
        for key in (f"training_{case}", f"training_compared_{case}"):
            if key in figures:
                lines += [f"![{key}](figures/{figures[key].name})", ""]
        lines += ["### Task completion on unseen instances", "",
                  sections.completion_markdown(completion_table(run.evaluation, case, seed)), ""]
        lines += sections.best_of_note(run.evaluation, case)
        ceiling = ceiling_table(run.evaluation, case)
        if len(ceiling):
            shown = pd.DataFrame({
                "scale": [f"{t}/{u}" for t, u in zip(ceiling["n_tasks"], ceiling["n_uavs"])],
                "policy": ceiling["policy"], "instances": ceiling["instances"],
                "nearest": ceiling["nearest"].map("{:.3f}".format), "policy completion": ceiling["completion"].map(
                    "{:.3f}".format), "OR-Tools": ceiling["ortools"].map("{:.3f}".format),
                "bound": ceiling["bound"].map("{:.3f}".format),
                "share of the nearest-to-OR-Tools gap closed [95 % CI]": [
                    f"{share:+.0%} [{low:+.0%}, {high:+.0%}]" if np.isfinite(share)
                    else (f"n/a: OR-Tools is no ceiling here ({best} {top:.3f} is above it)" if not ceiling_here
                          else f"n/a (OR-Tools < {MIN_CEILING_GAP_TASKS:g} task above nearest)")
                    for share, low, high, ceiling_here, best, top in zip(
                        ceiling["gap_closed"], ceiling["gap_closed_low"], ceiling["gap_closed_high"],
                        ceiling["is_ceiling"], ceiling["best_other"], ceiling["best_other_completion"])]})
            lines += [("From the greedy rule to the solver, on the instances OR-Tools played (every training "
                       "seed's talents): nearest-feasible, the learned policy, OR-Tools, the reachability bound. "
                       "The share of the gap closed is given only where OR-Tools is a ceiling, at or above every "
                       "policy and planner of the report (best-of-K included); elsewhere the reachability bound is "
                       "the upper reference."), "", sections.markdown_table(shown), ""]
        advantage = codesign_advantage(run.evaluation, case, seed)
        if len(advantage):
            lines += ["Co-design against every other policy, paired on the same instances:", "",
                      sections.advantage_markdown(advantage), ""]
        if f"completion_{case}" in figures:
            lines += [f"![{case} completion](figures/{figures[f'completion_{case}'].name})", ""]
        lines += sections.seed_markdown(*over_training_seeds(run.evaluation, case, seed))
        if run.teams is not None:
            lines += sections.team_markdown(team_comparison(run.evaluation, run.teams, case, CODESIGN, seed))
        if case in run.landscapes:
            lines += sections.landscape_markdown(run, case, figures)
        if (run.folder / "figures" / f"episode_{case}.gif").is_file():
            lines += ["### One episode", "",
                      ("The co-design (first training seed) and nearest-feasible flying the same talents on the "
                       "same unseen instance of the training scale (`codesign render`, docs/render.md): tasks by "
                       "state, UAVs with their range and load, the clock and the running completion."), "",
                      f"![{case} episode](figures/episode_{case}.gif)", ""]
        lines += ["### Designs (paper Table 2)", "",
                  ("Target talents, the morphology PSO finds for them (package count fixed to the target "
                  "capacity) and the talents that morphology achieves; *error* is the normalized distance."), "",
                  sections.design_markdown(design_table(run.morphology, case)), ""]
    single_multi = single_vs_multi_robot(run.evaluation, seed=seed)
    if len(single_multi):
        shown = pd.DataFrame({
            "tasks": single_multi["n_tasks"], "team": single_multi["n_uavs"].map(lambda n: f"{n} UAVs"),
            "pairs": single_multi["pairs"], "team completion": single_multi["multi"].map("{:.3f}".format),
            "single robot": single_multi["single"].map("{:.3f}".format),
            "team minus single [95 % CI]": sections.interval_column(single_multi, "mean_difference", low="ci_low",
                                                      high="ci_high")})
        lines += ["## Single robot against the team (paper section 4.D)", "",
                  ("Both co-designs on the same instances (same task count, same depot, tasks and deadlines; "
                   "paired by instance digest and training seed)."), "", sections.markdown_table(shown), ""]
    if run.generalization is not None and len(run.generalization):
        lines += sections.generalization_markdown(generalization_table(run.generalization, seed=seed))
    if run.nested is not None and run.nested_summary is not None:
        lines += sections.nested_markdown(run.nested, run.nested_summary)
    for case, comparison in run.ablation_comparison.items():
        lines += sections.ablation_markdown(comparison, case)
        lines += sections.baseline_ablation_markdown(baseline_comparison(run.ablations[case]))
    lines += ["## Compute cost (paper section 4.G)", "",
              ("Wall time of each stage on this machine, as the flow measured it in the invocation that wrote "
               "these tables (a resumed run's train stage counts only what that invocation trained; it reloads "
               "finished trainings); stages that train both cases side by side are counted once. Each training's "
               "own time, below, comes from its records (warm start, PPO, self-improvement rounds), whichever "
               "invocation trained it. The paper's workstation: i9-12900K (24 threads), RTX 3080 Ti."),
              "", sections.cost_markdown(cost_table(run.costs, run.histories, run.folder)), ""]
    lines += sections.budget_markdown(phase_budget(run.costs))
    return "\n".join(lines)


HTML_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 78rem; margin: 2rem auto; padding: 0 1rem; line-height: 1.45; }}
table {{ border-collapse: collapse; margin: 0.6rem 0 1.2rem; font-size: 0.9rem; }}
th, td {{ border: 1px solid #ccc; padding: 0.25rem 0.55rem; text-align: left; }}
th {{ background: #f2f2f2; }}
img {{ max-width: 100%; }}
code {{ background: #f5f5f5; padding: 0 0.2rem; }}
</style></head><body>
{body}
</body></html>
"""


def markdown_to_html(markdown_text: str, title: str) -> str:
    """A standalone HTML page of the Markdown report (tables and images kept)."""
    import markdown

    body = markdown.markdown(markdown_text, extensions=["tables"])
    return HTML_PAGE.format(title=html.escape(title), body=body)


def build_report(folder: Path, seed: int = 0) -> dict[str, Path]:
    """Figures, ``report.md`` and ``report.html`` of a finished run folder; returns their paths."""
    return write_report(load_run(folder), seed)


def write_report(run: RunResults, seed: int = 0) -> dict[str, Path]:
    """Figures, ``report.md``, ``report.html`` and ``headline.json`` (the headline's tables,
    :func:`~codesign_core.reporting.headline.headline_record`) of a loaded run; returns their paths.

    Every input table is checked first (:func:`check_table`: at least one row, every column the report
    reads), so a bad table raises :class:`ReportInputError` before any figure or file is written.
    """
    check_table(run.evaluation, "evaluation", run.folder / "evaluation.parquet")
    check_table(run.morphology, "morphology", run.folder / "morphology.parquet")
    check_table(run.costs, "costs", run.folder / "costs.parquet")
    for case in run.cases:
        check_table(run.fronts[case], "pareto", run.folder / case / "pareto.parquet")
        for (training_seed, name), history in run.histories.get(case, {}).items():
            folder = run.folder / case / (f"seed-{training_seed}" if training_seed >= 0 else "") / name
            check_table(history, "training_history", folder / "training_history.parquet")
    if run.nested is not None:
        check_table(run.nested, "nested", run.folder / "nested" / "nested.parquet")
    for case, ablations in run.ablations.items():
        check_table(ablations, "ablations", ablation_folder(run.folder, case) / "ablations.parquet")
    figures = write_figures(run)
    headline, attribution = headline_tables(run, seed), attribution_tables(run)
    text = report_markdown(run, figures, seed, headline, attribution)
    record = headline_record(headline, attribution, evaluation_split(run.evaluation))
    atomic_write_text(run.folder / HEADLINE_FILE, json.dumps(record, indent=2) + "\n")
    atomic_write_text(run.folder / "report.md", text)
    atomic_write_text(run.folder / "report.html", markdown_to_html(text, "Co-design reproduction report"))
    return {"report_md": run.folder / "report.md", "report_html": run.folder / "report.html",
            "headline": run.folder / HEADLINE_FILE, **figures}
