"""Benchmark of the PSO morphology finalization: seconds and relative error per design; one JSON line.

Targets are Pareto points of the MRTA front at the paper budget. Goal (issue 5): <= 10 s per design
(the paper: 2.3 min with MDPSO).  python benchmarks/finalization.py [--designs 10]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from codesign_core.config import resolve_config
from codesign_core.talents.finalization import finalize_morphology
from codesign_core.talents.pareto import derive_run_seeds, merge_fronts, run_nsga2
from codesign_core.vocabulary import TALENT_COLUMNS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=10)
    args = parser.parse_args()
    cfg = resolve_config("paper")
    bounds = cfg.case_bounds("mrta")
    front = merge_fronts([run_nsga2(bounds, seed=s, run=i)
                          for i, s in enumerate(derive_run_seeds(cfg.case_seed("mrta"), 6))])
    times, errors = [], []
    for i in np.linspace(0, len(front) - 1, args.designs).astype(int):
        target = front.iloc[i][list(TALENT_COLUMNS)].to_numpy(float)
        start = time.perf_counter()
        final = finalize_morphology(target, bounds)
        times.append(time.perf_counter() - start)
        errors.append(float(final.relative_error.max()))
    print(json.dumps({"benchmark": "finalization", "designs": args.designs,
                      "median_s_per_design": round(statistics.median(times), 3),
                      "max_s_per_design": round(max(times), 3),
                      "max_relative_error": max(errors), "median_relative_error": statistics.median(errors)}))


if __name__ == "__main__":
    main()
