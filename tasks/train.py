"""Prefect task of the training stage (not cached: interrupted training resumes from its checkpoints)."""

from __future__ import annotations

from pathlib import Path

from prefect import get_run_logger, task
from prefect.cache_policies import NO_CACHE
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from codesign_core.config import TrainingConfig
from codesign_core.learning.checkpoint import copy_training as copy_training_folder
from codesign_core.learning.checkpoint import latest_checkpoint
from codesign_core.learning.training import in_process_env, train
from codesign_core.reporting.figures import plot_training_history
from codesign_core.talents.boundary import TalentBoundary


@task(name="train-policy", cache_policy=NO_CACHE)
def train_policy(settings: dict, out_dir: str, boundary_path: str | None, pinned_talents: list[float] | None,
                 seed: int, ray_rollouts: dict | None = None) -> str:
    """Train a co-design (boundary) or fixed-talent (pinned) policy into ``out_dir``; returns the history path."""
    cfg = TrainingConfig.model_validate(settings)
    boundary = TalentBoundary.load(boundary_path) if boundary_path else None
    columns = [TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed:,.0f}/{task.total:,.0f}"),
               TimeElapsedColumn(), TimeRemainingColumn()]
    logger = get_run_logger()
    with Progress(*columns) as progress:
        bar = progress.add_task("training", total=cfg.ppo.total_decisions)
        next_log = [0.0]  # without a terminal (a Ray or pool worker) the bar is silent: log every 10 % instead

        def report(row: dict) -> None:
            status = (f"reward {row['mean_reward']:.2f} completion {row['completion_rate']:.3f} talents "
                      f"R {row['talent_range_km']:.1f} km v {row['talent_speed_kmh']:.1f} km/h "
                      f"C {row['talent_capacity']:.0f}")
            progress.update(bar, completed=row["decisions"], description=status)
            done = row["decisions"] / cfg.ppo.total_decisions
            if not progress.console.is_terminal and done >= next_log[0]:
                logger.info(f"{Path(out_dir).parent.name}/{Path(out_dir).name}: "
                            f"{row['decisions']:,}/{cfg.ppo.total_decisions:,} decisions "
                            f"({100 * min(done, 1):.0f} %), {status}")
                next_log[0] = done + 0.1

        factory = in_process_env
        if ray_rollouts:
            from orchestration.ray_rollouts import ray_env_factory

            factory = ray_env_factory(ray_rollouts["workers"], ray_rollouts.get("ray_address"))
        def report_round(record: dict) -> None:
            logger.info(f"{Path(out_dir).parent.name}/{Path(out_dir).name}: self-improvement round "
                        f"{record['round']}/{cfg.self_improvement.rounds}: greedy completion "
                        f"{record['greedy_completion']:.3f}, best of {record['rollouts']} "
                        f"{record['best_completion']:.3f} on {record['instances']} instances "
                        f"({record['wall_s']:.0f} s)")

        if cfg.imitation.decisions > 0 and latest_checkpoint(Path(out_dir)) is None:  # its warm start logs nothing
            logger.info(f"{Path(out_dir).parent.name}/{Path(out_dir).name}: warm start, cloning "
                        f"{cfg.imitation.decisions:,} decisions of {cfg.imitation.teacher} before PPO")
        history = train(cfg, Path(out_dir), boundary=boundary, pinned_talents=pinned_talents, seed=seed,
                        on_update=report, env_factory=factory, on_round=report_round)
    kind = "co-design" if boundary is not None else f"fixed talents {pinned_talents}"
    plot_training_history(history, Path(out_dir) / "training_history.png", f"Training history ({kind})", boundary)
    return str(Path(out_dir) / "training_history.parquet")


@task(name="copy-training", cache_policy=NO_CACHE)
def copy_training(source: str, target: str) -> bool:
    """A baseline whose team another baseline of its seed already flies: a copy of that finished training
    (:func:`codesign_core.learning.checkpoint.copy_training`)."""
    return copy_training_folder(Path(source), Path(target))
