"""Morphology finalization (PSO): targets taken from Pareto points are recovered within 1 %."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_core.talents.finalization import finalize_morphology
from codesign_core.talents.uav_model import MRTA_BOUNDS, evaluate
from codesign_core.vocabulary import TALENT_COLUMNS


def test_pareto_targets_are_recovered_within_one_percent(paper_budget_fronts):
    front = paper_budget_fronts["mrta"]
    for i in np.linspace(0, len(front) - 1, 6).astype(int):
        target = front.iloc[i][list(TALENT_COLUMNS)].to_numpy(float)
        final = finalize_morphology(target, MRTA_BOUNDS, seed=1)
        assert final.feasible and (final.relative_error < 0.01).all(), (target, final.talents)
        assert (evaluate(final.morphology[None, :]).constraints <= 0).all()
        assert (final.morphology >= MRTA_BOUNDS.xl).all() and (final.morphology <= MRTA_BOUNDS.xu).all()


@pytest.mark.parametrize("target", [(9.0, 30.0, 2.5), (9.0, 30.0, 9.0), (-1.0, 30.0, 3.0), (9.0, np.nan, 3.0)])
def test_bad_targets_raise(target):
    with pytest.raises(ValueError):
        finalize_morphology(np.array(target), MRTA_BOUNDS)


def test_unreachable_target_reports_its_error():
    final = finalize_morphology(np.array([40.0, 80.0, 7.0]), MRTA_BOUNDS, generations=20)
    assert final.relative_error[0] > 0.3  # no design flies 40 km with 7 packages
