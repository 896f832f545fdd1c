"""The ``codesign`` commands that watch a run and serve the flows: ``progress`` (how far a run has got),
``render`` (an episode's animation), ``ui`` (a Prefect server), ``serve`` (the deployments), ``config``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from codesign_cli import inputs, runner
from codesign_cli import options as opt
from codesign_cli.options import UsageError
from codesign_core.config import resolve_config
from codesign_core.output_folder import check_out_file
from orchestration.prefect_api import UI_HOST, UI_PORT


def ui(
    host: Annotated[str, typer.Option(
        help="Interface to bind; anything but 127.0.0.1 exposes the UI to the network.")] = UI_HOST,
    port: Annotated[int, typer.Option(min=1, max=65535, help="Port of the UI and API.")] = UI_PORT,
) -> None:
    """Start a Prefect server (UI + API) on the Prefect database of PREFECT_HOME. Stop with Ctrl-C.

    While it runs, every `codesign` command of the same PREFECT_HOME reports to it without further
    setting (it announces itself in PREFECT_HOME/codesign-ui.json) and prints its flow run's link;
    PREFECT_API_URL, when set, still wins. Runs of earlier commands (on temporary servers) show too.
    """
    raise typer.Exit(runner.run_prefect_server(host, port))

def serve(
    runs_root: Annotated[Path, typer.Option(parser=opt.path_argument,
        help="Each deployment writes its run folder under this folder.")] = Path("runs"),
    paper_cron: Annotated[str, typer.Option(help="Cron schedule (UTC) of the paper reproduction.")] = "0 2 * * 0",
) -> None:
    """Serve the reproduction's deployments from this process: smoke-on-demand, quick-on-demand and
    paper-weekly (cron, default Sundays 02:00 UTC). One flow run at a time.

    Needs a Prefect server: `codesign ui` in another shell (found by itself), or PREFECT_API_URL. Trigger
    a run from the UI, or with `PREFECT_API_URL=http://127.0.0.1:4200/api prefect deployment run
    'reproduce-preset/quick-on-demand'` (Prefect's own CLI needs the variable).
    """
    inputs.check_serve_inputs(runs_root, paper_cron)
    runner.serve_deployments(runs_root, paper_cron)

def show_config(preset: opt.PresetOpt = opt.Preset.quick, config: opt.ConfigOpt = None) -> None:
    """Print the resolved configuration (preset <- --config file) as YAML."""
    typer.echo(resolve_config(preset.value, config).to_yaml(), nl=False)

def render(
    policy: Annotated[str, typer.Option(help=(
        "Policy to watch: nearest, edf, feas-rnd, ortools, or a trained folder or checkpoint (it flies its "
        "own talents)."))],
    out: Annotated[Path, typer.Option(parser=opt.path_argument,
                                      help="Animation file: .gif (Pillow) or .mp4 (needs imageio-ffmpeg).")],
    talents: Annotated[str | None, typer.Option(help=(
        "Team talents for a built-in policy, fixed:RANGE_KM,SPEED_KMH,CAPACITY (e.g. fixed:9.4,33,3)."))] = None,
    scales: Annotated[str, typer.Option(help="The episode's scale, one TASKSxUAVS (e.g. 100x10).")] = "50x5",
    seed: opt.SeedOpt = None,
    versus: Annotated[str | None, typer.Option(help=(
        "A second policy flown on the same instance, drawn side by side (e.g. nearest)."))] = None,
    fps: Annotated[float, typer.Option(min=0.1, max=60.0, help="Frames per second of the animation.")] = 15.0,
    frames: Annotated[int, typer.Option(min=20, max=2000, help="Frames, evenly spaced in episode time.")] = 150,
    force: opt.ForceOpt = False,
) -> None:
    """Animate one episode (docs/render.md): tasks by state with their deadlines, UAVs flying their legs
    with remaining range and load, recharging at the depot, the clock and the running completion rate. The
    episode is the first dev-split evaluation instance of a run with master seed --seed at that scale."""
    from codesign_core.reporting.render import render_episode, render_side_by_side

    if "," in scales:
        raise UsageError(f"--scales {scales}: render animates one episode; name one scale")
    seed = resolve_config("quick").seed if seed is None else seed
    check_out_file(out)
    if out.exists() and not force:
        raise UsageError(f"{out} exists; use another --out, or --force to replace it")
    if versus is None:
        written = render_episode(policy, talents, scales, seed, out, fps=fps, n_frames=frames)
    else:
        written = render_side_by_side(policy, versus, talents, scales, seed, out, fps=fps, n_frames=frames)
    typer.echo(f"animation in {written}")


def progress(run_dir: Annotated[Path, typer.Argument(parser=opt.path_argument,
        help="The folder of `codesign run`, `train`, `ablate` (RUN/ablations) or `nested` (RUN/nested), finished "
             "or not.", show_default=False)]) -> None:
    """How far a run has got, from its files alone (it may be running): per case, training seed and policy,
    its PPO updates and self-improvement rounds against the budget, the team it flies, its wall time and
    its last round's completion; the baselines not yet picked; whether the evaluation and the report are
    written. Given the folder of `codesign train`, `ablate` or `nested`, the same for the trainings it plans
    (per variant and seed, or per candidate). Reads nothing but the folder's files and writes nothing."""
    from codesign_core.run_progress import (
        TrainingFolderProgress,
        folder_progress,
        progress_lines,
        training_folder_lines,
    )

    if not run_dir.is_dir():
        raise UsageError(f"{run_dir} is not a folder")
    progress = folder_progress(run_dir)
    lines = (training_folder_lines(progress) if isinstance(progress, TrainingFolderProgress)
             else progress_lines(progress))
    for line in lines:
        typer.echo(line)
