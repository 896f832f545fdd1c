"""Invariant soak (slow, `make test-slow`): 10,000+ random and heuristic episodes across scales, checking
every invariant of docs/design.md §5 after every step (tests/soak.py)."""

from __future__ import annotations

import pytest

from tests.soak import run_invariant_soak


@pytest.mark.slow
@pytest.mark.parametrize("late", [False, True])
def test_invariant_soak(late):
    report = run_invariant_soak(batches=5, batch_size=220, allow_late_arrivals=late)
    assert report.violations == []
    assert report.episodes >= 13_000  # x2 parametrizations: >= 26,000 episodes in all
    print(f"soak: {report.as_dict()}")


def test_a_broken_invariant_is_reported():
    """The soak's checks can fail: a core whose capacity is tampered with is caught."""
    from codesign_core.env import core as env_core

    original = env_core.BatchedMRTAFlood.step

    def tampered(self, actions):
        out = original(self, actions)
        self.uav_capacity[:] = self.talents[:, 2:3] + 1
        return out

    env_core.BatchedMRTAFlood.step = tampered
    try:
        report = run_invariant_soak(batches=1, batch_size=4, scales=((10, 2),), policies=("nearest",))
    finally:
        env_core.BatchedMRTAFlood.step = original
    assert report.violations and "capacity outside [0, C]" in report.violations[0]
