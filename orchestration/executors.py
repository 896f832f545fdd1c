"""Where a flow's parallel tasks execute: Prefect task runners over threads, processes or Ray.

An evaluation may also say ``auto`` (the default of ``evaluation.executor``): :func:`evaluation_executor` then
picks in-process threads for a small evaluation and Ray for a large one, or whenever a Ray cluster's address
is given. Workers in other processes (a process pool, Ray) must all talk to *one* Prefect API: see
:func:`orchestration.prefect_api.command_server`.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

from orchestration.ray_cluster import WORKER_ENV, ray_init_arguments  # noqa: F401  (WORKER_ENV: the workers' environment)

#: ``auto`` runs an evaluation on Ray from this much estimated work, in seconds of one core. Starting a local
#: Ray cluster and its workers costs about 10-15 s on 2 cores, and spreading the chunks over W workers saves at
#: most (1 - 1/W) of the work (half of it on 2 cores), so Ray pays off from about twice its start-up.
AUTO_RAY_MIN_WORK_S = 30.0
#: rough seconds of one core per task of one episode, by kind of policy, rounded up from a quick run's
#: evaluation timings on 2 cores (chunks of 25 episodes): the heuristics 1e-6 to 1.5e-5 s, a trained policy
#: 8e-5 to 3e-4 s
SECONDS_PER_TASK = {"heuristic": 2e-5, "learned": 3e-4}
#: OR-Tools' rough seconds of one core per task and per solution of its search budget (the same run: 2e-5 to 9e-5 s)
PLANNER_SECONDS_PER_TASK_AND_SOLUTION = 1e-4


def make_task_runner(executor: str, workers: int | None = None, ray_address: str | None = None):
    """A Prefect task runner for ``executor`` in {'threads', 'processes', 'ray'}."""
    workers = workers or os.cpu_count() or 1
    if executor == "threads":
        from orchestration.interruptible_runners import InterruptibleThreadPoolTaskRunner

        return InterruptibleThreadPoolTaskRunner(max_workers=workers)
    if executor == "processes":
        from orchestration.interruptible_runners import InterruptibleProcessPoolTaskRunner

        return InterruptibleProcessPoolTaskRunner(max_workers=workers)
    if executor == "ray":
        from prefect_ray.task_runners import RayTaskRunner

        address, init_kwargs = ray_init_arguments(workers, ray_address)
        return RayTaskRunner(address=address, init_kwargs=init_kwargs)
    raise ValueError(f"unknown executor '{executor}' (choose from threads, processes, ray)")


def with_executor(flow, execution, executor: str | None = None):
    """``flow`` with the task runner of ``executor`` (default: ``execution.executor``), sized and
    addressed by ``execution`` (an ExecutionConfig)."""
    return flow.with_options(
        task_runner=make_task_runner(executor or execution.executor, execution.workers, execution.ray_address)
    )


def estimated_evaluation_work_s(evaluation, policies: list[str]) -> float:
    """Rough seconds of one core to play ``policies`` (policy words or checkpoint paths) under ``evaluation``
    (an EvaluationConfig): episodes x tasks x the cost per task of the policy's kind (:data:`SECONDS_PER_TASK`;
    OR-Tools: :data:`PLANNER_SECONDS_PER_TASK_AND_SOLUTION` x its solution limit, capped per episode by its
    time limit, on the episodes it plays)."""
    from codesign_core.evaluation.policies import REGISTRY, plays_planner_instances, split_rollouts
    from codesign_core.vocabulary import parse_scales

    total = 0.0
    for scale in parse_scales(",".join(evaluation.scales)):
        for policy in policies:
            base, rollouts = split_rollouts(str(policy))  # a best-of-K policy costs K rollouts
            kind = REGISTRY.get(base, "learned")  # a word names a heuristic or the planner, a path a policy
            episodes = evaluation.episodes
            if plays_planner_instances(kind, rollouts):
                episodes = min(episodes, evaluation.ortools_episodes or episodes)
            if kind == "planner":
                per_episode = min(scale.n_tasks * evaluation.ortools_solution_limit
                                  * PLANNER_SECONDS_PER_TASK_AND_SOLUTION, evaluation.ortools_time_limit_s)
            else:
                per_episode = rollouts * scale.n_tasks * SECONDS_PER_TASK[kind]
            total += episodes * per_episode
    return total


def evaluation_executor(evaluation, execution, policies: list[str]) -> str:
    """Where the chunks of an evaluation of ``policies`` run: ``evaluation.executor`` (an EvaluationConfig),
    with ``auto`` resolved: ``ray`` when a Ray address is given (``execution.ray_address``, an ExecutionConfig,
    or ``RAY_ADDRESS``) or the estimated work (:func:`estimated_evaluation_work_s`) is at least
    :data:`AUTO_RAY_MIN_WORK_S`, else ``threads`` (in process: no cluster to start)."""
    return _resolved(evaluation, execution, lambda: estimated_evaluation_work_s(evaluation, policies))


def evaluation_jobs_executor(jobs) -> str:
    """Where the chunks of several evaluations (:class:`flows.evaluate.EvaluationJob`, run together) go: as
    :func:`evaluation_executor` for the first job's configuration, ``auto`` judged on the jobs' summed work."""
    first = jobs[0].cfg
    return _resolved(first.evaluation, first.execution,
                     lambda: sum(estimated_evaluation_work_s(job.cfg.evaluation, job.policies) for job in jobs))


def _resolved(evaluation, execution, work_s) -> str:
    if evaluation.executor != "auto":
        return evaluation.executor
    if execution.ray_address or os.environ.get("RAY_ADDRESS"):
        return "ray"
    return "ray" if work_s() >= AUTO_RAY_MIN_WORK_S else "threads"


def on_evaluation_executor(flow, cfg, policies: list[str]):
    """``flow`` (an evaluation flow) with the task runner where ``cfg``'s (a RunConfig's) evaluation of
    ``policies`` runs (:func:`evaluation_executor`)."""
    return with_executor(flow, cfg.execution, evaluation_executor(cfg.evaluation, cfg.execution, policies))


@contextlib.contextmanager
def task_results_in(folder: Path) -> Iterator[None]:
    """Persist cached task results (and their cache keys) under ``folder``, in this process and in every
    worker it starts: a run folder then resumes wherever it is rerun, whatever PREFECT_HOME is. Files in
    ``folder`` that are not codesign's JSON/Parquet records are set aside first (never decoded)."""
    from prefect.settings import PREFECT_LOCAL_STORAGE_PATH, temporary_settings

    from orchestration.task_results import set_aside_foreign_records

    refused = set_aside_foreign_records(folder)
    if refused:
        print(f"warning: {len(refused)} file(s) in {folder} were not written by codesign (a task result must be "
              f"JSON or Parquet) and were moved to {refused[0].parent}; those stages are recomputed", file=sys.stderr)
    name, previous = "PREFECT_LOCAL_STORAGE_PATH", os.environ.get("PREFECT_LOCAL_STORAGE_PATH")
    os.environ[name] = str(folder.resolve())
    try:
        with temporary_settings({PREFECT_LOCAL_STORAGE_PATH: os.environ[name]}):
            yield
    finally:
        if previous is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = previous
