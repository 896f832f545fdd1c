"""``codesign lab``: the research tools beside a finished run, on the dev split: ``ablate`` (the co-design's
levers, one variant at a time), ``nested`` (an outer search over Pareto designs against the decomposed co-design)
and ``compare`` (policies trained and evaluated apart, with the report's statistics)."""

from __future__ import annotations

from typing import Annotated

import typer

from codesign_cli import inputs, runner
from codesign_cli import options as opt
from codesign_core.learning.ablation import ABLATIONS


def nested(
    run_dir: opt.RunDirArg,
    candidates: Annotated[int, typer.Option(min=1, max=64, help="Pareto designs the outer search tries.")] = 4,
    total_decisions: Annotated[int | None, typer.Option(
        help="Training budget of each candidate (default: the run's, for a like-for-like cost).")] = None,
    force: opt.ForceOpt = False,
) -> None:
    """Nested co-design against the run's decomposed one (docs/design.md §8): train fixed-talent
    policies on Pareto designs spread over the MRTA front, evaluate them with the co-design on the
    same instances, and report whether both find the same best talents and what each cost.

    Writes RUN/nested/: candidate training folders, evaluation/, nested.parquet, summary.json.
    Rerunning resumes (trainings from their checkpoints, evaluation chunks from the cache).
    """
    cfg = inputs.nested_config(run_dir, total_decisions)
    runner.run_in_folder(cfg, run_dir / "nested", "nested", runner.nested_flow(cfg, run_dir, candidates),
                         arguments={"candidates": candidates}, force=force, inside=run_dir,
                         executor=cfg.training.execution.executor)


def ablate(
    run_dir: opt.RunDirArg,
    variants: Annotated[str | None, typer.Option(
        help=f"Comma-separated ablations (default: all): {', '.join(ABLATIONS)} (docs/ablations.md).")] = None,
    seeds: Annotated[int | None, typer.Option(min=2, max=32, help=(
        "Training seeds per variant (default: the run's, at least 2); seeds the run lacks are trained for the "
        "default variant too."))] = None,
    total_decisions: Annotated[int | None, typer.Option(
        help="Training budget of each variant (default: the run's; another budget retrains the default too).")] = None,
    case: Annotated[opt.Case, typer.Option(help=(
        "Whose co-design: mrta (the team) or srta (the single robot, with its own training settings, "
        "srta.training, and one UAV at the evaluation scales' task counts)."))] = opt.Case.mrta,
    force: opt.ForceOpt = False,
) -> None:
    """Ablations of one case's co-design (docs/ablations.md): train each variant (the paper's network, the
    authors' talent log-prob, GAE lambda 0.95, the warm starts, the self-improvement rounds, ...) for every
    training seed, evaluate them with the run's own co-design on the same instances, and compare them over
    seeds (IQM, mean, paired difference, probability of improvement, and each variant against
    nearest-feasible flying its own team, with intervals).

    Writes RUN/ablations/ (MRTA) or RUN/ablations-srta/: <variant>/seed-<s>/<variant>/ training folders,
    evaluation/, ablations.parquet, summary.json; the run's report gains an "Ablations" section per case.
    Rerunning resumes.
    """
    from codesign_core.learning.ablation import ablation_folder

    plan = inputs.ablation_inputs(run_dir, variants, seeds, total_decisions, case.value)
    runner.run_in_folder(plan.cfg, ablation_folder(run_dir, case.value), "ablate", runner.ablation_flow(plan, run_dir),
                         arguments={"variants": plan.names, "seeds": plan.seeds}, force=force, inside=run_dir,
                         executor=plan.cfg.training.execution.executor)


def compare(
    groups: Annotated[list[str], typer.Argument(help=(
        "NAME=FOLDER[,FOLDER...]: a group of `codesign evaluate` folders, one per training seed, each holding one "
        "trained policy (and nearest-feasible flying its talents; OR-Tools optional). A folder's training seed "
        "comes from the training folder it evaluated; FOLDER@SEED gives it. The first group is the reference."),
        show_default=False)],
    json_output: Annotated[bool, typer.Option("--json", help="Print both tables as JSON records instead.")] = False,
) -> None:
    """Compare policies trained and evaluated apart, with the report's statistics: each group against
    nearest-feasible on its own talents and against OR-Tools (the gap closed), and the first group against
    every other one (paired difference over training seeds and instances, probability of improvement).

    The folders must have played the same instances (`codesign evaluate` with the same --seed, --episodes and
    --scales). Writes nothing. Example: codesign lab compare codesign=eval-a-s0,eval-a-s1 baseline=eval-b-s0,eval-b-s1
    """
    import json

    from codesign_core.reporting.comparison import compare_groups, compared_split, comparison_lines

    compared = inputs.compared_groups(groups)
    against_nearest, against_reference = compare_groups(compared)
    split = compared_split([p for members in compared.values() for p in members])
    if json_output:
        tables = {"against_nearest": against_nearest, "against_reference": against_reference}
        typer.echo(json.dumps({"split": split, **{k: json.loads(t.to_json(orient="records"))
                                                  for k, t in tables.items()}}, indent=1))
    else:
        typer.echo("\n".join(comparison_lines(against_nearest, against_reference, split)))
