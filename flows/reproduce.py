"""Flow ``reproduce``: the paper's pipeline (Fig. 1) for both cases, as far as it is built.

Stages today: talent Pareto + boundary model for the multi-robot (MRTA) and single-robot (SRTA) cases.
Later stages (talent-infused PPO, baselines, evaluation, PSO finalization, report) plug in here.
"""

from __future__ import annotations

from pathlib import Path

from prefect import flow

from codesign_core.config import CASES, RunConfig
from flows.executors import with_executor
from flows.pareto import talent_pareto


@flow(name="reproduce", log_prints=True)
def reproduce(config: dict, out_dir: str) -> dict[str, dict[str, str]]:
    """Run every implemented stage for both cases into ``out_dir/<case>/``; returns the written paths."""
    pareto_flow = with_executor(talent_pareto, RunConfig.model_validate(config).execution)
    return {case: pareto_flow(config, case, str(Path(out_dir) / case)) for case in CASES}


@flow(name="reproduce-preset", log_prints=True)
def reproduce_preset(preset: str = "quick", out_dir: str = "runs/scheduled", seed: int = 0) -> dict[str, dict[str, str]]:
    """Deployment entry point: resolve a shipped preset, write its configuration, run :func:`reproduce`."""
    from codesign_core.config import resolve_config
    from codesign_core.io import atomic_write_text

    cfg = resolve_config(preset, overrides={"seed": seed})
    atomic_write_text(Path(out_dir) / "config.yaml", cfg.to_yaml())
    return reproduce(cfg.model_dump(mode="json"), out_dir)
