"""Invariant soak: many random and heuristic episodes across scales and talents, every docs/design.md §5
invariant checked after every step. A test helper: used by the slow test (tests/test_soak.py) and by
benchmarks/invariant_soak.py, which reports what was checked."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec, InvariantViolation
from codesign_core.env.instance import InstanceSpec
from codesign_core.evaluation.heuristics import make_heuristic

SOAK_SCALES: tuple[tuple[int, int], ...] = ((20, 1), (50, 5), (100, 10), (150, 15))
SOAK_POLICIES: tuple[str, ...] = ("feas-rnd", "edf", "nearest")


@dataclass
class SoakReport:
    """What a soak checked and what it found."""

    episodes: int = 0
    decisions: int = 0
    steps_checked: int = 0
    violations: list[str] = field(default_factory=list)  # "scale policy batch: message"

    def as_dict(self) -> dict:
        return {"episodes": self.episodes, "decisions": self.decisions, "steps_checked": self.steps_checked,
                "violations": len(self.violations), "first_violations": self.violations[:5]}


def run_invariant_soak(batches: int = 2, batch_size: int = 220, allow_late_arrivals: bool = False, seed: int = 0,
                       scales=SOAK_SCALES, policies=SOAK_POLICIES) -> SoakReport:
    """``batches`` batches of ``batch_size`` episodes per scale and policy, each with random talents
    (range 3-30 km, speed 10-70 km/h, capacity 1-11); a violation ends its batch and is recorded."""
    rng = np.random.default_rng(seed)
    report = SoakReport()
    for scale in scales:
        for policy in policies:
            for batch in range(batches):
                core = BatchedMRTAFlood(EnvSpec(InstanceSpec(*scale), allow_late_arrivals=allow_late_arrivals),
                                        batch_size)
                talents = (rng.uniform(3, 30), rng.uniform(10, 70), int(rng.integers(1, 12)))
                core.reset(rng.integers(0, 2**40, size=batch_size), talents)
                act = make_heuristic(policy, int(rng.integers(1 << 30)))
                try:
                    while not core.done.all():
                        reward, terminated, _ = core.step(act(core))
                        core.check_invariants()
                        report.steps_checked += 1
                        expected = 10 * core.n_success[terminated] / scale[0]
                        if not np.allclose(reward[terminated], expected):
                            raise InvariantViolation("terminal reward is not 10 x completion rate")
                    if not (core.n_success <= core.reachability_bound()).all():
                        raise InvariantViolation("more successes than the reachability bound")
                except InvariantViolation as exc:
                    report.violations.append(f"{scale[0]}x{scale[1]} {policy} batch {batch}: {exc}")
                report.episodes += core.batch_size
                report.decisions += int(core.decisions.sum())
    return report
