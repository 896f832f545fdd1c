"""The words every stage shares: team/task scales and talents, their array form, parsing and validation.

At the bottom of the package (it imports only :mod:`codesign_core.limits`), so that configuration,
environment, training, evaluation and report all speak of the same things without importing each other
(the role of stable-baselines3's ``common/type_aliases.py``).

* A *scale* is a number of tasks and of UAVs, written ``TASKSxUAVS`` (``50x5``).
* *Talents* are what a UAV can do (paper section 2.A): flight range (km), cruise speed (km/h) and package
  capacity (whole packages). Their array form is ``[range_km, speed_kmh, capacity]``, (3,) for one team or
  (n, 3) for n teams, floats (capacity a whole number); a table holds them in :data:`TALENT_COLUMNS`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from codesign_core.errors import InputError
from codesign_core.limits import MAX_TASKS, MAX_UAVS, check_scale, check_talents

#: the talent columns of every table, in the order of the array form
TALENT_COLUMNS: tuple[str, ...] = ("range_km", "speed_kmh", "capacity")


@dataclass(frozen=True, order=True)
class Scale:
    """A team/task scale: ``n_tasks`` tasks in [1, 1,000], ``n_uavs`` UAVs in [1, 1,000]
    (:data:`~codesign_core.limits.MAX_TASKS`, :data:`~codesign_core.limits.MAX_UAVS`); ``ValueError`` otherwise."""

    n_tasks: int
    n_uavs: int

    def __post_init__(self) -> None:
        check_scale(self.n_tasks, self.n_uavs)

    @property
    def label(self) -> str:
        return f"{self.n_tasks}x{self.n_uavs}"


def parse_scales(text: str) -> list[Scale]:
    """``"50x5,100x10"`` -> scales; raises ``ValueError`` naming the malformed entry.

    Each scale is ``TASKSxUAVS`` with 1 to 1,000 tasks and 1 to 1,000 UAVs (:data:`MAX_TASKS`,
    :data:`MAX_UAVS`): a learned policy's memory grows with the square of the task count (56 N² bytes per
    episode), and at the limit a chunk of 25 episodes peaks at 1.3 GiB (:mod:`codesign_core.limits`).
    """
    scales = []
    for part in str(text).split(","):
        match = re.fullmatch(r"\s*([0-9]+)\s*x\s*([0-9]+)\s*", part)
        if not match or int(match[1]) < 1 or int(match[2]) < 1:
            raise InputError(f"malformed scale '{part.strip()}': expected TASKSxUAVS with both >= 1, e.g. 50x5")
        if int(match[1]) > MAX_TASKS or int(match[2]) > MAX_UAVS:
            raise InputError(f"scale '{part.strip()}' is too large: at most {MAX_TASKS:,} tasks and "
                             f"{MAX_UAVS:,} UAVs per scale (memory grows with tasks squared; docs/environment.md)")
        scales.append(Scale(int(match[1]), int(match[2])))
    if len(set(scales)) != len(scales):
        raise InputError(f"duplicate scale in '{text}'")
    return scales


def parse_talents(text: str) -> np.ndarray:
    """``"fixed:RANGE,SPEED,CAPACITY"`` (km, km/h, packages) -> (3,) array; ``ValueError`` if malformed.

    Limits (:func:`codesign_core.limits.check_talents`): range in (0, 1000] km, speed in (0, 500] km/h,
    capacity a whole number in [1, 1000].
    """
    match = re.fullmatch(r"fixed:([^,]+),([^,]+),([^,]+)", str(text).strip())
    if not match:
        raise InputError(f"malformed talents '{text}': expected fixed:RANGE_KM,SPEED_KMH,CAPACITY, e.g. fixed:9.4,33,3")
    try:
        values = np.array([float(match[1]), float(match[2]), float(match[3])])
    except ValueError:
        raise InputError(f"malformed talents '{text}': RANGE_KM, SPEED_KMH and CAPACITY must be numbers") from None
    try:
        return check_talents(values)
    except ValueError as exc:
        raise InputError(f"talents '{text}': {exc}") from None


def talent_array(talents: Mapping[str, np.ndarray]) -> np.ndarray:
    """The array form (n, 3) of talents held by name, each an (n,) array or a number (as
    :meth:`codesign_core.talents.boundary.TalentBoundary.decode` returns them, or a table's :data:`TALENT_COLUMNS`)."""
    columns = [np.atleast_1d(np.asarray(talents[name], dtype=float)) for name in TALENT_COLUMNS]
    return np.stack(columns, axis=1)


def format_duration(seconds: float) -> str:
    """Wall seconds as a reader wants them: ``12.3 s`` below 2 minutes, ``42.5 min`` below 2 hours, else
    ``3 h 5 min`` (the report's cost tables, ``codesign progress``)."""
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60)} min"
