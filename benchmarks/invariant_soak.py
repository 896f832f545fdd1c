"""Invariant soak as a benchmark: how many episodes, decisions and steps were checked, how many
violations were found (must be 0), and how long it took. Prints JSON.

    python benchmarks/invariant_soak.py [--batches 2] [--batch-size 220]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.soak import run_invariant_soak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=5, help="batches per scale, policy and mask mode")
    parser.add_argument("--batch-size", type=int, default=220, help="episodes per batch")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    result = {}
    start = time.perf_counter()
    for late in (False, True):
        report = run_invariant_soak(args.batches, args.batch_size, allow_late_arrivals=late, seed=args.seed)
        result["late_arrivals" if late else "feasibility_mask"] = report.as_dict()
    result["episodes"] = sum(part["episodes"] for part in result.values())
    result["decisions"] = sum(part["decisions"] for part in result.values() if isinstance(part, dict))
    result["violations"] = sum(part["violations"] for part in result.values() if isinstance(part, dict))
    result["wall_s"] = round(time.perf_counter() - start, 1)
    print(json.dumps(result))
    sys.exit(1 if result["violations"] else 0)


if __name__ == "__main__":
    main()
