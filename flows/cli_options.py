"""The choices and options the ``codesign`` commands share, and the error that reports bad input.

Light on purpose: importing it costs no more than typer, so ``codesign --help`` stays fast.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer


class Preset(str, Enum):
    smoke = "smoke"
    quick = "quick"
    paper = "paper"


class Case(str, Enum):
    mrta = "mrta"
    srta = "srta"


class Executor(str, Enum):
    threads = "threads"
    processes = "processes"
    ray = "ray"


class Rollout(str, Enum):
    inprocess = "inprocess"
    ray = "ray"


class UsageError(ValueError):
    """Bad command-line input (exit code 2)."""


PresetOpt = Annotated[Preset, typer.Option(
    help="Budget preset: smoke (every stage, tiny), quick (the paper's effect, under an hour on 2 cores), paper.")]
ConfigOpt = Annotated[
    Path | None, typer.Option("--config", help="YAML file overriding the preset (see `codesign config`).")
]
SeedOpt = Annotated[int | None, typer.Option(help="Master seed; every stage derives its seeds from it.")]
ExecutorOpt = Annotated[
    Executor | None,
    typer.Option(help="Where parallel tasks run: threads (default, fastest on small machines), processes, ray."),
]
WorkersOpt = Annotated[int | None, typer.Option(help="Parallel workers (default: CPU count).")]
RayOpt = Annotated[str | None, typer.Option(help="Address of an existing Ray cluster (with --executor ray).")]
RunDirOpt = Annotated[Path, typer.Option("--run", help="A finished run folder (from `codesign run`).")]
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="OUT holds this command's results of another configuration: remove them (only what "
                    "codesign wrote there) and start over.")]
