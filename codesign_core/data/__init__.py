"""Reference data shipped inside the package (provenance in ``codesign_core/data/README.md``)."""

from __future__ import annotations

from importlib import resources

import pandas as pd

REFERENCE_FRONT_FILE = "talent_pareto_reference.csv"


def reference_front() -> pd.DataFrame:
    """The authors' published talent front (289 designs): columns ``range_km`` (km), ``speed_kmh`` (km/h)
    and ``capacity`` (packages), with positive signs (the file stores them negated)."""
    with resources.files(__package__).joinpath(REFERENCE_FRONT_FILE).open("r") as handle:
        raw = pd.read_csv(handle)
    return pd.DataFrame({"range_km": -raw["neg_range_km"], "speed_kmh": -raw["neg_speed_kmh"],
                         "capacity": -raw["neg_packages"]})
