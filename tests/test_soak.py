"""Invariant soak (slow, `make test-slow`): 10,000+ random and heuristic episodes across scales, checking
every DESIGN section 5 invariant after every step."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_core.env.core import BatchedMRTAFlood, EnvSpec
from codesign_core.env.instance import InstanceSpec
from codesign_core.heuristics import make_heuristic

SCALES = [(20, 1), (50, 5), (100, 10), (150, 15)]
POLICIES = ["feas-rnd", "edf", "nearest"]


@pytest.mark.slow
@pytest.mark.parametrize("late", [False, True])
def test_invariant_soak(late):
    rng = np.random.default_rng(0)
    episodes = decisions = 0
    for scale in SCALES:
        for policy in POLICIES:
            for batch in range(2):
                core = BatchedMRTAFlood(EnvSpec(InstanceSpec(*scale), allow_late_arrivals=late), 220)
                talents = (rng.uniform(3, 30), rng.uniform(10, 70), int(rng.integers(1, 12)))
                core.reset(rng.integers(0, 2**40, size=220), talents)
                act = make_heuristic(policy, int(rng.integers(1 << 30)))
                while not core.done.all():
                    reward, terminated, _ = core.step(act(core))
                    core.check_invariants()
                    np.testing.assert_allclose(reward[terminated], 10 * core.n_success[terminated] / scale[0])
                episodes += core.batch_size
                decisions += int(core.decisions.sum())
                assert (core.n_success <= core.reachability_bound()).all()
    assert episodes >= 5000  # x2 parametrizations: >= 10,000 episodes in all
    print(f"soak: {episodes} episodes, {decisions} decisions, 0 violations")
