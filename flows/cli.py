"""The ``codesign`` command line: it parses arguments and maps errors to exit codes.

Every command validates all of its input before it creates anything (``flows.command_inputs``); bad input
prints one line (``error: ...``) and exits with code 2, without a traceback. Set ``CODESIGN_DEBUG=1`` to see
tracebacks of unexpected failures. The work runs in the command's output folder (``flows.command_runner``);
heavy modules are imported only there, inside the commands, so that ``codesign --help`` stays fast.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from codesign_core.config import ConfigError, resolve_config
from codesign_core.io import CorruptFileError, file_digest
from codesign_core.learning.ablation import ABLATIONS
from flows import cli_options as opt
from flows import cli_watch
from flows import command_inputs as inputs
from flows import command_runner as runner
from flows.cli_options import UsageError  # re-exported: `from flows.cli import UsageError`
from orchestration.interrupts import received_signal

app = typer.Typer(
    name="codesign", help="Co-design of UAV morphology and learned task allocation (talent-infused policy gradient).",
    no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None,
)


@app.command()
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


@app.command()
def run(
    out: Annotated[Path, typer.Option(parser=opt.path_argument,
                                      help="Run folder: config.yaml and one sub-folder per case.")],
    preset: opt.PresetOpt = opt.Preset.quick,
    config: opt.ConfigOpt = None,
    seed: opt.SeedOpt = None,
    executor: Annotated[opt.Executor | None, typer.Option(
        help="Where the NSGA-II runs go: threads (default), processes, ray. Trainings use training.executor "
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
                 "training": {"device": opt.choice(device), "seeds": seeds},
                 "evaluation": {"device": opt.choice(device)},
                 "cases": [c.value for c in case] if case else None, "split": split.value}
    cfg = inputs.check_devices(resolve_config(preset.value, config, overrides))
    runner.run_in_folder(cfg, out, "run", runner.reproduction_flow(cfg, out), force=force,
                         executor=runner.reproduction_executor(cfg))


@app.command()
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


@app.command()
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
    rollout_workers: Annotated[int, typer.Option(help="Ray rollout actors (with --rollout ray).")] = 2,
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
        "seed": seed, "training": {"total_decisions": total_decisions, "device": opt.choice(device)}}))
    rollouts = inputs.rollout_spec(rollout, rollout_workers, ray_address, cfg.training.n_envs)
    identity = {"talents": pinned, "boundary": file_digest(boundary) if boundary is not None else None}
    runner.run_in_folder(cfg, out, "train", runner.training_flow(cfg, out, boundary, pinned, rollouts),
                         arguments=identity, force=force, ray_address=ray_address,
                         check=lambda: runner.check_resumable_training(out, cfg, pinned))


@app.command()
def report(run_dir: Annotated[Path, typer.Argument(parser=opt.path_argument,
        help="A finished run folder (from `codesign run`).", show_default=False)]) -> None:
    """Rebuild a run's report from its tables: OUT/figures/*.png, OUT/report.md, OUT/report.html.

    Reads config.yaml, each case's pareto.parquet, boundary.json and training histories, and
    evaluation.parquet, morphology.parquet and costs.parquet; trains and evaluates nothing.
    """
    runner.write_run_report(inputs.finished_run(run_dir), run_dir)


@app.command()
def nested(
    run_dir: opt.RunDirOpt,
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
                         executor=cfg.training.executor)


@app.command()
def ablate(
    run_dir: opt.RunDirOpt,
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
                         executor=plan.cfg.training.executor)


@app.command()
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
    --scales). Writes nothing. Example: codesign compare codesign=eval-a-s0,eval-a-s1 baseline=eval-b-s0,eval-b-s1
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


cli_watch.register(app)  # ui, serve, render, config: after the reproduction's commands in --help


def main(argv: list[str] | None = None) -> int:
    """Run a command line; returns its exit code. Bad input -> one line and exit code 2; an interrupt -> 130
    (SIGINT), 143 (SIGTERM), 129 (SIGHUP), with every child process stopped and finished work kept."""
    return runner.run_interruptibly(lambda: _dispatch(argv))


def console_main() -> None:
    """The ``codesign`` executable: :func:`main`, its ``error:`` line printed after the exit handlers of the
    libraries (Prefect's, Ray's), which may print on the way out, so that it is the last line."""
    global _error_lines
    _error_lines = []
    atexit.register(_print_error_lines)  # registered first, so it runs last
    sys.exit(main())


#: the ``error:`` lines of the executable, printed at exit (None: printed at once, as for ``main`` in a test)
_error_lines: list[str] | None = None


def _print_error_lines() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    for line in _error_lines or []:
        typer.echo(line, err=True)


def _fail(message: str, code: int) -> int:
    """Report ``error: message``; returns ``code``."""
    line = f"error: {message}"
    if _error_lines is None:
        typer.echo(line, err=True)
    else:
        _error_lines.append(line)
    return code


#: errors of the user's environment about a path the user chose (exit 2) and about the machine (exit 1)
PATH_ERRNOS = (errno.ENAMETOOLONG, errno.EROFS, errno.EACCES, errno.EPERM, errno.ELOOP)
MACHINE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _environment_failure(exc: BaseException) -> tuple[str, int] | None:
    """The message and exit code of a failure of the user's environment (a full disk, a read-only or too long
    path) found in ``exc`` or what caused it; None for anything else."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in PATH_ERRNOS + MACHINE_ERRNOS:
            where = f": {exc.filename}" if exc.filename else ""
            if exc.errno in MACHINE_ERRNOS:
                advice = "free space (or raise the file size limit) and rerun the same command to resume"
                return f"{exc.strerror}{where}; finished results are kept: {advice}", 1
            return f"{exc.strerror}{where}", 2
        exc = exc.__cause__ or exc.__context__
    return None


def _traceback_log(exc: BaseException) -> str:
    """Write ``exc``'s traceback to a new log file in the temporary folder; returns its path (or why not)."""
    import tempfile
    import traceback

    try:
        fd, path = tempfile.mkstemp(prefix="codesign-failure-", suffix=".log")
        with os.fdopen(fd, "w") as log:
            log.write(" ".join(["codesign", *sys.argv[1:]]) + "\n\n")
            traceback.print_exception(exc, file=log)
    except OSError as error:
        return f"not written: {error.strerror or error}"
    return path


#: less room to write than this (free disk, file-size limit), bytes, and a failure names it as a likely cause
LOW_ROOM_BYTES = 64 * 2**20


def _scarce_room() -> str:
    """A note on why a failure may have happened when the command had little room to write: a file-size limit
    (``ulimit -f``) or a nearly full disk under PREFECT_HOME (Prefect's database); "" otherwise."""
    import resource

    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and limit < LOW_ROOM_BYTES:
        return f"; the file-size limit (ulimit -f) is {limit // 1024:,} KiB: Prefect's database may not fit"
    home = Path(os.environ.get("PREFECT_HOME", Path.home() / ".prefect"))
    with contextlib.suppress(OSError):
        probe = home if home.exists() else home.parent
        disk = os.statvfs(probe)
        if disk.f_bavail * disk.f_frsize < LOW_ROOM_BYTES:
            return f"; the disk of {home} is full ({disk.f_bavail * disk.f_frsize // 2**20} MiB free)"
    return ""


def _dispatch(argv: list[str] | None) -> int:
    """Run the command of ``argv``; map bad input to one ``error:`` line and exit code 2, a failure of the
    environment (:func:`_environment_failure`) to one line and exit code 2 or 1, other failures to exit code 1
    (re-raised when interrupted or with ``CODESIGN_DEBUG`` set)."""
    command = typer.main.get_command(app)
    try:
        code = command.main(args=argv, prog_name="codesign", standalone_mode=False)
    except typer.Exit as exc:
        return exc.exit_code
    except (UsageError, ConfigError, CorruptFileError, ValueError) as exc:
        return _fail(str(exc), 2)
    except Exception as exc:
        # typer vendors click as the private typer._click: its usage errors are the TyperExceptions of exit code 2
        if isinstance(exc, typer.TyperException) and exc.exit_code == 2:
            return _fail(exc.format_message(), 2)
        if received_signal() is not None or os.environ.get("CODESIGN_DEBUG"):
            raise
        if (failure := _environment_failure(exc)) is not None:
            return _fail(*failure)
        what = f"{type(exc).__name__}: {str(exc).rstrip('.')}{_scarce_room()}"
        return _fail(f"unexpected failure: {what} (the traceback: {_traceback_log(exc)}; CODESIGN_DEBUG=1 raises "
                     "it)", 1)
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    console_main()
