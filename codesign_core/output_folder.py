"""Output folders: which command owns a folder, one writer at a time, nothing overwritten that is not ours.

Every writing command (``run``, ``pareto``, ``train``, ``evaluate``, ``nested``, ``ablate``, ``report``) works
in one output folder and claims it first (:func:`claim_folder`):

* **Ownership.** A folder a command creates gets a marker file, :data:`MARKER`, naming the command and
  the arguments that define its experiment beyond the configuration (the case of ``pareto``, the pinned
  talents of ``train``, the policies of ``evaluate``, ...). A command works only in a new or empty folder,
  or in a folder whose marker names the same command. A folder holding anything codesign did not write,
  or the outputs of another command, is refused; so is a folder inside another command's folder (a
  ``pareto --out`` into a run's ``mrta/`` would replace the front under trained policies).
* **Same experiment, or refused.** In its own folder, a command resumes only with the same configuration
  (see :func:`codesign_core.run_folder.check_run_folder`) and the same arguments.
* **What it wrote.** The folder's manifest, :data:`MANIFEST`, lists every file the command wrote there: each
  command adds, when it ends, the files of its outputs (:data:`OUTPUTS`) it created or changed since it
  started; a command that died (SIGKILL, power loss) is accounted for by the next one. ``--force`` removes
  exactly the listed files (and the folders they leave empty), says which files it left, and never applies
  to a folder codesign did not make: a user's notes inside ``RUN/mrta/`` stay.
* **One writer.** The claim holds an exclusive ``flock`` on :data:`LOCK` while the command runs. A second
  writer is refused with the holder's process id and command line. The kernel releases the lock when
  its process ends, however it ends (SIGKILL included), so a stale lock file never blocks anyone.

Folders written before markers existed (a valid ``config.yaml`` and nothing but the command's outputs)
are adopted as they are.
"""

from __future__ import annotations

import contextlib
import fcntl
import fnmatch
import json
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from codesign_core.config import RunConfig
from codesign_core.io import atomic_write_text, read_json_file
from codesign_core.learning.checkpoint import IMITATION_RECORD, SELF_IMPROVEMENT_RECORD, TRAINING_STARTED
from codesign_core.run_folder import RUN_OUTPUTS, TASK_RESULTS, RunFolderError, check_run_folder, saved_config

#: the marker naming the command that owns a folder (JSON)
MARKER = ".codesign-folder.json"
#: the lock file a running command holds (``flock``; its content names the holder)
LOCK = ".codesign.lock"
#: the files the owning command wrote into the folder (JSON: their paths relative to it)
MANIFEST = ".codesign-manifest.json"
#: how far before a command's start a file's modification time may lie and still count as written by it
#: (file systems keep times at up to 2 s resolution)
MTIME_SLACK_NS = 2_000_000_000
MARKER_VERSION = 1
#: what each command writes into its folder (``fnmatch`` patterns of top-level entries)
OUTPUTS: dict[str, tuple[str, ...]] = {
    "run": (*RUN_OUTPUTS, "nested", "ablations", "ablations-*"),
    "pareto": ("pareto.parquet", "boundary.json", "pareto_front.png", ".pareto.outputs.json", "config.yaml"),
    "train": ("training_history.parquet", "training_history.png", "checkpoints", "tensorboard", "boundary",
              IMITATION_RECORD, SELF_IMPROVEMENT_RECORD, TRAINING_STARTED, "kept_rollouts", "config.yaml"),
    "evaluate": ("evaluation.parquet", "evaluation_timing.parquet", "evaluation_summary.parquet",
                 "completion_*.png", ".evaluation.outputs.json", "config.yaml"),
    "nested": ("candidate-*", "evaluation", "nested.parquet", "summary.json", "config.yaml"),
    # the variant folders are the names of codesign_core.learning.ablation.VARIANTS (tests/test_ablation.py checks)
    "ablate": ("default", "paper-network", "talent-logprob-every-decision", "gae-*", "reward-per-success",
               "imitation-*", "target-kl-*", "self-improvement*", "no-self-improvement", "no-warm-start",
               "front-envelope*", "front-reach", "no-front-reach", "talent-search", "no-talent-search", "capacity-*",
               "no-capacity-lighter", "rounds-*", "peer-lead", "no-peer-lead", "task-density", "peer-race", "encoder-*",
               "search-all-instances", "rollouts-*", "evaluation",
               "ablations.parquet", "summary.json", "config.yaml"),
}
#: every command keeps its cached task results in its own folder, foreign records set aside beside them
OUTPUTS = {command: tuple(dict.fromkeys((*patterns, TASK_RESULTS, f"{TASK_RESULTS}-refused")))
           for command, patterns in OUTPUTS.items()}
#: entries of any codesign folder that are bookkeeping, not outputs (``.NAME.*.tmp``: an atomic write cut short)
BOOKKEEPING: tuple[str, ...] = (MARKER, LOCK, MANIFEST, ".*.tmp", ".codesign-probe-*")
#: the runs' optional control trainings (``baseline-same-talents``, ``baseline-sequential``): a run may gain or
#: drop them
CONTROL_SETTINGS: tuple[str, ...] = ("mrta.same_talents_baseline", "srta.same_talents_baseline",
                                     "mrta.sequential_baseline", "srta.sequential_baseline")
#: settings a command may change on resume without changing what it computes so far: budgets a training
#: may raise, and the controls a run may add (their trainings come on top of the others)
EXTENSIBLE: dict[str, tuple[str, ...]] = {"train": ("training.ppo.total_decisions", "training.self_improvement.rounds"),
                                          "run": CONTROL_SETTINGS}
#: configuration sections a command does not read, so they may differ on resume (a preset's evaluation
#: settings changed after a training started do not refuse the training's folder)
UNREAD: dict[str, tuple[str, ...]] = {"train": ("evaluation", "cases", *CONTROL_SETTINGS),
                                      "pareto": ("evaluation", "training", "cases", *CONTROL_SETTINGS)}
#: list arguments a command may extend on a rerun (the old entries kept): ``ablate --variants`` adds
#: variants to an ablation, reusing the trainings it has
EXTENSIBLE_ARGUMENTS: dict[str, tuple[str, ...]] = {"ablate": ("variants",)}


class FolderInUseError(RunFolderError):
    """Another codesign process is writing the folder."""


def _matches(name: str, patterns: tuple[str, ...]) -> bool:
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns)


def _listing(names: list[str], limit: int = 3) -> str:
    shown = ", ".join(sorted(names)[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder`` (None: no marker). A marker that is not codesign's raises RunFolderError."""
    path = Path(folder) / MARKER
    if not path.exists() and not path.is_symlink():
        return None
    try:  # a regular file of bounded size only (a FIFO planted as the marker must not block)
        data = read_json_file(path, "marker", error=RunFolderError)
        if (not isinstance(data, dict) or data.get("command") not in OUTPUTS
                or not isinstance(data.get("arguments"), dict)):
            raise ValueError
    except ValueError:
        raise RunFolderError(f"{path} is unreadable or not a codesign marker; use another --out") from None
    return data


def owning_folder(path: Path) -> Path | None:
    """The nearest folder above ``path`` (not ``path`` itself) that a codesign command owns, or None."""
    for parent in Path(os.path.abspath(path)).parents:
        if (parent / MARKER).is_file():
            return parent
    return None


#: the longest file name and path the file system takes, bytes (Linux: 255 and 4096, the terminating NUL included)
NAME_MAX, PATH_MAX = 255, 4096


def check_path_length(path: Path, option: str = "--out") -> None:
    """Refuse a path with a name longer than :data:`NAME_MAX` bytes, or longer than :data:`PATH_MAX` in all
    (where the system would answer "File name too long")."""
    whole = os.fsencode(os.path.abspath(path))
    if len(whole) >= PATH_MAX:
        raise RunFolderError(f"{option} is {len(whole):,} bytes long as an absolute path, more than the "
                             f"{PATH_MAX - 1:,} a path may have")
    for part in Path(path).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise RunFolderError(f"{option} holds a name of {len(os.fsencode(part)):,} bytes ('{part[:24]}...'), more "
                                 f"than the {NAME_MAX} a file name may have")


def check_out_path(out: Path, option: str = "--out") -> bool:
    """Refuse an output path that cannot be a folder of results; returns whether it must be created.

    Creates nothing: a write probe (a temporary folder, removed at once) checks that the place is
    writable, because ``os.access`` says yes to root even where writes fail.
    """
    if str(out) == "":
        raise RunFolderError(f"{option} is empty; name a folder")
    check_path_length(out, option)
    if out.is_symlink() and not out.exists():
        raise RunFolderError(f"{option} {out} is a dangling symlink or a symlink loop")
    if out.exists():
        if not out.is_dir():
            raise RunFolderError(f"{option} {out} exists and is not a folder")
        probe_parent, created = out, False
    else:
        ancestor = out.parent
        while not ancestor.exists():
            if ancestor.is_symlink():
                raise RunFolderError(f"{option} {out} lies under {ancestor}, a dangling symlink or a symlink loop")
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise RunFolderError(f"{option} {out} lies under {ancestor}, which is a file")
        probe_parent, created = ancestor, True
    try:
        tempfile.TemporaryDirectory(dir=probe_parent, prefix=".codesign-probe-").cleanup()
    except OSError as exc:
        raise RunFolderError(f"{option} {out} is not writable ({exc.strerror or exc})") from None
    return created


def check_out_file(out: Path, option: str = "--out") -> None:
    """Refuse an output file's path (``render --out``): a folder, a place inside a folder a codesign command
    owns (its outputs are that command's alone), or a folder that cannot be written (``/proc``, read-only)."""
    out = Path(out)
    check_path_length(out, option)
    if out.is_dir():
        raise RunFolderError(f"{option} {out} is a folder; name a file")
    if (owner := owning_folder(out)) is not None:
        raise RunFolderError(f"{option} {out} lies inside {owner}, the folder of `codesign "
                             f"{(read_marker(owner) or {}).get('command', '?')}`; write it outside that folder")
    check_out_path(out.parent, option)


@contextlib.contextmanager
def folder_lock(folder: Path, command_line: str | None = None) -> Iterator[None]:
    """Hold the exclusive writer lock of ``folder`` (an existing folder) while the block runs."""
    path = Path(folder) / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    except OSError as exc:
        raise RunFolderError(f"cannot lock {folder} ({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderInUseError(f"{folder} is being written by another codesign process "
                                   f"({_holder(fd)}); wait for it or use another --out") from None
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.strftime("%Y-%m-%d %H:%M:%S"),
                  "command": command_line or " ".join(["codesign", *sys.argv[1:]])}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


def active_writer(folder: Path) -> str | None:
    """Who writes ``folder`` now, read from its lock file without taking the lock (a reader must never make a
    starting writer fail): the holder's pid, host, start and command when that process still lives on this
    host, or when it ran on another host (its liveness cannot be checked from here); None when no codesign
    command ever wrote the folder or the one that did has ended."""
    try:
        data = json.loads((Path(folder) / LOCK).read_text() or "{}")
        pid, host = int(data["pid"]), str(data["host"])
        since, command = str(data["since"]), str(data["command"])[:120]
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return None
    if host == socket.gethostname():
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:  # alive, another user's
            pass
        return f"pid {pid} since {since}: {command}"
    return f"pid {pid} on {host} since {since} (another host: not checked): {command}"


def _holder(fd: int) -> str:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        return f"pid {int(data['pid'])} on {data['host']} since {data['since']}: {str(data['command'])[:120]}"
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, OSError):
        return "holder unknown"


def _output_files(folder: Path, command: str, since_ns: int | None = None) -> list[str]:
    """The files (and symlinks) inside ``folder``'s entries that match ``command``'s :data:`OUTPUTS`, as paths
    relative to ``folder``; only those modified at or after ``since_ns`` (ns since the epoch) when given. A
    sub-folder another command owns (its own :data:`MARKER`) is that command's and left out."""
    folder = Path(folder)
    found = []

    def consider(path: Path) -> None:
        if since_ns is None or path.lstat().st_mtime_ns >= since_ns - MTIME_SLACK_NS:
            found.append(path.relative_to(folder).as_posix())

    for entry in sorted(folder.iterdir()):
        if not _matches(entry.name, OUTPUTS[command]) or _matches(entry.name, BOOKKEEPING):
            continue
        if not entry.is_dir() or entry.is_symlink():
            consider(entry)
            continue
        for root, dirs, files in os.walk(entry):
            here = Path(root)
            if (here / MARKER).is_file():  # another command's folder (a run's nested/): its own manifest
                dirs[:] = []
                continue
            for name in files + [d for d in dirs if (here / d).is_symlink()]:
                consider(here / name)
    return found


def _read_manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of ``folder`` (None: none, or unreadable)."""
    try:
        data = read_json_file(Path(folder) / MANIFEST, "manifest", error=RunFolderError)
        files, since = data["files"], data.get("open_since_ns")
        if not (isinstance(files, list) and all(isinstance(f, str) for f in files)
                and (since is None or isinstance(since, int))):
            raise TypeError
    except (RunFolderError, KeyError, TypeError):
        return None
    return {"files": files, "open_since_ns": since}


def _write_manifest(folder: Path, files: set[str], open_since_ns: int | None) -> None:
    atomic_write_text(Path(folder) / MANIFEST, json.dumps({"version": MARKER_VERSION, "files": sorted(files),
                                                           "open_since_ns": open_since_ns}, indent=1))


def written_files(folder: Path, command: str) -> set[str]:
    """What ``command`` wrote into ``folder`` by its manifest, with the files of a command that died before it
    could list them (modified since it started). A folder without a manifest (made before manifests
    existed) counts every file of the command's outputs as its own."""
    manifest = _read_manifest(folder)
    if manifest is None:
        return set(_output_files(folder, command))
    files = set(manifest["files"])
    if manifest["open_since_ns"] is not None:
        files |= set(_output_files(folder, command, manifest["open_since_ns"]))
    return files


def _inside_outputs(folder: Path, relative: str, command: str) -> bool:
    """Whether ``relative`` (a manifest entry) names a path inside one of ``command``'s outputs in ``folder``."""
    parts = Path(relative).parts
    return (bool(parts) and not Path(relative).is_absolute() and ".." not in parts
            and _matches(parts[0], OUTPUTS[command]) and not _matches(parts[0], BOOKKEEPING))


def discard_outputs(folder: Path, command: str) -> tuple[list[Path], list[Path]]:
    """Remove the files ``command`` wrote into ``folder`` (:func:`written_files`), its cached task results
    (:data:`~codesign_core.run_folder.TASK_RESULTS`, all of them: nested commands add to a run's), the folders
    of commands nested in its outputs (a run's ``nested/``), each by its own manifest, and the folders left
    empty.
    Returns (the removed files, the files left: inside the outputs, but not written by codesign)."""
    folder = Path(folder)
    removed = []
    for store in (folder / TASK_RESULTS, folder / f"{TASK_RESULTS}-refused"):  # Prefect's cache: codesign's alone
        if store.is_dir() and not store.is_symlink():  # (a nested command adds to a run's, after the run's manifest)
            removed += [path for path in sorted(store.rglob("*")) if path.is_file()]
            shutil.rmtree(store)
    for relative in sorted(written_files(folder, command)):
        path = folder / relative
        if _inside_outputs(folder, relative, command) and (path.is_symlink() or path.is_file()):
            path.unlink()
            removed.append(path)
    entries = [p for p in sorted(folder.iterdir()) if _matches(p.name, OUTPUTS[command])
               and not _matches(p.name, BOOKKEEPING)]
    folders = [p for p in entries if p.is_dir() and not p.is_symlink()]
    for entry in folders:
        for root, dirs, _ in os.walk(entry):
            here = Path(root)
            if (owner := _nested_marker(here)) is not None:
                dirs[:] = []
                removed += discard_outputs(here, owner)[0]
                if all(_matches(p.name, BOOKKEEPING) for p in here.iterdir()):  # nothing of a user's is left
                    for name in (MARKER, LOCK, MANIFEST):
                        (here / name).unlink(missing_ok=True)
    left = [p for p in entries if p not in folders and (p.exists() or p.is_symlink())]
    for entry in folders:
        for root, dirs, files in os.walk(entry, topdown=False):
            here = Path(root)
            left += [here / name for name in files + [d for d in dirs if (here / d).is_symlink()]
                     if not _matches(name, BOOKKEEPING)]
            with contextlib.suppress(OSError):
                here.rmdir()  # only an empty folder
    return removed, sorted(left)


def _nested_marker(folder: Path) -> str | None:
    """The command owning ``folder`` when ``folder`` is a codesign folder of its own, else None."""
    try:
        marker = read_marker(folder)
    except RunFolderError:
        return None
    return None if marker is None else marker["command"]


def remove_if_without_results(folder: Path) -> bool:
    """Remove ``folder`` if it holds nothing but bookkeeping and ``config.yaml`` (a command that failed
    before its first result); returns whether it was removed."""
    folder = Path(folder)
    if any(not _matches(p.name, (*BOOKKEEPING, "config.yaml")) for p in folder.iterdir()):
        return False
    shutil.rmtree(folder, ignore_errors=True)
    return True


def _differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    return [key for key in dict.fromkeys([*old, *new]) if old.get(key) != new.get(key)]


def _check_contents(folder: Path, command: str, config: RunConfig, arguments: dict[str, Any], force: bool) -> bool:
    """Refuse ``folder`` unless ``command`` may write it; returns whether --force must clear it first."""
    entries = [p.name for p in folder.iterdir() if not _matches(p.name, BOOKKEEPING)]
    marker = read_marker(folder)
    if marker is None and not entries:
        return False
    foreign = [name for name in entries if not _matches(name, OUTPUTS[command])]
    if marker is None:
        if not foreign and _holds_codesign_config(folder):
            marker = {"command": command, "arguments": arguments}  # a folder from before markers: adopt it
        elif not foreign and (folder / "config.yaml").exists():
            raise RunFolderError(f"{folder / 'config.yaml'} is unreadable or not a codesign configuration; "
                                 "use a new or empty folder")
        else:
            raise RunFolderError(f"{folder} holds files codesign did not write ({_listing(foreign or entries)}); "
                                 "use a new or empty folder" + (" (--force removes only what codesign wrote)"
                                                                if force else ""))
    if marker["command"] != command:
        raise RunFolderError(f"{folder} holds the outputs of `codesign {marker['command']}`; "
                             f"`codesign {command}` would overwrite them; use another --out")
    if foreign:
        raise RunFolderError(f"{folder} holds files codesign did not write ({_listing(foreign)}); move them away "
                             "or use another --out")
    if force:
        return True
    changed = [key for key in _differences(marker["arguments"], arguments)
               if not _extends(command, key, marker["arguments"].get(key), arguments.get(key))]
    if changed:
        raise RunFolderError(f"{folder} holds results of another `codesign {command}` ({', '.join(changed)} "
                             "differ); use another --out, or --force to replace them")
    check_run_folder(folder, config, allowed=(*EXTENSIBLE.get(command, ()), *UNREAD.get(command, ())))
    return False


def _extends(command: str, key: str, old: Any, new: Any) -> bool:
    """Whether argument ``key`` of ``command`` went from ``old`` to ``new`` by adding entries only."""
    return (key in EXTENSIBLE_ARGUMENTS.get(command, ()) and isinstance(old, list) and isinstance(new, list)
            and set(old) <= set(new))


def _holds_codesign_config(folder: Path) -> bool:
    try:
        return saved_config(folder) is not None
    except RunFolderError:
        return False


@contextlib.contextmanager
def claim_folder(out: Path, command: str, config: RunConfig, arguments: dict[str, Any] | None = None,
                 force: bool = False, inside: Path | None = None) -> Iterator[bool]:
    """Claim ``out`` for ``command`` while the block runs; yields whether this call created the folder.

    Checks the path (:func:`check_out_path`), refuses a folder inside another codesign folder (except
    ``inside``, the one folder a command may nest in), creates the folder, takes the writer lock
    (:func:`folder_lock`), refuses contents that are not this experiment's (:func:`_check_contents`),
    clears them under ``force``, and writes the marker. Raises :class:`RunFolderError` (one line) on
    refusal; a folder this call created is removed again if the claim is refused.
    """
    out = Path(out)
    arguments = json.loads(json.dumps(arguments or {}))  # the form it takes in the marker file
    created = check_out_path(out)
    owner = owning_folder(out)
    if owner is not None and (inside is None or Path(os.path.abspath(owner)) != Path(os.path.abspath(inside))):
        raise RunFolderError(f"--out {out} lies inside {owner}, the folder of another codesign command; "
                             "use a folder outside it")
    if not created:
        _check_contents(out, command, config, arguments, force)  # refuse before writing even the lock file
    out.mkdir(parents=True, exist_ok=True)
    held = contextlib.ExitStack()
    try:
        held.enter_context(folder_lock(out))
        # again, under the lock: another writer may have finished meanwhile
        files = set() if created else written_files(out, command)
        if _check_contents(out, command, config, arguments, force):
            removed, left = discard_outputs(out, command)
            files = set()
            if removed:
                print(f"--force: removed {len(removed)} file(s) the previous `codesign {command}` wrote in {out}",
                      file=sys.stderr)
            if left:
                print(f"--force: left {len(left)} file(s) codesign did not write: "
                      f"{_listing([p.relative_to(out).as_posix() for p in left])}", file=sys.stderr)
        started_ns = time.time_ns()
        _write_manifest(out, files, started_ns)  # open: a command that dies is accounted for by the next
        atomic_write_text(out / MARKER, json.dumps({"version": MARKER_VERSION, "command": command,
                                                    "arguments": arguments}, indent=2, sort_keys=True))
    except BaseException:
        held.close()
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise
    with held:
        try:
            yield created
        finally:
            if (out / MARKER).is_file():  # not a folder removed for holding no results
                files |= set(_output_files(out, command, started_ns))
                _write_manifest(out, {f for f in files if (out / f).is_file() or (out / f).is_symlink()}, None)


@contextlib.contextmanager
def prepared_folder(out: Path, command: str, config: RunConfig, arguments: dict[str, Any] | None = None,
                    force: bool = False, inside: Path | None = None,
                    check: Callable[[], None] | None = None) -> Iterator[bool]:
    """:func:`claim_folder`, ``check()`` (a read-only check of the folder's contents, under the lock), then
    the resolved configuration written to ``out/config.yaml``: how every command (the CLI's and the
    deployments' reproduction) prepares its folder. Yields whether this call created the folder; a failing
    check removes a folder this call created, as a refused claim does."""
    with claim_folder(out, command, config, arguments, force, inside) as created:
        try:
            if check is not None:
                check()
        except BaseException:
            if created:
                remove_if_without_results(Path(out))
            raise
        atomic_write_text(Path(out) / "config.yaml", config.to_yaml())
        yield created
