"""Shared fixtures. Prefect runs against one session-wide temporary server in a throwaway PREFECT_HOME."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

_PREFECT_HOME = tempfile.mkdtemp(prefix="codesign-prefect-home-")
# removed when the test process exits (after the session's fixtures, the Prefect server's included, are torn
# down), with SB3's default log folders inside it: an SB3 model learning without a logger of its own makes one
atexit.register(shutil.rmtree, _PREFECT_HOME, ignore_errors=True)
os.environ.setdefault("PREFECT_HOME", _PREFECT_HOME)
os.environ.setdefault("SB3_LOGDIR", os.path.join(_PREFECT_HOME, "sb3-logs"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "180")
os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")

@pytest.fixture(scope="session")
def prefect_api():
    """One Prefect test server for the whole session (starting one costs 5-15 s)."""
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=180):
        yield


@pytest.fixture(scope="session")
def paper_budget_fronts():
    """MRTA and SRTA fronts at the paper's NSGA-II budget (6 x 120 x 40), computed once (~10 s)."""
    from codesign_core.config import resolve_config
    from codesign_core.talents.pareto import derive_run_seeds, merge_fronts, run_nsga2

    cfg = resolve_config("paper")
    fronts = {}
    for case in ("mrta", "srta"):
        seeds = derive_run_seeds(cfg.case_seed(case), 6)
        runs = [run_nsga2(cfg.case_bounds(case), seed=s, run=i) for i, s in enumerate(seeds)]
        fronts[case] = merge_fronts(runs)
    return fronts


@pytest.fixture(scope="session")
def reference_front():
    """The authors' published front (289 designs), talents with positive signs."""
    from codesign_core.data import reference_front as load

    return load()
