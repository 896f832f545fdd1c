"""The ``codesign`` command line.

Every command validates all of its input before it creates anything; bad input prints one line
(``error: ...``) and exits with code 2, without a traceback. Set ``CODESIGN_DEBUG=1`` to see tracebacks
of unexpected failures.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

try:  # typer >= 0.2x vendors its own click; older releases use click itself
    from typer._click.exceptions import UsageError as ClickUsageError
except ImportError:  # pragma: no cover
    from click.exceptions import UsageError as ClickUsageError

from pydantic import ValidationError

from codesign_core.config import ConfigError, RunConfig, format_validation_error, resolve_config
from codesign_core.io import CorruptFileError, atomic_write_text
from codesign_core.output_folder import (
    check_out_path,
    claim_folder,
    folder_lock,
    read_marker,
    remove_if_without_results,
)
from flows.interrupts import (
    exit_after_interrupt,
    install_signal_handlers,
    note_foreign_sigterm,
    received_signal,
    restore_signal_handlers,
)

app = typer.Typer(
    name="codesign",
    help="Co-design of UAV morphology and learned task allocation (talent-infused policy gradient).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


class Preset(str, Enum):
    smoke = "smoke"
    quick = "quick"
    paper = "paper"


class Case(str, Enum):
    mrta = "mrta"
    srta = "srta"


class Executor(str, Enum):
    threads = "threads"
    processes = "processes"
    ray = "ray"


#: training settings a resumed run must share with its checkpoint (the network and the problem it learns)
RESUME_FIXED_SETTINGS = ("n_tasks", "n_uavs", "width", "moments", "hops", "encoder_layers", "decision_features")


class Rollout(str, Enum):
    inprocess = "inprocess"
    ray = "ray"


class UsageError(ValueError):
    """Bad command-line input (exit code 2)."""


PresetOpt = Annotated[Preset, typer.Option(
    help="Budget preset: smoke (every stage, tiny), quick (the paper's effect, under an hour on 2 cores), paper.")]
ConfigOpt = Annotated[
    Path | None, typer.Option("--config", help="YAML file overriding the preset (see `codesign config`).")
]
SeedOpt = Annotated[int | None, typer.Option(help="Master seed; every stage derives its seeds from it.")]
ExecutorOpt = Annotated[
    Executor | None,
    typer.Option(help="Where parallel tasks run: threads (default, fastest on small machines), processes, ray."),
]
WorkersOpt = Annotated[int | None, typer.Option(help="Parallel workers (default: CPU count).")]
RayOpt = Annotated[str | None, typer.Option(help="Address of an existing Ray cluster (with --executor ray).")]
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="OUT holds this command's results of another configuration: remove them (only what "
                    "codesign wrote there) and start over.")]


@app.command()
def pareto(
    out: Annotated[Path, typer.Option(help="Output folder: pareto.parquet, boundary.json, pareto_front.png, config.yaml.")],
    case: Annotated[Case, typer.Option(help="mrta: multi-robot bounds; srta: single robot, upper bounds x3.5.")] = Case.mrta,
    preset: PresetOpt = Preset.quick,
    config: ConfigOpt = None,
    runs: Annotated[int | None, typer.Option(help="Independent NSGA-II runs (paper: 6).")] = None,
    pop_size: Annotated[int | None, typer.Option(help="NSGA-II population per run (paper: 120).")] = None,
    generations: Annotated[int | None, typer.Option(help="NSGA-II generations per run (paper: 40).")] = None,
    seed: SeedOpt = None,
    executor: ExecutorOpt = None,
    workers: WorkersOpt = None,
    ray_address: RayOpt = None,
    force: ForceOpt = False,
) -> None:
    """Talent Pareto front and boundary model (paper stage b) for one case.

    Runs N independent NSGA-II searches in parallel, merges their final populations, keeps the
    feasible non-dominated designs, fits the boundary model (range bounds, speed quantile band,
    quadratic capacity surface) and plots the front.
    """
    overrides = {
        "seed": seed,
        "pareto": {"runs": runs, "pop_size": pop_size, "generations": generations},
        "execution": _execution_overrides(executor, workers, ray_address),
    }
    cfg = resolve_config(preset.value, config, overrides)
    from flows.executors import with_executor
    from flows.pareto import talent_pareto

    flow = with_executor(talent_pareto, cfg.execution)
    _run_flow(cfg, out, "pareto", lambda: flow(cfg.model_dump(mode="json"), case.value, str(out)),
              arguments={"case": case.value}, force=force)


@app.command()
def run(
    out: Annotated[Path, typer.Option(help="Run folder: config.yaml and one sub-folder per case.")],
    preset: PresetOpt = Preset.quick,
    config: ConfigOpt = None,
    seed: SeedOpt = None,
    executor: Annotated[Executor | None, typer.Option(
        help="Where the NSGA-II runs go: threads (default), processes, ray. Trainings and evaluations "
             "use training.executor and evaluation.executor (Ray by default).")] = None,
    workers: WorkersOpt = None,
    ray_address: Annotated[str | None, typer.Option(
        help="An existing Ray cluster for every Ray stage (default: RAY_ADDRESS, else a local one).")] = None,
    force: ForceOpt = False,
) -> None:
    """The paper's reproduction for both cases (MRTA, SRTA): talent Pareto, co-design training, baselines
    from the front, their training, evaluation on the same instances, PSO morphology finalization.

    Writes OUT/config.yaml, OUT/<case>/ (front, boundary, training folders, evaluation), the run's
    tables OUT/evaluation.parquet, OUT/morphology.parquet, OUT/costs.parquet, and the report
    OUT/report.md, OUT/report.html, OUT/figures/. Rerunning the same command on the same OUT resumes:
    finished stages are reused and interrupted trainings continue from their checkpoints. A folder
    made with another configuration is refused unless --force.
    """
    overrides = {"seed": seed, "execution": _execution_overrides(executor, workers, ray_address)}
    cfg = resolve_config(preset.value, config, overrides)
    from codesign_core.run_folder import TASK_RESULTS
    from flows.executors import task_results_in
    from flows.reproduce import reproduce

    runners = {cfg.execution.executor, cfg.evaluation.executor, cfg.training.executor} - {"threads"}

    def reproduction() -> None:
        with task_results_in(out / TASK_RESULTS):
            reproduce(cfg.model_dump(mode="json"), str(out))

    _run_flow(cfg, out, "run", reproduction, force=force, executor=next(iter(sorted(runners)), "threads"))


@app.command()
def evaluate(
    out: Annotated[Path, typer.Option(help="Output folder: evaluation.parquet, evaluation_summary.parquet, completion_<scale>.png.")],
    policy: Annotated[
        list[str],
        typer.Option(help="Policy to evaluate: feas-rnd, edf, nearest or ortools; repeat the option to compare several."),
    ],
    talents: Annotated[
        str | None, typer.Option(help="Team talents, fixed:RANGE_KM,SPEED_KMH,CAPACITY (e.g. fixed:9.4,33,3).")
    ] = None,
    scales: Annotated[str | None, typer.Option(help="Comma-separated TASKSxUAVS scales (default 50x5,100x10,150x15).")] = None,
    episodes: Annotated[int | None, typer.Option(help="Episodes per scale (paper: 250).")] = None,
    preset: PresetOpt = Preset.quick,
    config: ConfigOpt = None,
    seed: SeedOpt = None,
    ortools_solution_limit: Annotated[int | None, typer.Option(
        help="OR-Tools search budget per instance, in solutions (deterministic).")] = None,
    ortools_time_limit: Annotated[float | None, typer.Option(
        help="Safety cap in seconds on one OR-Tools search (a capped plan depends on the machine).")] = None,
    executor: ExecutorOpt = None,
    workers: WorkersOpt = None,
    ray_address: RayOpt = None,
    force: ForceOpt = False,
) -> None:
    """Evaluate policies on the same instances at every scale (paper Fig. 6).

    Episode seeds of each scale derive from --seed, so every policy, in this run or another with the
    same seed, plays the same instances. A --policy PATH (checkpoint or training folder) plays with its
    learned (or pinned) talents; without --talents the heuristics get the first checkpoint's talents. Chunks of episodes run in parallel (Ray by default) and are
    cached: an interrupted evaluation resumes without replaying finished chunks.
    """
    from codesign_core.evaluation import POLICIES, check_policy_labels, parse_scales, parse_talents

    checkpoint_talents = None
    for name in policy:
        if name not in POLICIES:
            if not Path(name).exists():
                raise UsageError(f"unknown policy '{name}' (choose from {', '.join(POLICIES)}, or a checkpoint path)")
            from codesign_core.trained_policy import TrainedPolicy

            trained = TrainedPolicy(name)  # refuses corrupt or foreign files before any work
            checkpoint_talents = trained.talents if checkpoint_talents is None else checkpoint_talents
    check_policy_labels(policy)  # two policies with one label would merge their rows
    if talents is None and checkpoint_talents is None:
        raise UsageError("--talents fixed:RANGE_KM,SPEED_KMH,CAPACITY is required for heuristic and OR-Tools policies")
    team = parse_talents(talents) if talents is not None else checkpoint_talents
    scale_list = [s.label for s in parse_scales(scales)] if scales is not None else None
    execution = _execution_overrides(executor, workers, ray_address)
    overrides = {
        "seed": seed,
        "evaluation": {"scales": scale_list, "episodes": episodes, "ortools_time_limit_s": ortools_time_limit,
                       "ortools_solution_limit": ortools_solution_limit,
                       "executor": execution.pop("executor")},
        "execution": execution,
    }
    cfg = resolve_config(preset.value, config, overrides)
    from flows.evaluate import evaluate_policies
    from flows.executors import make_task_runner

    ex = cfg.execution
    flow = evaluate_policies.with_options(
        task_runner=make_task_runner(cfg.evaluation.executor, ex.workers, ex.ray_address)
    )
    policies = list(dict.fromkeys(policy))
    identity = {"policies": [name if name in POLICIES else os.path.abspath(name) for name in policies],
                "talents": [float(x) for x in team]}
    _run_flow(cfg, out, "evaluate", lambda: flow(cfg.model_dump(mode="json"), policies, team.tolist(), str(out)),
              arguments=identity, force=force, executor=cfg.evaluation.executor)


@app.command()
def train(
    out: Annotated[Path, typer.Option(help="Training folder: training_history.parquet, checkpoints/, tensorboard/, config.yaml.")],
    preset: PresetOpt = Preset.quick,
    talents: Annotated[
        str | None,
        typer.Option(help="Pin the talents, fixed:RANGE_KM,SPEED_KMH,CAPACITY (a fixed-talent baseline); default: co-design."),
    ] = None,
    total_decisions: Annotated[int | None, typer.Option(help="Training budget in decisions (overrides the preset).")] = None,
    boundary: Annotated[Path | None, typer.Option(
        help="boundary.json to co-design against (default: compute or reuse); with --talents, only checked against.")] = None,
    config: ConfigOpt = None,
    seed: SeedOpt = None,
    rollout: Annotated[Rollout, typer.Option(
        help="Where episodes live during rollouts: inprocess (fastest on one machine) or ray actors.")
    ] = Rollout.inprocess,
    rollout_workers: Annotated[int, typer.Option(help="Ray rollout actors (with --rollout ray).")] = 2,
    ray_address: RayOpt = None,
    force: ForceOpt = False,
) -> None:
    """Train one policy with talent-infused PPO (paper stage c).

    Without --talents the policy learns the talents too (co-design), decoded by the talent boundary of
    --boundary or of the preset (computed into OUT/boundary/ on first use). Rerunning on the same OUT
    after an interruption, even SIGKILL, resumes from the latest checkpoint.
    """
    from codesign_core.boundary import TalentBoundary
    from codesign_core.evaluation import parse_talents

    pinned = parse_talents(talents).tolist() if talents is not None else None
    if boundary is not None:
        fitted = TalentBoundary.load(boundary)  # fail now, with a clear message, if it is missing or corrupt
        if pinned is not None:
            # a warning, not a refusal: Pareto points outside the 5-95 % speed band are achievable designs
            if not fitted.within(np.asarray(pinned))[0]:
                typer.echo(f"warning: talents {talents} lie outside the boundary model of {boundary}", err=True)
            boundary = None
    cfg = resolve_config(preset.value, config, {"seed": seed, "training": {"total_decisions": total_decisions}})
    from flows.train import train_flow

    rollout_spec = None
    if rollout == Rollout.ray:
        if rollout_workers < 1 or cfg.training.n_envs % rollout_workers:
            raise UsageError(f"--rollout-workers must divide the {cfg.training.n_envs} training envs")
        rollout_spec = {"workers": rollout_workers, "ray_address": ray_address}
    elif ray_address is not None:
        raise UsageError("--ray-address needs --rollout ray")
    identity = {"talents": pinned, "boundary": _file_digest(boundary) if boundary is not None else None}
    _run_flow(cfg, out, "train", lambda: train_flow(cfg.model_dump(mode="json"), str(out),
                                                    str(boundary) if boundary else None, pinned, rollout_spec),
              arguments=identity, force=force, ray_address=ray_address,
              check=lambda: _check_resumable_training(out, cfg, pinned))


@app.command()
def report(run_dir: Annotated[Path, typer.Argument(help="A finished run folder (from `codesign run`).", show_default=False)]) -> None:
    """Rebuild a run's report from its tables: OUT/figures/*.png, OUT/report.md, OUT/report.html.

    Reads config.yaml, each case's pareto.parquet, boundary.json and training histories, and
    evaluation.parquet, morphology.parquet and costs.parquet; trains and evaluates nothing.
    """
    from codesign_core.report import load_run, write_report

    if not run_dir.is_dir():
        raise UsageError(f"run folder not found: {run_dir}" if not run_dir.exists() else f"{run_dir} is not a folder")
    if (marker := read_marker(run_dir)) is not None and marker["command"] != "run":
        raise UsageError(f"{run_dir} holds the outputs of `codesign {marker['command']}`, not a run")
    check_out_path(run_dir, "RUN_DIR")  # writable
    run = load_run(run_dir)  # and every table checked, before anything is written
    with folder_lock(run_dir):
        paths = write_report(run)
    typer.echo(f"report in {paths['report_md']} and {paths['report_html']}")


@app.command()
def nested(
    run_dir: Annotated[Path, typer.Option("--run", help="A finished run folder (from `codesign run`).")],
    candidates: Annotated[int, typer.Option(min=1, max=64, help="Pareto designs the outer search tries.")] = 4,
    total_decisions: Annotated[int | None, typer.Option(
        help="Training budget of each candidate (default: the run's, for a like-for-like cost).")] = None,
    force: ForceOpt = False,
) -> None:
    """Nested co-design against the run's decomposed one (docs/design.md §8): train fixed-talent
    policies on Pareto designs spread over the MRTA front, evaluate them with the co-design on the
    same instances, and report whether both find the same best talents and what each cost.

    Writes RUN/nested/: candidate training folders, evaluation/, nested.parquet, summary.json.
    Rerunning resumes (trainings from their checkpoints, evaluation chunks from the cache).
    """
    from codesign_core.run_folder import TASK_RESULTS, seed_folder
    from codesign_core.training import latest_checkpoint

    previous, cfg = _finished_run_config(run_dir, total_decisions)
    codesign_dir = seed_folder(run_dir / "mrta", previous.seed) / "codesign"
    if not (run_dir / "mrta" / "pareto.parquet").is_file() or latest_checkpoint(codesign_dir) is None:
        raise UsageError(f"--run {run_dir} has no MRTA front and co-design training yet; finish `codesign run` first")
    from flows.executors import task_results_in, with_executor
    from flows.nested import nested_codesign

    flow = with_executor(nested_codesign, cfg.execution, cfg.training.executor)

    def nested_search() -> None:
        with folder_lock(run_dir), task_results_in(run_dir / TASK_RESULTS):  # it writes the run's task results
            flow(cfg.model_dump(mode="json"), str(run_dir), candidates)

    _run_flow(cfg, run_dir / "nested", "nested", nested_search, arguments={"candidates": candidates},
              force=force, inside=run_dir, executor=cfg.training.executor)


@app.command()
def ablate(
    run_dir: Annotated[Path, typer.Option("--run", help="A finished run folder (from `codesign run`).")],
    variants: Annotated[str | None, typer.Option(
        help=("Comma-separated ablations (default: all): paper-network, talent-logprob-every-decision, gae-0.95, "
              "reward-per-success, imitation-warm-start."))] = None,
    seeds: Annotated[int | None, typer.Option(min=2, max=32, help=(
        "Training seeds per variant (default: the run's, at least 2); seeds the run lacks are trained for the "
        "default variant too."))] = None,
    total_decisions: Annotated[int | None, typer.Option(
        help="Training budget of each variant (default: the run's; another budget retrains the default too).")] = None,
    force: ForceOpt = False,
) -> None:
    """Ablations of the MRTA co-design (docs/ablations.md): train each variant (the paper's network, the
    authors' talent log-prob, GAE lambda 0.95) for every training seed, evaluate them with the run's own
    co-design on the same instances, and compare them over seeds (IQM, mean, paired difference,
    probability of improvement, with intervals).

    Writes RUN/ablations/: <variant>/seed-<s>/<variant>/ training folders, evaluation/, ablations.parquet,
    summary.json; the run's report gains an "Ablations" section. Rerunning resumes.
    """
    from codesign_core.ablation import ablation_seeds, parse_variants, training_plan, unchanged_variants
    from codesign_core.run_folder import TASK_RESULTS
    from codesign_core.training import latest_checkpoint

    names = parse_variants(variants)  # before anything is read or written
    previous, cfg = _finished_run_config(run_dir, total_decisions)
    if not (run_dir / "mrta" / "boundary.json").is_file():
        raise UsageError(f"--run {run_dir} has no MRTA boundary yet; finish `codesign run` first")
    run_training = previous.training.model_dump(mode="json")
    same = unchanged_variants(run_training, names)
    if same:
        raise UsageError(f"variant(s) {', '.join(same)} change nothing in this run's training settings; leave "
                         "them out of --variants")
    seed_list = ablation_seeds(previous.seed, previous.training.seeds, seeds)
    same_budget = cfg.training == previous.training
    plan = training_plan(run_dir, names, seed_list, previous.training_seeds(), same_budget)
    missing = [str(item.folder) for item in plan if item.reused and latest_checkpoint(item.folder) is None]
    if missing:
        raise UsageError(f"--run {run_dir} has no co-design training in {missing[0]} yet; finish `codesign run` first")
    from flows.ablate import ablate as ablate_flow
    from flows.executors import task_results_in, with_executor

    flow = with_executor(ablate_flow, cfg.execution, cfg.training.executor)

    def ablations() -> None:
        with folder_lock(run_dir), task_results_in(run_dir / TASK_RESULTS):  # it writes the run's task results
            flow(cfg.model_dump(mode="json"), str(run_dir), names, seed_list, previous.training_seeds(), same_budget)

    _run_flow(cfg, run_dir / "ablations", "ablate", ablations, arguments={"variants": names, "seeds": seed_list},
              force=force, inside=run_dir, executor=cfg.training.executor)


@app.command()
def ui(
    host: Annotated[str, typer.Option(help="Interface to bind; anything but 127.0.0.1 exposes the UI to the network.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=1, max=65535, help="Port of the UI and API.")] = 4200,
) -> None:
    """Start a Prefect server (UI + API) and print how to point runs at it.

    In another shell, `export PREFECT_API_URL=http://HOST:PORT/api`; every `codesign` command then
    reports to this server and its task graph shows in the UI. Stop with Ctrl-C.
    """
    import subprocess

    if host not in ("127.0.0.1", "localhost", "::1"):
        typer.echo(f"warning: binding {host} makes the Prefect UI and API reachable from the network, "
                   "without authentication", err=True)
    from flows.services import check_port_free

    check_port_free(host, port)
    url = f"http://{host}:{port}"
    typer.echo(f"Prefect UI: {url}\nIn another shell:  export PREFECT_API_URL={url}/api")
    command = [sys.executable, "-m", "prefect", "server", "start", "--host", host, "--port", str(port)]
    env = {**os.environ, "PREFECT_SERVER_ANALYTICS_ENABLED": "false", "PREFECT_UI_API_URL": f"{url}/api"}
    code = subprocess.call(command, env=env)  # an interrupt stops the server with the rest of the tree (main)
    if code != 0:
        typer.echo(f"error: the Prefect server stopped with exit code {code}", err=True)
    raise typer.Exit(code)


@app.command()
def serve(
    runs_root: Annotated[Path, typer.Option(help="Each deployment writes its run folder under this folder.")] = Path("runs"),
    paper_cron: Annotated[str, typer.Option(help="Cron schedule (UTC) of the paper reproduction.")] = "0 2 * * 0",
) -> None:
    """Serve the reproduction's deployments from this process: smoke-on-demand, quick-on-demand and
    paper-weekly (cron, default Sundays 02:00 UTC). One flow run at a time.

    Needs a Prefect server: `codesign ui` in another shell and `export PREFECT_API_URL=...`. Trigger a
    run with `prefect deployment run 'reproduce-preset/quick-on-demand'` or from the UI.
    """
    from prefect.client.schemas.schedules import CronSchedule
    from prefect.settings import PREFECT_API_URL
    from pydantic import ValidationError

    try:
        CronSchedule(cron=paper_cron)
    except ValidationError:
        raise UsageError(f"--paper-cron '{paper_cron}' is not a valid cron expression") from None
    check_out_path(runs_root, "--runs-root")
    if not PREFECT_API_URL.value():
        raise UsageError("no Prefect server: start one with `codesign ui` and export PREFECT_API_URL")
    from prefect import serve as prefect_serve

    from flows.deployments import reproduction_deployments

    prefect_serve(*reproduction_deployments(runs_root, paper_cron), limit=1)


@app.command("config")
def show_config(preset: PresetOpt = Preset.quick, config: ConfigOpt = None) -> None:
    """Print the resolved configuration (preset <- --config file) as YAML."""
    typer.echo(resolve_config(preset.value, config).to_yaml(), nl=False)


# ------------------------------------------------------------------------------------------------
def _execution_overrides(executor: Executor | None, workers: int | None, ray_address: str | None) -> dict[str, Any]:
    if ray_address is not None and executor not in (None, Executor.ray):
        raise UsageError("--ray-address needs --executor ray")
    if ray_address is not None:
        executor = Executor.ray
    return {"executor": executor.value if executor else None, "workers": workers, "ray_address": ray_address}


def _finished_run_config(run_dir: Path, total_decisions: int | None) -> tuple[RunConfig, RunConfig]:
    """(the configuration of the run in ``run_dir``, the same with ``total_decisions`` if given), for the
    commands that train more policies beside a finished run (``nested``, ``ablate``)."""
    from codesign_core.run_folder import saved_config

    previous = saved_config(run_dir) if run_dir.is_dir() else None
    if previous is None:
        raise UsageError(f"--run {run_dir} is not a run folder (no config.yaml)")
    data = previous.model_dump(mode="json")
    if total_decisions is not None:
        data["training"]["total_decisions"] = total_decisions
    try:
        return previous, RunConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc)) from None


def _file_digest(path: Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _check_resumable_training(out: Path, cfg: RunConfig, pinned: list[float] | None) -> None:
    """Refuse to resume a training folder whose checkpoint is of another kind, talents or network."""
    from codesign_core.training import latest_checkpoint, load_checkpoint

    if (checkpoint := latest_checkpoint(out)) is None:
        return
    state = load_checkpoint(checkpoint)  # a corrupt or foreign checkpoint stops here, before any work
    if state.get("codesign") != (pinned is None):
        raise UsageError(f"{out} holds a {'co-design' if state.get('codesign') else 'fixed-talent'} run; "
                         "use another --out")
    if pinned is not None and [round(x, 9) for x in state.get("pinned_talents", [])] != [round(x, 9) for x in pinned]:
        raise UsageError(f"{out} was trained with talents {state.get('pinned_talents')}; use another --out")
    saved = state.get("settings", {})
    changed = [key for key in RESUME_FIXED_SETTINGS if saved.get(key) != getattr(cfg.training, key)]
    if changed:
        raise UsageError(f"{out} was trained with other {', '.join(changed)}; use another --out to change them")


def _run_flow(cfg: RunConfig, out: Path, command: str, run: Callable[[], Any], *, arguments: dict | None = None,
              force: bool = False, inside: Path | None = None, executor: str | None = None,
              ray_address: str | None = None, check: Callable[[], None] | None = None) -> None:
    """Claim ``out`` for ``command`` (``codesign_core.output_folder``), write config.yaml, ``run()`` the flow.

    The services the flow needs are checked first, so nothing is written when they do not answer. A
    failure before any result leaves no folder behind that this command created; an interrupt (and any
    failure after results exist) keeps everything, so rerunning the command resumes.
    """
    from flows.executors import shared_prefect_api
    from flows.services import check_services

    check_services(cfg, ray_address)
    if check is not None and out.is_dir():
        check()  # read-only, before the claim writes its marker and lock
    with claim_folder(out, command, cfg, arguments, force, inside) as created:
        try:
            if check is not None:
                check()
            atomic_write_text(out / "config.yaml", cfg.to_yaml())
            with shared_prefect_api(executor or cfg.execution.executor):
                run()
        except BaseException:
            if created and received_signal() is None:
                remove_if_without_results(out)
            raise
    typer.echo(f"results in {out}")


def main(argv: list[str] | None = None) -> int:
    """Console entry point: bad input -> one line and exit code 2; an interrupt -> 130 (SIGINT) or 143
    (SIGTERM), with every child process stopped and finished work kept."""
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
    # Ray's C++ failure handler would turn SIGTERM into an abort (SIGABRT) before Python sees it
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")
    previous = install_signal_handlers()
    try:
        code = _dispatch(argv)
    except BaseException as exc:
        note_foreign_sigterm(exc)
        if received_signal() is None:
            restore_signal_handlers(previous)
            raise
        code = 1
    if (signum := received_signal()) is not None:
        exit_after_interrupt(128 + signum, "interrupted: finished results are kept; rerun the same command to resume")
    restore_signal_handlers(previous)
    return code


def _dispatch(argv: list[str] | None) -> int:
    command = typer.main.get_command(app)
    try:
        code = command.main(args=argv, prog_name="codesign", standalone_mode=False)
    except typer.Exit as exc:
        return exc.exit_code
    except ClickUsageError as exc:
        typer.echo(f"error: {exc.format_message()}", err=True)
        return 2
    except (UsageError, ConfigError, CorruptFileError, ValueError) as exc:
        typer.echo(f"error: {exc}", err=True)
        return 2
    except Exception as exc:
        if received_signal() is not None or os.environ.get("CODESIGN_DEBUG"):
            raise
        typer.echo(f"error: unexpected failure: {type(exc).__name__}: {exc} (set CODESIGN_DEBUG=1 for details)", err=True)
        return 1
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
