"""The choices and options the ``codesign`` commands share, and the error that reports bad input.

Light on purpose: importing it costs no more than typer, so ``codesign --help`` stays fast.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from codesign_core.errors import InputError
from orchestration.executors import AUTO_RAY_MIN_WORK_S


class Preset(str, Enum):
    smoke = "smoke"
    quick = "quick"
    standard = "standard"
    paper = "paper"


class Case(str, Enum):
    mrta = "mrta"
    srta = "srta"


class Executor(str, Enum):
    threads = "threads"
    processes = "processes"
    ray = "ray"


class EvaluationExecutor(str, Enum):
    """Where an evaluation's chunks run: ``auto`` picks threads or ray
    (``orchestration.executors.evaluation_executor``)."""

    auto = "auto"
    threads = "threads"
    processes = "processes"
    ray = "ray"


class Device(str, Enum):
    """Where the network runs (``codesign_core.policy.device``)."""

    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


class Rollout(str, Enum):
    inprocess = "inprocess"
    ray = "ray"


class UsageError(InputError):
    """Bad command-line input (exit code 2)."""


def path_argument(value: str | Path) -> Path:
    """A path given on the command line; an empty one (what an unset shell variable gives) is refused, never
    taken as the current folder. The ``parser`` of every path option and argument."""
    if isinstance(value, Path):
        return value
    if value == "":
        raise typer.BadParameter("is empty (an unset shell variable?); name a path")
    return Path(value)


def choice(option: Enum | None) -> str | None:
    """An enum option's value, None when it was not given (a config override of None keeps the config's)."""
    return None if option is None else option.value


PresetOpt = Annotated[Preset, typer.Option(
    help="Budget preset: smoke (every stage, tiny, minutes), quick (the paper's comparison over 3 training seeds in "
         "under 2 h on 2 cores, set-up included), standard (the same at the budgets its levers were chosen at, "
         "several hours), paper (the paper's budgets).")]
ConfigOpt = Annotated[
    Path | None, typer.Option("--config", parser=path_argument,
                              help="YAML file overriding the preset (see `codesign config`).")
]
class Split(str, Enum):
    dev = "dev"
    test = "test"


SPLIT_HELP = ("Which held-out instances to play: dev (for every choice: tuning, ablations, comparisons) or test "
              "(for the claim a report makes, and nothing else). The two never share an instance, nor an instance "
              "with training.")
SeedOpt = Annotated[int | None, typer.Option(min=0, max=2**32 - 1, help=(
    "Master seed; every stage derives its seeds from it (default: the configuration's seed, 0)."))]
ExecutorOpt = Annotated[
    Executor | None,
    typer.Option(help="Where parallel tasks run: threads (default, fastest on small machines), processes, ray."),
]
EvaluationExecutorOpt = Annotated[EvaluationExecutor | None, typer.Option(
    "--executor", help=(
        "Where the chunks of episodes run: auto (the default of evaluation.executor), threads, processes, ray. auto "
        "runs them in this process (threads) when the evaluation's estimated work (episodes x tasks x a cost per task "
        f"of each policy's kind) is under {AUTO_RAY_MIN_WORK_S:.0f} s of one core, and on Ray when it is larger or a "
        "Ray address is given (--ray-address, execution.ray_address, RAY_ADDRESS): a local Ray cluster takes 10-15 s "
        "to start on 2 cores, more than a small evaluation takes."))]
DeviceOpt = Annotated[Device | None, typer.Option(
    "--device", help=(
        "Where the network trains and infers: auto (the default: CUDA when PyTorch sees a GPU, else the CPU), "
        "cpu, cuda (refused with exit code 2 on a machine without CUDA). The environment stays on the CPU."))]
WorkersOpt = Annotated[int | None, typer.Option(min=1, help="Parallel workers (default: the CPU count).")]
RayOpt = Annotated[str | None, typer.Option(help="Address of an existing Ray cluster (with --executor ray).")]
RunDirArg = Annotated[Path, typer.Argument(parser=path_argument, show_default=False,
                                           help="A finished run folder (from `codesign run`).")]
ForceOpt = Annotated[bool, typer.Option(
    "--force", help="Start over: remove what an earlier codesign command wrote at OUT (only that) first. Without it, "
                    "an OUT of other inputs (or an existing animation file) is refused, and a folder of the same "
                    "inputs resumes.")]
