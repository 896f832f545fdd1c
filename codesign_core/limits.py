"""Documented limits on user input, in one place.

Every value a user hands over (command-line options, ``--config`` YAML, ``--boundary`` JSON, checkpoints,
library arguments) is checked against these limits before any work starts, so that a typo or a hostile
file gives a one-line error instead of a wrapped integer, an exhausted memory or a hang.

Talents (the team's flight range, nominal speed and package capacity) are physical quantities; the limits
are far above any multirotor of the model (the fronts span about 3-30 km, 10-70 km/h, 1-25 packages)
yet small enough that no arithmetic overflows:

* :data:`MAX_RANGE_KM` = 1000 km, :data:`MAX_SPEED_KMH` = 500 km/h, :data:`MAX_CAPACITY` = 1000 packages.

Evaluation scales (``TASKSxUAVS``): :data:`MAX_TASKS` = 1,000 tasks and :data:`MAX_UAVS` = 1,000 UAVs
per episode, chosen from the measured memory of an evaluation chunk (docs/environment.md, "Scale limits";
``benchmarks/scale_latency.py``). A learned policy encodes a chunk's instances at once, and its graph
encoder holds about 14 float32 arrays of N x N per episode: 56 N² bytes, 53.5 MiB per episode at 1,000
tasks, so the default chunk of 25 episodes peaks at 1.3 GiB (two side by side on 2 cores: 2.6 GiB), while
2,000 tasks would need 5.2 GiB per chunk and 10,000 tasks 130 GiB. The heuristics and the core need
O(N + R) bytes per episode. UAVs cost O(R) per episode and per decision (peer embeddings of width 128),
far less than tasks; 1,000 UAVs is ten times the largest benchmarked team (1000x100).

Files: YAML and JSON inputs are read up to :data:`MAX_TEXT_FILE_BYTES` (16 MiB) and may nest at most
:data:`MAX_NESTING_DEPTH` (64) levels; checkpoints up to :data:`MAX_CHECKPOINT_BYTES` (1 GiB) on disk and
unpacked (see :func:`codesign_core.io.safe_torch_load`). Only regular files are read (not FIFOs, devices
or folders). Parquet tables (a run's results, a training history, a cached task result) are checked by their
metadata before they are read: at most :data:`MAX_TABLE_FILE_BYTES` (256 MiB) on disk,
:data:`MAX_TABLE_ROWS` (2,000,000) rows and :data:`MAX_TABLE_UNPACKED_BYTES` (512 MiB) unpacked, so a
compressed "bomb" of millions of rows is refused before any row is materialized.
"""

from __future__ import annotations

import math

import numpy as np

from codesign_core.errors import InputError

#: largest flight range of a team, km
MAX_RANGE_KM: float = 1000.0
#: largest nominal speed of a team, km/h
MAX_SPEED_KMH: float = 500.0
#: largest package capacity of a UAV, packages
MAX_CAPACITY: int = 1000
#: most tasks of one episode (an evaluation scale, the gymnasium environment): a learned policy's chunk of 25
#: episodes at this size peaks at 1.3 GiB (56 N² bytes per episode, measured)
MAX_TASKS: int = 1_000
#: most UAVs of one episode
MAX_UAVS: int = 1_000
#: bytes a learned policy's graph encoder holds per episode and per pair of tasks (about 14 float32 N x N
#: arrays; measured at 500, 1,000 and 2,000 tasks, docs/environment.md)
ENCODER_BYTES_PER_TASK_PAIR: int = 56
#: most memory one evaluation chunk may need in a learned policy's encoder, bytes (4 GiB): a chunk of C
#: episodes at N tasks needs C x 56 N² bytes
MAX_CHUNK_ENCODER_BYTES: int = 4 * 1024**3
#: largest YAML or JSON input file, bytes (16 MiB)
MAX_TEXT_FILE_BYTES: int = 16 * 1024 * 1024
#: deepest nesting of lists / mappings in a YAML or JSON input
MAX_NESTING_DEPTH: int = 64
#: most values (scalars, lists, mappings) in a YAML or JSON input (also stops YAML alias bombs)
MAX_DOCUMENT_NODES: int = 1_000_000
#: largest Parquet table a command reads, on disk, bytes (256 MiB; a quick run's MRTA evaluation table: 50 KiB)
MAX_TABLE_FILE_BYTES: int = 256 * 1024 * 1024
#: most rows of a Parquet table a command reads (a quick run's MRTA evaluation holds 8,820; the paper's budgets
#: play 2.5 times the episodes with 5 seeds, not 3)
MAX_TABLE_ROWS: int = 2_000_000
#: most bytes a Parquet table may unpack to, by its metadata (512 MiB)
MAX_TABLE_UNPACKED_BYTES: int = 512 * 1024 * 1024
#: largest checkpoint, on disk and unpacked (the sum of its archive's uncompressed entries), bytes (1 GiB)
MAX_CHECKPOINT_BYTES: int = 1024 * 1024 * 1024

TALENT_NAMES: tuple[str, str, str] = ("range_km", "speed_kmh", "capacity")


def check_talents(talents) -> np.ndarray:
    """Validate talent vectors, shape (3,) or (B, 3) = (range km, speed km/h, capacity packages).

    Range must be finite in (0, :data:`MAX_RANGE_KM`] km, speed finite in (0, :data:`MAX_SPEED_KMH`] km/h,
    capacity a whole number in [1, :data:`MAX_CAPACITY`]. Returns a float array of the input's shape;
    raises ``ValueError`` naming the first offending talent.
    """
    try:
        values = np.asarray(talents, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"talents must be numbers (range_km, speed_kmh, capacity), got {talents!r}") from None
    rows = np.atleast_2d(values)
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise InputError("talents must have shape (3,) or (B, 3) = (range_km, speed_kmh, capacity), "
                         f"got {values.shape}")
    checks = (("range_km", MAX_RANGE_KM, "km"), ("speed_kmh", MAX_SPEED_KMH, "km/h"))
    for column, (name, limit, unit) in enumerate(checks):
        bad = ~(np.isfinite(rows[:, column]) & (rows[:, column] > 0) & (rows[:, column] <= limit))
        if bad.any():
            raise InputError(f"{name} must be a finite number in (0, {limit:g}] {unit}, "
                             f"got {float(rows[bad, column][0])!r}")
    capacity = rows[:, 2]
    bad = ~(np.isfinite(capacity) & (capacity >= 1) & (capacity <= MAX_CAPACITY) & (capacity == np.round(capacity)))
    if bad.any():
        raise InputError(f"capacity must be a whole number of packages in [1, {MAX_CAPACITY}], "
                         f"got {float(capacity[bad][0])!r}")
    return values


def check_scale(n_tasks: int, n_uavs: int) -> None:
    """Tasks in [1, :data:`MAX_TASKS`] and UAVs in [1, :data:`MAX_UAVS`] per episode, whole numbers."""
    for name, value, limit in (("tasks", n_tasks, MAX_TASKS), ("UAVs", n_uavs, MAX_UAVS)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= limit:
            raise InputError(f"the number of {name} must be a whole number in [1, {limit:,}], got {value!r}")


def check_nesting(data, source: str) -> None:
    """Refuse parsed YAML/JSON nested deeper than :data:`MAX_NESTING_DEPTH` or holding more than
    :data:`MAX_DOCUMENT_NODES` values (a self-referencing YAML anchor counts as infinitely deep).
    Raises ``ValueError`` (one line, naming ``source``)."""
    stack = [(data, 1)]
    nodes = 0
    while stack:
        value, depth = stack.pop()
        nodes += 1
        if nodes > MAX_DOCUMENT_NODES:
            raise InputError(f"{source} holds more than {MAX_DOCUMENT_NODES:,} values")
        if isinstance(value, dict):
            children = list(value.keys()) + list(value.values())
        elif isinstance(value, (list, tuple)):
            children = value
        else:
            continue
        if depth > MAX_NESTING_DEPTH:
            raise InputError(f"{source} is nested more than {MAX_NESTING_DEPTH} levels deep")
        stack.extend((child, depth + 1) for child in children)


def is_whole_number(value) -> bool:
    """An ``int`` / numpy integer (not a bool), or an integral finite float."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, np.integer)):
        return True
    return isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer()
