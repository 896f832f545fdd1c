"""Output files that a rerun writes again only when what they show has changed.

A task that writes figures or tables from its inputs (the front's plot, the evaluation's tables and box plots,
the report's animation) records a *key* of what went into them: a SHA-256 over its inputs and over the source
of every module of ``codesign_core`` and ``tasks`` (so that any change of code redraws them). A rerun with the
same key, whose files are all still there and unmodified, skips the writing: resuming a finished run does not
redraw it. Any change (new results, other code, a deleted or edited file) writes them anew.

The record is one small JSON file beside the outputs, ``.<name>.outputs.json``:
``{"key": ..., "files": {file name: SHA-256 of its bytes}}``. File names are relative to the folder, so a
moved run folder keeps its records.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from codesign_core.io import atomic_write_text, file_digest


def _digest_of(value: Any, sha: hashlib._Hash) -> None:
    if isinstance(value, pd.DataFrame):
        sha.update(json.dumps([list(map(str, value.columns)), list(map(str, value.dtypes))]).encode())
        sha.update(pd.util.hash_pandas_object(value, index=False).to_numpy().tobytes())
    else:
        sha.update(json.dumps(value, sort_keys=True, default=str).encode())
    sha.update(b"\x00")


@functools.cache
def _code_digest() -> str:
    """SHA-256 of the source files of ``codesign_core`` and ``tasks`` (read once per process)."""
    import codesign_core
    import tasks

    sha = hashlib.sha256()
    for package in (codesign_core, tasks):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*.py")):
            sha.update(path.relative_to(root).as_posix().encode() + b"\x00" + path.read_bytes())
    return sha.hexdigest()


def outputs_key(*inputs: Any) -> str:
    """SHA-256 (hex) of ``inputs`` and of the code: DataFrames by content, anything else by its JSON."""
    sha = hashlib.sha256(_code_digest().encode())
    for value in inputs:
        _digest_of(value, sha)
    return sha.hexdigest()


def _record_path(folder: Path, name: str) -> Path:
    return folder / f".{name}.outputs.json"


def outputs_are_current(folder: Path, name: str, key: str) -> bool:
    """Whether the outputs recorded under ``name`` in ``folder`` were written with ``key`` and are unchanged."""
    try:
        record = json.loads(_record_path(folder, name).read_text())
        if record["key"] != key or not record["files"]:
            return False
        return all(file_digest(folder / file) == digest for file, digest in record["files"].items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


def record_outputs(folder: Path, name: str, key: str, files: Iterable[Path]) -> None:
    """Record ``files`` (in ``folder``) as written with ``key``."""
    folder = Path(folder)
    digests = {Path(path).relative_to(folder).as_posix(): file_digest(Path(path)) for path in files}
    atomic_write_text(_record_path(folder, name), json.dumps({"key": key, "files": digests}, indent=1))
