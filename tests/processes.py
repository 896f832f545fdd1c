"""Process helpers of the tests that start commands or servers in their own process group."""

from __future__ import annotations

import os
import signal
import subprocess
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
