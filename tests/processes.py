"""Process helpers of the tests that start commands or servers in their own process group."""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path


def tagged_processes(variable: str, tag: str) -> list[int]:
    """PIDs of the processes (not this one) whose environment holds ``variable=tag``: every process a test
    started with that tag in its environment, its children included."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if f"{variable}={tag}".encode() in (entry / "environ").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def cpu_seconds(pids: list[int]) -> float:
    """CPU time (user + system, s) the processes ``pids`` have used so far; a process that has ended counts 0.
    Waiting on it, not on the clock, tells that a process has worked for a while however loaded the machine is."""
    ticks = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])  # utime, stime: fields 14 and 15 of proc(5)
    return total / ticks


def stop_group(process: subprocess.Popen, first: signal.Signals = signal.SIGTERM, grace_s: float = 30.0) -> None:
    """Send ``first`` to the process group of ``process`` (started with its own session), SIGKILL after
    ``grace_s`` seconds; nothing if it has already ended."""
    if process.poll() is not None:
        return
    try:
        os.killpg(process.pid, first)
        process.wait(timeout=grace_s)
    except ProcessLookupError:
        return
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=30)


@functools.cache
def _migrated_prefect_database() -> Path:
    """A Prefect database at the installed Prefect's schema, made once per test process (about 10 s)."""
    home = Path(tempfile.mkdtemp(prefix="codesign-prefect-template-"))
    atexit.register(shutil.rmtree, home, ignore_errors=True)
    env = {**os.environ, "PREFECT_HOME": str(home)}
    env.pop("PREFECT_API_URL", None)
    subprocess.run([sys.executable, "-m", "prefect", "server", "database", "upgrade", "-y"], env=env, check=True,
                   capture_output=True, timeout=300)
    return home / "prefect.db"


def prefect_home(folder: Path) -> Path:
    """``folder`` as a PREFECT_HOME of its own, for a command or server a test starts; returns it. A new one
    gets a copy of an already migrated database: the server in a bare one first spends about 8 s migrating it
    (a temporary server took 13 s to start in a bare home, 6 s with the copy)."""
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "prefect.db").exists():
        shutil.copyfile(_migrated_prefect_database(), folder / "prefect.db")
    return folder
