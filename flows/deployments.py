"""The reproduction's Prefect deployments, served from one process by ``codesign serve``.

The same three deployments are declared for workers in ``deployments/prefect.yaml``:
``smoke-on-demand`` (a few minutes; checks a set-up), ``quick-on-demand`` and ``paper-weekly`` (the paper's
budget, Sundays 02:00 UTC). Each writes into its own run folder under the runs root; reruns resume.
"""

from __future__ import annotations

from pathlib import Path

from flows.reproduce import reproduce_preset

#: flow name / deployment name, as ``prefect deployment run`` expects it
FLOW_NAME = "reproduce-preset"
PAPER_CRON = "0 2 * * 0"  # Sundays 02:00 UTC
DEPLOYMENTS = {
    "smoke-on-demand": ("smoke", None, "Every stage at tiny budgets (a few minutes): checks the set-up."),
    "quick-on-demand": ("quick", None, "Shows the paper's effect in about 4 hours on 2 cores."),
    "paper-weekly": ("paper", PAPER_CRON, "The paper's budgets, every Sunday 02:00 UTC."),
}


def reproduction_deployments(runs_root: Path, paper_cron: str = PAPER_CRON) -> list:
    """RunnerDeployments of :data:`DEPLOYMENTS`, writing to ``runs_root/<deployment name>``."""
    deployments = []
    for name, (preset, cron, description) in DEPLOYMENTS.items():
        deployments.append(reproduce_preset.to_deployment(
            name=name, cron=paper_cron if cron else None, description=description, tags=["codesign", preset],
            parameters={"preset": preset, "out_dir": str(Path(runs_root).resolve() / name)},
            concurrency_limit=1))
    return deployments
