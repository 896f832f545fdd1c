"""Baseline talents are Pareto points with the trade-offs of paper section 4.C."""

from __future__ import annotations

import numpy as np
import pytest

from codesign_core.talents.baselines import select_baselines


def test_mrta_baselines_have_the_papers_trade_offs(paper_budget_fronts):
    front = paper_budget_fronts["mrta"]
    codesign = np.array([9.13, 31.7, 4.0])
    chosen = select_baselines(front, codesign)
    b1, b2 = chosen["more-capacity-more-speed"], chosen["less-capacity-more-range"]
    assert b1[2] > codesign[2] and b1[1] > codesign[1]
    assert b2[2] < codesign[2] and b2[0] > codesign[0]
    points = front[["range_km", "speed_kmh", "capacity"]].to_numpy()
    for b in (b1, b2):
        assert (np.abs(points - b).sum(axis=1) < 1e-9).any(), "a baseline is a Pareto point"


def test_srta_has_one_higher_payload_baseline(paper_budget_fronts):
    chosen = select_baselines(paper_budget_fronts["srta"], np.array([20.0, 45.0, 6.0]), case="srta")
    assert list(chosen) == ["more-capacity"] and chosen["more-capacity"][2] > 6


def test_no_candidate_raises(paper_budget_fronts):
    with pytest.raises(ValueError, match="no design"):
        select_baselines(paper_budget_fronts["mrta"], np.array([9.0, 30.0, 7.0]))


def test_the_same_talents_control_is_the_codesigns_own_team_after_the_papers_baselines(paper_budget_fronts):
    from codesign_core.talents.baselines import SAME_TALENTS, baseline_kinds

    codesign = np.array([9.13, 31.7, 4.0])
    chosen = select_baselines(paper_budget_fronts["mrta"], codesign, same_talents=True)
    assert tuple(chosen) == baseline_kinds("mrta", same_talents=True) == (
        "more-capacity-more-speed", "less-capacity-more-range", SAME_TALENTS)
    assert chosen[SAME_TALENTS].tolist() == codesign.tolist() and chosen[SAME_TALENTS] is not codesign
    assert tuple(select_baselines(paper_budget_fronts["mrta"], codesign)) == baseline_kinds("mrta")
    # offered even where the front has no baseline of the paper's kinds
    lone = select_baselines(paper_budget_fronts["mrta"], np.array([9.0, 30.0, 7.0]), strict=False, same_talents=True)
    assert list(lone) == ["less-capacity-more-range", SAME_TALENTS]  # no design carries more than 7 packages
