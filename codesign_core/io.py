"""Result files: atomic writes (temp file + rename) and schema-versioned Parquet tables.

A reader never sees a half-written file: every writer here writes a temporary file in the target's
folder, flushes it to disk and renames it over the target (atomic on POSIX).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import pandas as pd

SCHEMA_VERSION = 1
SCHEMA_KEY = b"codesign_schema_version"
TABLE_KEY = b"codesign_table"


def _file_mode() -> int:
    """Permissions of a new file under the process umask (mkstemp would leave them at 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class CorruptFileError(ValueError):
    """A result file is missing, truncated or not what it claims to be."""


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, _file_mode())
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: Path, text: str) -> None:
    _atomic_write(path, lambda tmp: tmp.write_text(text))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    _atomic_write(path, lambda tmp: tmp.write_bytes(data))


def write_table(frame: pd.DataFrame, path: Path, table: str) -> None:
    """Write ``frame`` as Parquet with the schema version and table name in the file metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.Table.from_pandas(frame, preserve_index=False)
    metadata = dict(arrow.schema.metadata or {})
    metadata[SCHEMA_KEY] = str(SCHEMA_VERSION).encode()
    metadata[TABLE_KEY] = table.encode()
    arrow = arrow.replace_schema_metadata(metadata)
    _atomic_write(Path(path), lambda tmp: pq.write_table(arrow, tmp))


def read_table(path: Path, table: str) -> pd.DataFrame:
    """Read a table written by :func:`write_table`; raise :class:`CorruptFileError` if it is not one."""
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise CorruptFileError(f"table not found: {path}")
    try:
        arrow = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for truncated / foreign files
        raise CorruptFileError(f"cannot read Parquet file {path}: {exc}") from None
    metadata = arrow.schema.metadata or {}
    if metadata.get(TABLE_KEY) != table.encode():
        raise CorruptFileError(f"{path} is not a '{table}' table")
    if metadata.get(SCHEMA_KEY) != str(SCHEMA_VERSION).encode():
        raise CorruptFileError(f"{path} has schema version {metadata.get(SCHEMA_KEY)!r}, expected {SCHEMA_VERSION}")
    return arrow.to_pandas()
