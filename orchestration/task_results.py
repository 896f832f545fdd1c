"""How cached task results are stored: JSON and Parquet, never pickle.

Prefect persists a cached task's return value as a *result record*: JSON metadata that names the
serializer, plus the serialized value. Its default serializer is pickle, and a record is decoded with
the serializer *the record itself names*, so a crafted record in a run folder's ``.task-results`` would
run code when a rerun merely checks the cache. Here:

* :class:`TableSerializer` writes DataFrames as Parquet and everything else as JSON;
* before a run uses a result folder, :func:`set_aside_foreign_records` moves every record that was not
  written by :class:`TableSerializer` out of it (read as plain JSON, never decoded), so Prefect only
  ever decodes JSON and Parquet; the tasks whose records were set aside are recomputed.

Every cached task uses :data:`CACHED` (inputs + source code as the cache key, persisted results).
"""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from prefect.cache_policies import INPUTS, TASK_SOURCE
from prefect.serializers import Serializer
from pydantic import Field

from codesign_core.io import check_table_size

SERIALIZER_TYPE = "codesign-tables"


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as Python numbers and lists (JSON has no numpy types)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot store a {type(value).__name__} as a task result")


class TableSerializer(Serializer):
    """DataFrames as Parquet (base64 inside JSON), other values as JSON; decoding runs no code."""

    type: str = Field(default=SERIALIZER_TYPE, frozen=True)

    def dumps(self, obj: Any) -> bytes:
        if isinstance(obj, pd.DataFrame):
            buffer = io.BytesIO()
            obj.to_parquet(buffer, index=False)
            return json.dumps({"parquet": base64.b64encode(buffer.getvalue()).decode()}).encode()
        return json.dumps({"json": obj}, default=_plain).encode()

    def loads(self, blob: bytes) -> Any:
        data = json.loads(blob)
        if "parquet" in data:
            table = io.BytesIO(base64.b64decode(data["parquet"]))
            check_table_size(table, "a cached task result")  # a planted bomb is refused before it is read
            table.seek(0)
            return pd.read_parquet(table)
        return data["json"]


def is_codesign_record(path: Path) -> bool:
    """Whether ``path`` is a result record written with :class:`TableSerializer` (read as JSON only)."""
    try:
        return json.loads(path.read_bytes())["metadata"]["serializer"]["type"] == SERIALIZER_TYPE
    except (OSError, ValueError, KeyError, TypeError):
        return False


def set_aside_foreign_records(folder: Path) -> list[Path]:
    """Move every file in the result folder ``folder`` that is not a codesign record to
    ``<folder>-refused/`` (Prefect would decode it with the serializer it names, pickle included);
    those tasks are then recomputed. Returns the new paths of the files set aside."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    refused = folder.with_name(folder.name + "-refused")
    moved = []
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not is_codesign_record(path):
            target = refused / path.relative_to(folder)
            target.parent.mkdir(parents=True, exist_ok=True)
            path.replace(target)
            moved.append(target)
    return moved


#: task options of every cached stage: key = inputs + task source, results persisted as JSON/Parquet
CACHED = {"cache_policy": INPUTS + TASK_SOURCE, "persist_result": True, "result_serializer": TableSerializer()}


def cached_without(*parameters: str) -> dict[str, Any]:
    """:data:`CACHED` with ``parameters`` left out of the cache key: for an input that only says where to
    find something whose content is keyed by another input (a checkpoint's path beside its digest), so
    that the same work found through another path (absolute or relative, a moved run folder) is reused."""
    policy = INPUTS + TASK_SOURCE
    for name in parameters:
        policy = policy - name
    return {**CACHED, "cache_policy": policy}
