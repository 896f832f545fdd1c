"""The commands of the reproduction, in the order a user meets them: ``run`` (the whole pipeline), ``report``,
``evaluate``, ``train``, ``pareto``. Each checks all of its input (``codesign_cli.inputs``) before it creates
anything, then runs its flow in its output folder (``codesign_cli.runner``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from codesign_cli import inputs, runner
from codesign_cli import options as opt
from codesign_core.config import resolve_config
from codesign_core.io import file_digest


def pareto(
    out: Annotated[Path, typer.Option(parser=opt.path_argument,
        help="Output folder: pareto.parquet, boundary.json, pareto_front.png, config.yaml.")],
    case: Annotated[opt.Case, typer.Option(
        help="mrta: multi-robot bounds; srta: single robot, upper bounds x3.5.")] = opt.Case.mrta,
    preset: opt.PresetOpt = opt.Preset.quick,
    config: opt.ConfigOpt = None,
    runs: Annotated[int | None, typer.Option(help="Independent NSGA-II runs (paper: 6).")] = None,
    pop_size: Annotated[int | None, typer.Option(help="NSGA-II population per run (paper: 120).")] = None,
    generations: Annotated[int | None, typer.Option(help="NSGA-II generations per run (paper: 40).")] = None,
    seed: opt.SeedOpt = None,
    executor: opt.ExecutorOpt = None,
    workers: opt.WorkersOpt = None,
    ray_address: opt.RayOpt = None,
    force: opt.ForceOpt = False,
) -> None:
    """Talent Pareto front and boundary model (paper stage b) for one case.

    Runs N independent NSGA-II searches in parallel, merges their final populations, keeps the
    feasible non-dominated designs, fits the boundary model (range bounds, speed quantile band,
    quadratic capacity surface) and plots the front.
    """
    overrides = {"seed": seed, "pareto": {"runs": runs, "pop_size": pop_size, "generations": generations},
                 "execution": runner.execution_overrides(executor, workers, ray_address)}
    cfg = resolve_config(preset.value, config, overrides)
    runner.run_in_folder(cfg, out, "pareto", runner.pareto_flow(cfg, case.value, out),
                         arguments={"case": case.value}, force=force)


def run(
    out: Annotated[Path, typer.Option(parser=opt.path_argument,
                                      help="Run folder: config.yaml and one sub-folder per case.")],
    preset: opt.PresetOpt = opt.Preset.quick,
    config: opt.ConfigOpt = None,
    seed: opt.SeedOpt = None,
    executor: Annotated[opt.Executor | None, typer.Option(
        help="Where the NSGA-II runs go: threads (default), processes, ray. Trainings use training.execution.executor "
             "(Ray by default), evaluations evaluation.executor (auto by default: see `codesign evaluate --help`).")
    ] = None,
    workers: opt.WorkersOpt = None,
    ray_address: Annotated[str | None, typer.Option(
        help="An existing Ray cluster for every Ray stage (default: RAY_ADDRESS, else a local one).")] = None,
    device: opt.DeviceOpt = None,
    case: Annotated[list[opt.Case] | None, typer.Option(
        help="Reproduce only this case: mrta (the team) or srta (the single robot); repeat for both (the default, "
             "or the config's `cases`). A case's results are the same with or without the other beside it.")
    ] = None,
    split: Annotated[opt.Split, typer.Option(help=opt.SPLIT_HELP + " A test run trains with its own seeds "
                                             "(1000 and up); a dev run's are the ones ablations use.")
                     ] = opt.Split.test,
    seeds: Annotated[int | None, typer.Option(min=1, max=32, help=(
        "Training seeds of every learned policy (default: the preset's training.seeds). `--case mrta --seeds 1` "
        "is the short check of a preset's whole path."))] = None,
    force: opt.ForceOpt = False,
) -> None:
    """The paper's reproduction for both cases (MRTA, SRTA) or the one --case names: talent Pareto, co-design
    training, baselines from the front, their training, evaluation on the same instances, PSO morphology
    finalization.

    Writes OUT/config.yaml, OUT/<case>/ (front, boundary, training folders, evaluation), the run's
    tables OUT/evaluation.parquet, OUT/morphology.parquet, OUT/costs.parquet, and the report
    OUT/report.md, OUT/report.html, OUT/figures/. Rerunning the same command on the same OUT resumes:
    finished stages are reused and interrupted trainings continue from their checkpoints. A folder
    made with another configuration is refused unless --force.
    """
    overrides = {"seed": seed, "execution": runner.execution_overrides(executor, workers, ray_address),
                 "training": {"execution": {"device": opt.choice(device)}, "seeds": seeds},
                 "evaluation": {"device": opt.choice(device)},
                 "cases": [c.value for c in case] if case else None, "split": split.value}
    cfg = inputs.check_devices(resolve_config(preset.value, config, overrides))
    runner.run_in_folder(cfg, out, "run", runner.reproduction_flow(cfg, out), force=force,
                         executor=runner.reproduction_executor(cfg))


def evaluate(
    out: Annotated[Path, typer.Option(parser=opt.path_argument,
        help="Output folder: evaluation.parquet, evaluation_summary.parquet, completion_<scale>.png.")],
    policy: Annotated[list[str], typer.Option(
        help="Policy to evaluate: feas-rnd, edf, nearest, ortools, or a checkpoint or training folder; "
             "repeat the option to compare several. A suffix @best-of-K (a trained policy or feas-rnd) plays "
             "K rollouts per instance and keeps the best: e.g. runs/quick/mrta/seed-0/codesign@best-of-64; "
             "@aug-S (a trained policy, S <= 8) plays its greedy plan on S rotated or mirrored images of each "
             "instance and keeps the best.")],
    talents: Annotated[
        str | None, typer.Option(help="Team talents, fixed:RANGE_KM,SPEED_KMH,CAPACITY (e.g. fixed:9.4,33,3).")
    ] = None,
    scales: Annotated[str | None, typer.Option(
        help="Comma-separated TASKSxUAVS scales (default 50x5,100x10,150x15).")] = None,
    episodes: Annotated[int | None, typer.Option(help="Episodes per scale (paper: 250).")] = None,
    preset: opt.PresetOpt = opt.Preset.quick,
    config: opt.ConfigOpt = None,
    seed: opt.SeedOpt = None,
    ortools_solution_limit: Annotated[int | None, typer.Option(
        help="OR-Tools search budget per instance, in solutions (deterministic).")] = None,
    ortools_time_limit: Annotated[float | None, typer.Option(
        help="Safety cap in seconds on one OR-Tools search (a capped plan depends on the machine).")] = None,
    executor: opt.EvaluationExecutorOpt = None,
    workers: opt.WorkersOpt = None,
    ray_address: opt.RayOpt = None,
    device: opt.DeviceOpt = None,
    split: Annotated[opt.Split, typer.Option(help=opt.SPLIT_HELP)] = opt.Split.dev,
    force: opt.ForceOpt = False,
) -> None:
    """Evaluate policies on the same instances at every scale (paper Fig. 6).

    Episode seeds of each scale derive from --seed and --split, so every policy, in this run or another with
    the same seed and split, plays the same instances. A --policy PATH (checkpoint or training folder) plays with its
    learned (or pinned) talents; without --talents the heuristics get the first checkpoint's talents. Chunks
    of episodes run in parallel (--executor auto: in process for a small evaluation, on Ray for a large one)
    and are cached: an interrupted evaluation resumes without replaying finished chunks.
    """
    policies, team = inputs.evaluation_policies(policy, talents)
    scale_list = inputs.scale_labels(scales)
    execution = runner.execution_overrides(executor, workers, ray_address)
    evaluation = {"scales": scale_list, "episodes": episodes, "ortools_time_limit_s": ortools_time_limit,
                  "ortools_solution_limit": ortools_solution_limit, "executor": execution.pop("executor"),
                  "device": opt.choice(device)}
    cfg = inputs.check_devices(resolve_config(preset.value, config, {"seed": seed, "evaluation": evaluation,
                                                                      "execution": execution, "split": split.value}))
    where = runner.evaluation_executor(cfg, policies)  # auto: threads or ray
    runner.run_in_folder(cfg, out, "evaluate", runner.evaluation_flow(cfg, policies, team, out, where), force=force,
                         arguments=inputs.evaluation_identity(policies, team), executor=where)


def train(
    out: Annotated[Path, typer.Option(parser=opt.path_argument,
        help="Training folder: training_history.parquet, checkpoints/, tensorboard/, config.yaml.")],
    preset: opt.PresetOpt = opt.Preset.quick,
    talents: Annotated[str | None, typer.Option(
        help="Pin the talents, fixed:RANGE_KM,SPEED_KMH,CAPACITY (a fixed-talent baseline); default: co-design.")
    ] = None,
    total_decisions: Annotated[int | None, typer.Option(
        help="Training budget in decisions (overrides the preset).")] = None,
    boundary: Annotated[Path | None, typer.Option(parser=opt.path_argument,
        help="boundary.json to co-design against (default: compute or reuse); with --talents, only checked "
             "against.")] = None,
    config: opt.ConfigOpt = None,
    seed: opt.SeedOpt = None,
    rollout: Annotated[opt.Rollout, typer.Option(
        help="Where episodes live during rollouts: inprocess (fastest on one machine) or ray actors.")
    ] = opt.Rollout.inprocess,
    workers: Annotated[int | None, typer.Option(min=1, help=(
        "Ray rollout actors, with --rollout ray (default 2); they must divide training.ppo.n_envs."))] = None,
    ray_address: opt.RayOpt = None,
    device: opt.DeviceOpt = None,
    force: opt.ForceOpt = False,
) -> None:
    """Train one policy with talent-infused PPO (paper stage c).

    Without --talents the policy learns the talents too (co-design), decoded by the talent boundary of
    --boundary or of the preset (computed into OUT/boundary/ on first use). Rerunning on the same OUT
    after an interruption, even SIGKILL, resumes from the latest checkpoint.
    """
    pinned, boundary = inputs.training_talents(talents, boundary)
    cfg = inputs.check_devices(resolve_config(preset.value, config, {
        "seed": seed, "training": {"ppo": {"total_decisions": total_decisions},
                                   "execution": {"device": opt.choice(device)}}}))
    rollouts = inputs.rollout_spec(rollout, 2 if workers is None else workers, ray_address, cfg.training.ppo.n_envs)
    identity = {"talents": pinned, "boundary": file_digest(boundary) if boundary is not None else None}
    runner.run_in_folder(cfg, out, "train", runner.training_flow(cfg, out, boundary, pinned, rollouts),
                         arguments=identity, force=force, ray_address=ray_address,
                         check=lambda: runner.check_resumable_training(out, cfg, pinned))


def report(run_dir: opt.RunDirArg) -> None:
    """Rebuild a run's report from its tables: OUT/figures/*.png, OUT/report.md, OUT/report.html.

    Reads config.yaml, each case's pareto.parquet, boundary.json and training histories, and
    evaluation.parquet, morphology.parquet and costs.parquet; trains and evaluates nothing.
    """
    runner.write_run_report(inputs.finished_run(run_dir), run_dir)
