"""Flow ``evaluate``: policies x scales x episodes on the same instances, chunks in parallel."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from prefect import flow
from prefect.futures import as_completed
from pydantic import BaseModel, ConfigDict
from rich.progress import Progress

from codesign_core.config import RunConfig
from codesign_core.env.instance import episode_seeds
from codesign_core.evaluation.harness import EVALUATION_COLUMNS, chunk_seeds, policy_seed
from codesign_core.evaluation.policies import (
    check_policy_labels,
    plays_planner_instances,
    resolve_policy,
    rollout_suffix,
)
from codesign_core.vocabulary import parse_scales
from tasks.evaluate import evaluate_episodes, write_evaluation_outputs


class EvaluationJob(BaseModel):
    """One evaluation: the configuration it runs under (scales, episodes, OR-Tools budget), the policies
    (words or checkpoint paths), the talents (range km, speed km/h, capacity) the heuristics and OR-Tools
    fly, and the folder its tables go to."""

    model_config = ConfigDict(frozen=True)

    cfg: RunConfig
    policies: list[str]
    talents: list[float]
    out_dir: str


@flow(name="evaluate", log_prints=True)
def evaluate_policies(cfg: RunConfig, policies: list[str], talents: list[float], out_dir: str) -> dict[str, str]:
    """Evaluate ``policies`` into ``out_dir``: heuristics and OR-Tools with ``talents`` (range km, speed
    km/h, capacity), checkpoints (paths) with their own learned or pinned talents. Two policies that would
    share a table label (two training folders of the same name) raise ``ValueError`` before any work."""
    return _evaluate([EvaluationJob(cfg=cfg, policies=policies, talents=talents, out_dir=out_dir)])[0]


@flow(name="evaluate-seeds", log_prints=True)
def evaluate_jobs(jobs: list[EvaluationJob]) -> list[dict[str, str]]:
    """Several evaluations (e.g. every training seed of both cases) as one pool of chunks: every chunk of
    every job is submitted before any result is awaited, so no worker waits for another job's last chunk
    (an OR-Tools chunk at paper size runs for minutes). Returns each job's table paths, in order."""
    return _evaluate(jobs)


def _evaluate(jobs: list[EvaluationJob]) -> list[dict[str, str]]:
    for job in jobs:
        check_policy_labels(job.policies)
    specs = [{p: resolve_policy(p) for p in job.policies} for job in jobs]  # kinds, labels and digests, once
    futures = [_submit_chunks(job, spec) for job, spec in zip(jobs, specs)]
    with Progress(transient=True) as progress:
        policies = sum(len(job.policies) for job in jobs)
        bar = progress.add_task(f"evaluating {policies} policies" + (f" of {len(jobs)} evaluations" if len(jobs) > 1
                                                                      else ""), total=sum(map(len, futures)))
        for _ in as_completed([future for job_futures in futures for future in job_futures]):
            progress.advance(bar)
    return [_write_tables(job, spec, job_futures) for job, spec, job_futures in zip(jobs, specs, futures)]


def playable_policy(policy: str, spec) -> str:
    """``policy`` as a worker plays it: a word as it is, a checkpoint path made absolute (with its ``@``
    suffix), because a Ray worker runs in its own node's working directory, not in the driver's."""
    if not spec.learned:
        return policy
    return str(Path(spec.name).absolute()) + rollout_suffix(spec.rollouts, spec.symmetries)


def _submit_chunks(job: EvaluationJob, specs: dict) -> list:
    """Submit every chunk of ``job`` (scale x chunk x policy) to the flow's task runner; the futures."""
    ev, futures = job.cfg.evaluation, []
    playable = {policy: playable_policy(policy, spec) for policy, spec in specs.items()}
    for scale in parse_scales(",".join(ev.scales)):
        seeds = episode_seeds(job.cfg.seed, scale.n_tasks, ev.episodes, job.cfg.split)
        for k, chunk in enumerate(chunk_seeds(seeds, ev.chunk_size)):
            for policy in job.policies:
                played = chunk  # the planners (OR-Tools, best-of-K) play the first ortools_episodes instances
                spec = specs[policy]
                if plays_planner_instances(spec.kind, spec.rollouts) and ev.ortools_episodes is not None:
                    played = chunk[: max(0, ev.ortools_episodes - k * ev.chunk_size)]
                if played.size == 0:
                    continue
                futures.append(evaluate_episodes.with_options(task_run_name=f"{policy}-{scale.label}-chunk{k}").submit(
                    playable[policy], spec.label, scale.n_tasks, scale.n_uavs, list(job.talents), played.tolist(),
                    policy_seed(job.cfg.seed, scale, k), ev.allow_late_arrivals,
                    ev.ortools_solution_limit, ev.ortools_time_limit_s,
                    specs[policy].fingerprint, EVALUATION_COLUMNS, ev.device))
    return futures


def _write_tables(job: EvaluationJob, specs: dict, futures: list) -> dict[str, str]:
    """``job``'s table from its finished chunks, in the policies' order, written to ``job.out_dir``."""
    table = pd.concat([future.result() for future in futures], ignore_index=True)
    order = {specs[policy].label: i for i, policy in enumerate(job.policies)}
    table = table.sort_values(["n_tasks", "n_uavs", "policy"], kind="stable",
                              key=lambda col: col.map(order) if col.name == "policy" else col).reset_index(drop=True)
    paths = write_evaluation_outputs(table, job.out_dir)
    summary = table.groupby(["n_tasks", "n_uavs", "policy"], sort=False)["completion_rate"].mean()
    for (n_tasks, n_uavs, policy), mean in summary.items():
        print(f"{n_tasks}x{n_uavs} {policy}: mean completion {mean:.3f}")
    return paths
