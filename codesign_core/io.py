"""Result files: atomic writes (temp file + rename) and schema-versioned Parquet tables.

A reader never sees a half-written file: every writer here writes a temporary file in the target's
folder, flushes it to disk and renames it over the target (atomic on POSIX).

Files a user hands over are read defensively (:func:`read_user_file`, :func:`read_json_file`,
:func:`read_yaml_file`, :func:`safe_torch_load`): regular files only (a FIFO or a device is refused
before it is opened for reading, so nothing hangs), at most :data:`~codesign_core.limits.MAX_TEXT_FILE_BYTES`
(16 MiB) of YAML or JSON nested at most :data:`~codesign_core.limits.MAX_NESTING_DEPTH` (64) levels, and
checkpoints of at most :data:`~codesign_core.limits.MAX_CHECKPOINT_BYTES` (1 GiB), packed and unpacked.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from codesign_core.errors import InputError
from codesign_core.limits import (
    MAX_CHECKPOINT_BYTES,
    MAX_TABLE_FILE_BYTES,
    MAX_TABLE_ROWS,
    MAX_TABLE_UNPACKED_BYTES,
    MAX_TEXT_FILE_BYTES,
    check_nesting,
)

SCHEMA_VERSION = 1
SCHEMA_KEY = b"codesign_schema_version"
TABLE_KEY = b"codesign_table"


def _file_mode() -> int:
    """Permissions of a new file under the process umask (mkstemp would leave them at 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class CorruptFileError(InputError):
    """A result file is missing, truncated or not what it claims to be."""


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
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


def file_digest(path: Path) -> str:
    """The SHA-256 of a file's bytes, in hex (identifies an input file or a written output)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    atomic_write(path, lambda tmp: tmp.write_bytes(data))


def write_table(frame: pd.DataFrame, path: Path, table: str) -> None:
    """Write ``frame`` as Parquet with the schema version and table name in the file metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.Table.from_pandas(frame, preserve_index=False)
    metadata = dict(arrow.schema.metadata or {})
    metadata[SCHEMA_KEY] = str(SCHEMA_VERSION).encode()
    metadata[TABLE_KEY] = table.encode()
    arrow = arrow.replace_schema_metadata(metadata)
    atomic_write(Path(path), lambda tmp: pq.write_table(arrow, tmp))


def check_table_size(source: Path | io.BytesIO, what: str) -> None:
    """Refuse (:class:`CorruptFileError`) a Parquet file whose metadata says it holds more than
    :data:`~codesign_core.limits.MAX_TABLE_ROWS` rows or unpacks to more than
    :data:`~codesign_core.limits.MAX_TABLE_UNPACKED_BYTES`; reads only the footer, no row."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        metadata = pq.read_metadata(source)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise CorruptFileError(f"cannot read Parquet file {what}: {exc}") from None
    unpacked = sum(metadata.row_group(i).total_byte_size for i in range(metadata.num_row_groups))
    if metadata.num_rows > MAX_TABLE_ROWS:
        raise CorruptFileError(f"{what} holds {metadata.num_rows:,} rows, more than the {MAX_TABLE_ROWS:,} a codesign "
                               "table may hold")
    if unpacked > MAX_TABLE_UNPACKED_BYTES:
        raise CorruptFileError(f"{what} unpacks to {_size_text(unpacked)}, more than the "
                               f"{_size_text(MAX_TABLE_UNPACKED_BYTES)} a codesign table may take")


def read_table(path: Path, table: str) -> pd.DataFrame:
    """Read a table written by :func:`write_table`; raise :class:`CorruptFileError` if it is not one, or if it is
    larger than a codesign table may be (:func:`check_table_size`, checked before any row is read)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise CorruptFileError(f"table not found: {path}")
    if (size := path.stat().st_size) > MAX_TABLE_FILE_BYTES:
        raise CorruptFileError(f"{path} is {_size_text(size)}, more than the {_size_text(MAX_TABLE_FILE_BYTES)} a "
                               "codesign table may take")
    check_table_size(path, str(path))
    try:
        arrow = pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:  # truncated, foreign or unreadable files
        raise CorruptFileError(f"cannot read Parquet file {path}: {exc}") from None
    metadata = arrow.schema.metadata or {}
    if metadata.get(TABLE_KEY) != table.encode():
        raise CorruptFileError(f"{path} is not a '{table}' table")
    if metadata.get(SCHEMA_KEY) != str(SCHEMA_VERSION).encode():
        raise CorruptFileError(f"{path} has schema version {metadata.get(SCHEMA_KEY)!r}, expected {SCHEMA_VERSION}")
    return arrow.to_pandas()


# ------------------------------------------------------------------------------------------------ reading user files
def _size_text(n: int) -> str:
    return f"{n / 2**20:.0f} MiB" if n >= 2**20 else f"{n:,} bytes"


def _open_regular(path: Path, what: str, error: type[ValueError]) -> tuple[int, os.stat_result]:
    """Open ``path`` for reading if it is a regular file (checked before opening: a FIFO or a device is
    refused, never opened, so this cannot block); returns the descriptor and its stat."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} not found: {path}") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "a FIFO" if stat.S_ISFIFO(info.st_mode) else \
            "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else "not a plain file"
        raise error(f"{what} {path} is not a regular file ({kind})")
    try:  # O_NONBLOCK: should the path have become a FIFO since the stat, open() still returns at once
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise error(f"{what} {path} is not a regular file")
    return fd, info


def read_user_file(path: Path, what: str = "file", limit: int = MAX_TEXT_FILE_BYTES,
                   error: type[ValueError] = CorruptFileError) -> bytes:
    """The bytes of a user-supplied regular file of at most ``limit`` bytes (default 16 MiB).

    A missing file, a folder, a FIFO, a device, or a file larger than ``limit`` raises ``error`` (one line,
    naming ``what`` and the path) without reading it; the read itself stops after ``limit + 1`` bytes.
    """
    path = Path(path)
    fd, info = _open_regular(path, what, error)
    too_large = error(f"{what} {path} is too large (the limit is {_size_text(limit)})")
    try:
        if info.st_size > limit:
            raise too_large
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if total > limit:
        raise too_large
    return b"".join(chunks)


def _text(data: bytes, path: Path, what: str, error: type[ValueError]) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"cannot read {what} {path}: not UTF-8 text") from None


def read_json_file(path: Path, what: str = "JSON file", error: type[ValueError] = CorruptFileError) -> Any:
    """Parse a user-supplied JSON file (regular file, <= 16 MiB, nested <= 64 levels); ``error`` otherwise."""
    def parse(text: str) -> Any:
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise error(f"cannot read {what} {path}: {exc}") from None

    return _parse_user_file(Path(path), what, error, parse)


def read_yaml_file(path: Path, what: str = "YAML file", error: type[ValueError] = CorruptFileError) -> Any:
    """Parse a user-supplied YAML file with the safe loader (regular file, <= 16 MiB, nested <= 64 levels,
    self-referencing anchors refused); ``error`` otherwise. Invalid YAML reads ``... is not valid YAML``."""
    import yaml

    def parse(text: str) -> Any:
        try:
            return _core_schema_load(text)
        except yaml.constructor.ConstructorError as exc:
            raise error(f"{what} {path} uses a YAML tag codesign does not read ({exc.problem}); write plain "
                        "numbers, strings, lists and mappings") from None
        except yaml.YAMLError as exc:
            where = getattr(exc, "problem_mark", None)
            line = f" (line {where.line + 1})" if where is not None else ""
            raise error(f"{what} {path} is not valid YAML{line}") from None

    return _parse_user_file(Path(path), what, error, parse)


#: the tags of YAML's core schema (null, bool, int, float, str, seq, map): what a configuration holds
CORE_YAML_TAGS = tuple(f"tag:yaml.org,2002:{name}" for name in ("null", "bool", "int", "float", "str", "seq", "map"))


def _core_schema_loader() -> type:
    """PyYAML's SafeLoader reading the core schema only: ``!!binary``, ``!!timestamp``, ``!!set``, ``!!omap``,
    ``!!pairs`` and any other tag are refused (ConstructorError), and a bare date stays a string."""
    import yaml

    class CoreSchemaLoader(yaml.SafeLoader):
        pass

    CoreSchemaLoader.yaml_constructors = {tag: constructor
                                          for tag, constructor in yaml.SafeLoader.yaml_constructors.items()
                                          if tag is None or tag in CORE_YAML_TAGS}
    CoreSchemaLoader.yaml_implicit_resolvers = {
        first: [(tag, pattern) for tag, pattern in resolvers if tag in CORE_YAML_TAGS]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    return CoreSchemaLoader


def read_yaml_text(text: str) -> Any:
    """The one YAML document in ``text`` (a file the project ships), read with the core-schema loader."""
    return _core_schema_load(text)


def _core_schema_load(text: str) -> Any:
    """The one YAML document in ``text``, read with :func:`_core_schema_loader`'s loader."""
    loader = _core_schema_loader()(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _parse_user_file(path: Path, what: str, error: type[ValueError], parse: Callable[[str], Any]) -> Any:
    """Read a bounded user file as text, ``parse`` it, and refuse documents nested too deeply or too large."""
    text = _text(read_user_file(path, what, error=error), path, what, error)
    try:
        data = parse(text)
    except RecursionError:
        raise error(f"{what} {path} is nested too deeply") from None
    try:
        check_nesting(data, f"{what} {path}")
    except ValueError as exc:
        raise error(str(exc)) from None
    return data


#: an unpacked checkpoint may be at most this many times its size on disk (plus 1 MiB): ``torch.save``
#: stores its entries uncompressed, so a real checkpoint unpacks to about its own size
MAX_CHECKPOINT_INFLATION = 4


def safe_torch_load(path: Path, what: str = "checkpoint") -> Any:
    """``torch.load(..., weights_only=True)`` of a user-supplied file, after checks that cost no memory.

    The file must be a regular file of at most 1 GiB (:data:`~codesign_core.limits.MAX_CHECKPOINT_BYTES`)
    in ``torch.save``'s zip format (the legacy pickle format is refused); the sizes its zip directory
    declares must add up to at most 1 GiB and to at most :data:`MAX_CHECKPOINT_INFLATION` times the file's
    size plus 1 MiB, so a zip bomb is refused before anything is inflated. Anything else, including
    what the restricted unpickler refuses, raises :class:`CorruptFileError`.
    """
    import zipfile

    import torch

    path = Path(path)
    fd, info = _open_regular(path, what, CorruptFileError)
    with os.fdopen(fd, "rb") as handle:
        if info.st_size > MAX_CHECKPOINT_BYTES:
            raise CorruptFileError(f"{what} {path} is too large (the limit is {_size_text(MAX_CHECKPOINT_BYTES)})")
        try:
            with zipfile.ZipFile(handle) as archive:
                unpacked = sum(entry.file_size for entry in archive.infolist())
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError):
            raise CorruptFileError(f"cannot load {what} {path}: not a codesign checkpoint "
                                   "(not a torch zip archive)") from None
        limit = min(MAX_CHECKPOINT_BYTES, MAX_CHECKPOINT_INFLATION * info.st_size + 2**20)
        if unpacked > limit:
            raise CorruptFileError(f"{what} {path} unpacks to {unpacked:,} bytes, more than the limit of {limit:,} "
                                   f"(a {info.st_size:,}-byte file; a zip bomb?)")
        handle.seek(0)
        try:
            return torch.load(handle, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - unpickling errors, truncated zip archives, foreign files
            raise CorruptFileError(f"cannot load {what} {path}: not a codesign checkpoint "
                                   f"({type(exc).__name__})") from None
