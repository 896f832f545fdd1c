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
