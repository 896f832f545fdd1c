"""Runs a ``codesign`` command's work: builds its flow and runs it in the command's output folder.

The folder is claimed, checked and given its config.yaml here (``codesign_core.output_folder``); the
settings the commands share (where parallel work runs, a finished run's configuration) become
configuration overrides; and the whole command runs under the signal handlers that keep finished work
on an interrupt. The modules behind the flows (torch, prefect, ray, ...) are imported only inside the
functions that need them, so importing this module keeps ``codesign --help`` fast.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from codesign_cli.options import EvaluationExecutor, Executor, UsageError
from codesign_core.config import RunConfig
from codesign_core.io import CorruptFileError
from codesign_core.output_folder import folder_lock, prepared_folder, remove_if_without_results
from orchestration.interrupts import (
    exit_after_interrupt,
    install_signal_handlers,
    note_foreign_sigterm,
    received_signal,
    restore_signal_handlers,
)

if TYPE_CHECKING:
    from codesign_cli.inputs import AblationInputs
    from codesign_core.reporting.run_results import RunResults

#: the Prefect settings every command starts with, unless the environment sets them (benchmarks/small_command.py
#: runs its bare flow under the same): no analytics, and up to 120 s for a temporary server to start on a busy machine
PREFECT_DEFAULTS = {"PREFECT_SERVER_ANALYTICS_ENABLED": "false",
                    "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "120"}


def run_interruptibly(dispatch: Callable[[], int]) -> int:
    """Return ``dispatch()`` (a command line's exit code), run under codesign's SIGINT and SIGTERM handlers.

    Sets the Prefect and Ray environment defaults first. An interrupt unwinds the command like Ctrl-C
    (finished work is kept), then every child process is stopped and the process exits with 128 + the
    signal number: 130 (SIGINT), 143 (SIGTERM) or 129 (SIGHUP). Without one, the previous handlers are restored and an
    exception from ``dispatch`` propagates.
    """
    for name, value in PREFECT_DEFAULTS.items():
        os.environ.setdefault(name, value)
    # Ray's C++ failure handler would turn SIGTERM into an abort (SIGABRT) before Python sees it
    os.environ.setdefault("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", "1")
    previous = install_signal_handlers()
    try:
        code = dispatch()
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


def execution_overrides(executor: Executor | EvaluationExecutor | None, workers: int | None,
                        ray_address: str | None) -> dict[str, Any]:
    """The ``execution`` overrides of --executor, --workers and --ray-address (None: keep the config's).

    A Ray address implies the Ray executor (``auto`` included); with another executor it is bad input.
    """
    if ray_address is not None and executor is not None and executor.value not in ("ray", "auto"):
        raise UsageError("--ray-address needs --executor ray")
    if ray_address is not None:
        executor = Executor.ray
    return {"executor": executor.value if executor else None, "workers": workers, "ray_address": ray_address}


def check_resumable_training(out: Path, cfg: RunConfig, pinned: list[float] | None) -> None:
    """Refuse (:class:`UsageError`) to resume a training folder whose checkpoint is of another kind, talents
    or network (:func:`codesign_core.learning.checkpoint.check_resumable`); a corrupt checkpoint stops here too."""
    from codesign_core.learning.checkpoint import check_resumable

    try:
        check_resumable(out, pinned is None, pinned, cfg.training)
    except ValueError as exc:
        if isinstance(exc, CorruptFileError):
            raise
        raise UsageError(str(exc)) from None


def run_in_folder(cfg: RunConfig, out: Path, command: str, run: Callable[[], Any], *, arguments: dict | None = None,
                  force: bool = False, inside: Path | None = None, executor: str | None = None,
                  ray_address: str | None = None, check: Callable[[], None] | None = None) -> None:
    """Claim ``out`` for ``command`` (``codesign_core.output_folder``), write config.yaml, ``run()`` the flow.

    ``arguments`` are the command's inputs that identify its results beside ``cfg`` (a rerun with others
    is refused unless ``force``); ``inside`` is the one codesign folder ``out`` may lie in (a run folder);
    ``executor`` is where the flow's tasks run (default: ``cfg.execution.executor``), so that its workers
    share one Prefect API (:func:`orchestration.prefect_api.command_server`: ``PREFECT_API_URL``, a running
    ``codesign ui``, or a temporary server); ``check`` is a read-only check of an existing ``out``, run before
    the claim and again under its lock.

    The services the flow needs are checked first, so nothing is written when they do not answer. A
    failure before any result leaves no folder behind that this command created; an interrupt (and any
    failure after results exist) keeps everything, so rerunning the command resumes. At the end it prints
    where the results are and the link to the flow run that works after the command
    (:func:`orchestration.prefect_api.run_link_line`).
    """
    from codesign_core.run_folder import TASK_RESULTS
    from orchestration.executors import task_results_in
    from orchestration.prefect_api import command_server, run_link_line, started_flow_runs
    from orchestration.services import check_services

    check_services(cfg, ray_address)
    if check is not None and out.is_dir():
        check()  # read-only, before the claim writes its marker and lock
    earlier_runs = len(started_flow_runs())
    # the check again under the lock (another writer may have changed the folder), before config.yaml
    server = None
    with prepared_folder(out, command, cfg, arguments, force, inside, check=check) as created:
        try:
            # every command keeps its cached task results in its own folder, screened before use: no command
            # reads Prefect's shared store (PREFECT_HOME/storage), where anyone could plant a pickle
            with command_server(executor or cfg.execution.executor) as server, task_results_in(out / TASK_RESULTS):
                run()
        except BaseException:
            if created and received_signal() is None:
                remove_if_without_results(out)
            if server is not None and (flow_runs := started_flow_runs()[earlier_runs:]):
                # a failed or interrupted run is in Prefect's database too: where to look at it
                typer.echo(run_link_line(server, flow_runs[0]), err=True)
            raise
    typer.echo(f"results in {out}")
    if flow_runs := started_flow_runs()[earlier_runs:]:
        typer.echo(run_link_line(server, flow_runs[0]))


# the flows of the commands, each a callable for run_in_folder ------------------------------------------
def pareto_flow(cfg: RunConfig, case: str, out: Path) -> Callable[[], Any]:
    """The talent Pareto front and boundary model of ``case`` into ``out`` (NSGA-II on ``cfg.execution``)."""
    from flows.pareto import talent_pareto
    from orchestration.executors import with_executor
    from orchestration.prefect_api import recorded

    flow = recorded(with_executor(talent_pareto, cfg.execution))
    return lambda: flow(cfg, case, str(out))


def reproduction_flow(cfg: RunConfig, out: Path) -> Callable[[], Any]:
    """The paper's reproduction into the run folder ``out``."""
    from flows.reproduce import reproduce
    from orchestration.prefect_api import recorded

    flow = recorded(reproduce)

    def reproduction() -> None:
        from codesign_core.reporting.headline import headline_summary_lines
        from codesign_core.run_estimate import calibration_factor, estimate_run

        factor = calibration_factor()  # once: the flow records its stages against the same estimate
        typer.echo(estimate_run(cfg, factor).line())  # before any work: what the user waits for
        flow(cfg, str(out), factor)  # its task results in the run folder (run_in_folder)
        for line in headline_summary_lines(out):  # the report's headline, in the console
            typer.echo(line)
        typer.echo("time per stage:")
        for line in finished_stage_lines(out):
            typer.echo(line)

    return reproduction


def finished_stage_lines(out: Path) -> list[str]:
    """What each stage of the run just finished took, beside the estimate printed at its start."""
    from codesign_core.io import CorruptFileError, read_json_file
    from codesign_core.run_estimate import STAGES_FILE, stage_lines

    try:
        return stage_lines(read_json_file(out / STAGES_FILE, "stage record"))
    except (CorruptFileError, TypeError, ValueError, AttributeError):
        return [f"  ({STAGES_FILE} unreadable)"]


def reproduction_executor(cfg: RunConfig) -> str:
    """The executor a reproduction shares its Prefect API for: the first of its stages' executors that is
    not in-process threads (NSGA-II, evaluation, training), else threads. An evaluation's ``auto`` counts:
    it may run on Ray."""
    runners = {cfg.execution.executor, cfg.evaluation.executor, cfg.training.execution.executor} - {"threads"}
    return next(iter(sorted(runners)), "threads")


def evaluation_executor(cfg: RunConfig, policies: list[str]) -> str:
    """Where the chunks of the evaluation of ``policies`` run: ``cfg.evaluation.executor``, ``auto`` resolved to
    threads or ray (:func:`orchestration.executors.evaluation_executor`)."""
    from orchestration.executors import evaluation_executor as resolve

    return resolve(cfg.evaluation, cfg.execution, policies)


def evaluation_flow(cfg: RunConfig, policies: list[str], team: list[float], out: Path,
                    executor: str) -> Callable[[], Any]:
    """The evaluation of ``policies`` flying ``team`` into ``out``, its chunks on ``executor`` (threads,
    processes or ray)."""
    from flows.evaluate import evaluate_policies
    from orchestration.executors import with_executor
    from orchestration.prefect_api import recorded

    flow = recorded(with_executor(evaluate_policies, cfg.execution, executor))
    return lambda: flow(cfg, policies, team, str(out))


def training_flow(cfg: RunConfig, out: Path, boundary: Path | None, pinned: list[float] | None,
                  rollouts: dict[str, Any] | None) -> Callable[[], Any]:
    """One training into ``out``: co-design against ``boundary`` (None: the preset's), or with the
    ``pinned`` talents; episodes in-process, or in the Ray actors of ``rollouts``."""
    from flows.train import train_flow
    from orchestration.prefect_api import recorded

    flow = recorded(train_flow)
    return lambda: flow(cfg, str(out), str(boundary) if boundary else None, pinned, rollouts)


def nested_flow(cfg: RunConfig, run_dir: Path, candidates: int) -> Callable[[], Any]:
    """The nested co-design of ``candidates`` Pareto designs beside the run in ``run_dir``."""
    from codesign_core.run_folder import TASK_RESULTS
    from flows.nested import nested_codesign
    from orchestration.executors import task_results_in, with_executor
    from orchestration.prefect_api import recorded

    flow = recorded(with_executor(nested_codesign, cfg.execution, cfg.training.execution.executor))

    def nested_search() -> None:
        with folder_lock(run_dir), task_results_in(run_dir / TASK_RESULTS):  # it writes the run's task results
            flow(cfg, str(run_dir), candidates)

    return nested_search


def ablation_flow(plan: AblationInputs, run_dir: Path) -> Callable[[], Any]:
    """The ablations of ``plan`` beside the run in ``run_dir``."""
    from codesign_core.run_folder import TASK_RESULTS
    from flows.ablate import ablate
    from orchestration.executors import task_results_in, with_executor
    from orchestration.prefect_api import recorded

    cfg = plan.cfg
    flow = recorded(with_executor(ablate, cfg.execution, cfg.training.execution.executor))

    def ablations() -> None:
        with folder_lock(run_dir), task_results_in(run_dir / TASK_RESULTS):  # it writes the run's task results
            flow(cfg, str(run_dir), plan.names, plan.seeds, plan.run_seeds, plan.same_budget, plan.case)

    return ablations


def run_prefect_server(host: str, port: int) -> int:
    """Run a Prefect server (UI + API) on ``host:port`` until it stops; returns its exit code.

    Warns when ``host`` exposes it to the network, refuses a port already in use, and announces the server
    (:func:`orchestration.prefect_api.announced_ui`), so that the commands of this PREFECT_HOME report to it.
    """
    import subprocess

    from orchestration.prefect_api import announced_ui, stop_with_parent
    from orchestration.services import check_port_free, is_loopback

    if not is_loopback(host):
        typer.echo(f"warning: binding {host} makes the Prefect UI and API reachable from the network, "
                   "without authentication", err=True)

    check_port_free(host, port)
    command = [sys.executable, "-m", "prefect", "server", "start", "--host", host, "--port", str(port)]
    with announced_ui(host, port) as url:
        typer.echo(f"Prefect UI: {url}\ncodesign commands of this PREFECT_HOME report to it (other Prefect clients: "
                   f"export PREFECT_API_URL={url}/api)")
        env = {**os.environ, "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
               "PREFECT_UI_API_URL": f"http://{host}:{port}/api"}  # where the browser finds the API
        # an interrupt (SIGINT, SIGTERM, SIGHUP) stops the server with the rest of the tree (main); the parent-death
        # signal stops it when this process is killed outright (SIGKILL)
        code = subprocess.call(command, env=env, preexec_fn=stop_with_parent)
    if code != 0:
        typer.echo(f"error: the Prefect server stopped with exit code {code}", err=True)
    return code


def write_run_report(run: RunResults, run_dir: Path) -> None:
    """Write the report of ``run`` (loaded from ``run_dir``) into that folder, under its writer lock."""
    from codesign_core.reporting.report import write_report

    with folder_lock(run_dir):
        paths = write_report(run)
    typer.echo(f"report in {paths['report_md']} and {paths['report_html']}")


def serve_deployments(runs_root: Path, paper_cron: str) -> None:
    """Serve the reproduction's deployments (run folders under ``runs_root``, the paper one on ``paper_cron``)
    from this process, one flow run at a time, until interrupted, on the server of ``PREFECT_API_URL`` or of a
    running ``codesign ui``."""
    from prefect import serve

    from flows.deployments import reproduction_deployments
    from orchestration.prefect_api import lasting_server, reporting_to_lasting

    if (server := lasting_server()) is None:
        raise UsageError("no Prefect server: start one with `codesign ui` (or export PREFECT_API_URL)")
    with reporting_to_lasting(server):
        serve(*reproduction_deployments(runs_root, paper_cron), limit=1)
