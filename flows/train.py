"""Flow ``train``: talent boundary (computed or reused) -> talent-infused PPO, or fixed-talent PPO."""

from __future__ import annotations

from pathlib import Path

from prefect import flow

from codesign_core.config import RunConfig
from flows.pareto import talent_pareto
from tasks.train import train_policy


@flow(name="train", log_prints=True)
def train_flow(cfg: RunConfig, out_dir: str, boundary_path: str | None = None,
               pinned_talents: list[float] | None = None, ray_rollouts: dict | None = None) -> str:
    """Train into ``out_dir``. Co-design needs a boundary: ``boundary_path``, or the one in
    ``out_dir/boundary/`` from an earlier run, or a fresh talent-Pareto stage (MRTA) written there.
    ``ray_rollouts`` = {"workers", "ray_address"} puts the episodes on Ray actors."""
    if pinned_talents is None and boundary_path is None:
        folder = Path(out_dir) / "boundary"
        if not (folder / "boundary.json").is_file():
            talent_pareto(cfg, "mrta", str(folder))
        boundary_path = str(folder / "boundary.json")
    return train_policy(cfg.training.model_dump(mode="json"), out_dir, boundary_path, pinned_talents, cfg.seed,
                        ray_rollouts)

