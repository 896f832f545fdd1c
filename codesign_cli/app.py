"""The ``codesign`` executable: the commands in the order ``--help`` lists them, and the exit codes.

Exit codes: 0 done; 2 a usage or configuration error (one line ``error: ...``, nothing created or changed);
1 an unexpected failure (one line naming the log file that holds its traceback; ``CODESIGN_DEBUG=1`` raises it);
130/143/129 an interrupt (SIGINT/SIGTERM/SIGHUP), with every child process stopped and finished work kept.
The modules behind the commands (torch, prefect, ray, ...) are imported only inside them, so that
``codesign --help`` stays fast.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import os
import sys
from pathlib import Path

import typer

from codesign_cli import lab, reproduction, runner, watch
from codesign_core.errors import InputError
from orchestration.interrupts import received_signal

app = typer.Typer(
    name="codesign", help="Co-design of UAV morphology and learned task allocation (talent-infused policy gradient).",
    no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None,
)
lab_app = typer.Typer(
    name="lab", help="Research tools beside a finished run, on the dev split: ablate, nested, compare.",
    no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None,
)

#: the user's path first: reproduce, follow, read; then the single stages; then watching and serving
COMMANDS = (reproduction.run, watch.progress, reproduction.report, reproduction.evaluate, reproduction.train,
            reproduction.pareto, watch.render, watch.ui, watch.serve)
for _command in COMMANDS:
    app.command()(_command)
app.command("config")(watch.show_config)
for _command in (lab.ablate, lab.nested, lab.compare):
    lab_app.command()(_command)
app.add_typer(lab_app)


def main(argv: list[str] | None = None) -> int:
    """Run a command line; returns its exit code. Bad input -> one line and exit code 2; an interrupt -> 130
    (SIGINT), 143 (SIGTERM), 129 (SIGHUP), with every child process stopped and finished work kept."""
    return runner.run_interruptibly(lambda: _dispatch(argv))


def console_main() -> None:
    """The ``codesign`` executable: :func:`main`, its ``error:`` line printed after the exit handlers of the
    libraries (Prefect's, Ray's), which may print on the way out, so that it is the last line."""
    global _error_lines
    _error_lines = []
    atexit.register(_print_error_lines)  # registered first, so it runs last
    sys.exit(main())


#: the ``error:`` lines of the executable, printed at exit (None: printed at once, as for ``main`` in a test)
_error_lines: list[str] | None = None


def _print_error_lines() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    for line in _error_lines or []:
        typer.echo(line, err=True)


def _fail(message: str, code: int) -> int:
    """Report ``error: message``; returns ``code``."""
    line = f"error: {message}"
    if _error_lines is None:
        typer.echo(line, err=True)
    else:
        _error_lines.append(line)
    return code


#: errors of the user's environment about a path the user chose (exit 2) and about the machine (exit 1)
PATH_ERRNOS = (errno.ENAMETOOLONG, errno.EROFS, errno.EACCES, errno.EPERM, errno.ELOOP)
MACHINE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _environment_failure(exc: BaseException) -> tuple[str, int] | None:
    """The message and exit code of a failure of the user's environment (a full disk, a read-only or too long
    path) found in ``exc`` or what caused it; None for anything else."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in PATH_ERRNOS + MACHINE_ERRNOS:
            where = f": {exc.filename}" if exc.filename else ""
            if exc.errno in MACHINE_ERRNOS:
                advice = "free space (or raise the file size limit) and rerun the same command to resume"
                return f"{exc.strerror}{where}; finished results are kept: {advice}", 1
            return f"{exc.strerror}{where}", 2
        exc = exc.__cause__ or exc.__context__
    return None


def _traceback_log(exc: BaseException) -> str:
    """Write ``exc``'s traceback to a new log file in the temporary folder; returns its path (or why not)."""
    import tempfile
    import traceback

    try:
        fd, path = tempfile.mkstemp(prefix="codesign-failure-", suffix=".log")
        with os.fdopen(fd, "w") as log:
            log.write(" ".join(["codesign", *sys.argv[1:]]) + "\n\n")
            traceback.print_exception(exc, file=log)
    except OSError as error:
        return f"not written: {error.strerror or error}"
    return path


#: less room to write than this (free disk, file-size limit), bytes, and a failure names it as a likely cause
LOW_ROOM_BYTES = 64 * 2**20


def _scarce_room() -> str:
    """A note on why a failure may have happened when the command had little room to write: a file-size limit
    (``ulimit -f``) or a nearly full disk under PREFECT_HOME (Prefect's database); "" otherwise."""
    import resource

    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and limit < LOW_ROOM_BYTES:
        return f"; the file-size limit (ulimit -f) is {limit // 1024:,} KiB: Prefect's database may not fit"
    home = Path(os.environ.get("PREFECT_HOME", Path.home() / ".prefect"))
    with contextlib.suppress(OSError):
        probe = home if home.exists() else home.parent
        disk = os.statvfs(probe)
        if disk.f_bavail * disk.f_frsize < LOW_ROOM_BYTES:
            return f"; the disk of {home} is full ({disk.f_bavail * disk.f_frsize // 2**20} MiB free)"
    return ""


def _dispatch(argv: list[str] | None) -> int:
    """Run the command of ``argv``; map bad input (:class:`InputError`) to one ``error:`` line and exit code 2, a
    failure of the environment (:func:`_environment_failure`) to one line and exit code 2 or 1, other failures
    (a ``ValueError`` from inside included) to exit code 1 (re-raised when interrupted or with ``CODESIGN_DEBUG``
    set)."""
    command = typer.main.get_command(app)
    try:
        code = command.main(args=argv, prog_name="codesign", standalone_mode=False)
    except typer.Exit as exc:
        return exc.exit_code
    except InputError as exc:  # UsageError, ConfigError, CorruptFileError, RunFolderError, ServiceError, ...
        return _fail(str(exc), 2)
    except Exception as exc:
        # typer vendors click as the private typer._click: its usage errors are the TyperExceptions of exit code 2
        if isinstance(exc, typer.TyperException) and exc.exit_code == 2:
            return _fail(exc.format_message(), 2)
        if received_signal() is not None or os.environ.get("CODESIGN_DEBUG"):
            raise
        if (failure := _environment_failure(exc)) is not None:
            return _fail(*failure)
        what = f"{type(exc).__name__}: {str(exc).rstrip('.')}{_scarce_room()}"
        return _fail(f"unexpected failure: {what} (the traceback: {_traceback_log(exc)}; CODESIGN_DEBUG=1 raises "
                     "it)", 1)
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    console_main()
