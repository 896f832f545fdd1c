"""Prefect task of the report stage: build the report files and publish them as Prefect artifacts."""

from __future__ import annotations

from pathlib import Path

from prefect import task
from prefect.artifacts import create_markdown_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE

from codesign_core.reporting.report import write_report
from codesign_core.reporting.run_results import load_run
from codesign_core.reporting.tables import completion_table, cost_table
from tasks.unchanged_outputs import outputs_are_current, outputs_key, record_outputs

#: Prefect artifact keys (lowercase letters, digits and dashes only)
REPORT_ARTIFACT = "codesign-report"


@task(name="render-episode", cache_policy=NO_CACHE)
def render_case_episode(policy_dir: str, scale: str, seed: int, frames: int, out: str) -> str:
    """The report's animation of one case: the trained policy of ``policy_dir`` and nearest-feasible
    flying its talents, side by side on the first evaluation instance of ``seed`` at ``scale``."""
    from codesign_core.learning.trained_policy import checkpoint_fingerprint
    from codesign_core.reporting.render import render_side_by_side

    gif = Path(out)
    key = outputs_key(checkpoint_fingerprint(policy_dir), scale, seed, frames, gif.name)
    if not outputs_are_current(gif.parent, gif.stem, key):  # a rerun of a finished run does not redraw it
        render_side_by_side(policy_dir, "nearest", None, scale, seed, out, n_frames=frames)
        record_outputs(gif.parent, gif.stem, key, [gif])
    return str(gif)


@task(name="build-report", cache_policy=NO_CACHE)
def report(run_dir: str) -> dict[str, str]:
    """Figures, report.md and report.html of the run; the report and its tables as artifacts."""
    run = load_run(Path(run_dir))
    paths = write_report(run)
    description = f"co-design reproduction report of {run_dir}"
    create_markdown_artifact(key=REPORT_ARTIFACT, markdown=paths["report_md"].read_text(), description=description)
    for case in run.cases:
        table = completion_table(run.evaluation, case)
        create_table_artifact(key=f"completion-{case}", table=_records(table),
                              description=f"{case.upper()} completion rates per scale and policy ({run_dir})")
        designs = run.morphology[run.morphology["case"] == case]
        create_table_artifact(key=f"designs-{case}", table=_records(designs),
                              description=f"{case.upper()} talents and PSO morphology per policy ({run_dir})")
    create_table_artifact(key="compute-costs", table=_records(cost_table(run.costs, run.histories, run.folder)),
                          description=f"wall time per stage ({run_dir})")
    return {name: str(path) for name, path in paths.items()}


def _records(frame) -> list[dict]:
    """JSON-safe rows (numpy scalars -> Python numbers) for a table artifact."""
    return [{key: (value.item() if hasattr(value, "item") else value) for key, value in row.items()}
            for row in frame.to_dict("records")]
