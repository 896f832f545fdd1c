"""Flow ``evaluate``: policies x scales x episodes on the same instances, chunks in parallel."""

from __future__ import annotations

import pandas as pd
from prefect import flow
from prefect.futures import as_completed
from rich.progress import Progress

from codesign_core.config import RunConfig
from codesign_core.env.instance import episode_seeds
from codesign_core.evaluation.harness import EVALUATION_COLUMNS, chunk_seeds, policy_seed
from codesign_core.evaluation.policies import check_policy_labels, resolve_policy
from codesign_core.vocabulary import parse_scales
from tasks.evaluate import evaluate_episodes, write_evaluation_outputs


@flow(name="evaluate", log_prints=True)
def evaluate_policies(cfg: RunConfig, policies: list[str], talents: list[float], out_dir: str) -> dict[str, str]:
    """Evaluate ``policies`` into ``out_dir``: heuristics and OR-Tools with ``talents`` (range km, speed
    km/h, capacity), checkpoints (paths) with their own learned or pinned talents. Two policies that would
    share a table label (two training folders of the same name) raise ``ValueError`` before any work."""
    check_policy_labels(policies)
    ev = cfg.evaluation
    specs = {p: resolve_policy(p) for p in policies}  # the kinds, labels and checkpoint digests, once
    futures = []
    for scale in parse_scales(",".join(ev.scales)):
        seeds = episode_seeds(cfg.seed, scale.n_tasks, ev.episodes)
        for k, chunk in enumerate(chunk_seeds(seeds, ev.chunk_size)):
            for policy in policies:
                played = chunk  # OR-Tools may play only the first ortools_episodes instances of a scale
                if specs[policy].kind == "planner" and ev.ortools_episodes is not None:
                    played = chunk[: max(0, ev.ortools_episodes - k * ev.chunk_size)]
                if played.size == 0:
                    continue
                futures.append(evaluate_episodes.with_options(task_run_name=f"{policy}-{scale.label}-chunk{k}").submit(
                    policy, scale.n_tasks, scale.n_uavs, list(talents), played.tolist(),
                    policy_seed(cfg.seed, scale, k), ev.allow_late_arrivals,
                    ev.ortools_solution_limit, ev.ortools_time_limit_s,
                    specs[policy].fingerprint, EVALUATION_COLUMNS, ev.device))
    with Progress(transient=True) as progress:
        bar = progress.add_task(f"evaluating {len(policies)} policies", total=len(futures))
        for _ in as_completed(futures):
            progress.advance(bar)
    table = pd.concat([future.result() for future in futures], ignore_index=True)
    order = {specs[policy].label: i for i, policy in enumerate(policies)}
    table = table.sort_values(["n_tasks", "n_uavs", "policy"], kind="stable",
                              key=lambda col: col.map(order) if col.name == "policy" else col).reset_index(drop=True)
    paths = write_evaluation_outputs(table, out_dir)
    summary = table.groupby(["n_tasks", "n_uavs", "policy"], sort=False)["completion_rate"].mean()
    for (n_tasks, n_uavs, policy), mean in summary.items():
        print(f"{n_tasks}x{n_uavs} {policy}: mean completion {mean:.3f}")
    return paths
