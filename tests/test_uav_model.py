"""The morphology -> talent model f_M and the constraints g (docs/design.md §3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import spearmanr

from codesign_core.talents.uav_model import (
    CONSTRAINT_NAMES,
    MRTA_BOUNDS,
    MorphologyBounds,
    UAVConstants,
    evaluate,
    hover_power_w,
    srta_bounds,
    takeoff_mass_kg,
)

MID_DESIGN = np.array([[0.26, 0.30, 250.0, 150.0, 0.24, 3.0]])


def _vary(column: int, values: np.ndarray, base: np.ndarray = MID_DESIGN) -> np.ndarray:
    designs = np.repeat(base, len(values), axis=0)
    designs[:, column] = values
    return designs


# DJI Matrice 100 (DJI's published specifications): take-off weight 2355 g with one TB47D battery
# (99.9 Wh), 13-inch (0.33 m) propellers; hovering time 22 min with no payload, 17 min with 500 g and
# 13 min with 1 kg. Tolerance: 15 % on endurance.
MATRICE_100 = [(2.355, 22.0), (2.855, 17.0), (3.355, 13.0)]


@pytest.mark.parametrize("mass_kg,published_min", MATRICE_100)
def test_matrice_100_hover_endurance_is_reproduced_within_15_percent(mass_kg, published_min):
    c = UAVConstants()
    power_w = hover_power_w(mass_kg, 0.33, c)
    endurance_min = 99.9 * c.usable_battery_fraction / power_w * 60.0
    assert endurance_min == pytest.approx(published_min, rel=0.15)


def test_evaluate_is_vectorized_row_for_row():
    rng = np.random.default_rng(0)
    designs = rng.uniform(MRTA_BOUNDS.xl, MRTA_BOUNDS.xu, size=(64, 6))
    designs[:, 5] = np.rint(designs[:, 5])
    batch = evaluate(designs)
    for i in range(0, 64, 9):
        single = evaluate(designs[i : i + 1])
        np.testing.assert_allclose(single.talents[0], batch.talents[i], rtol=1e-12)
        np.testing.assert_allclose(single.constraints[0], batch.constraints[i], rtol=1e-12)
    assert batch.talents.shape == (64, 3) and batch.constraints.shape == (64, len(CONSTRAINT_NAMES))


def test_mass_build_up_grows_with_every_component():
    base = takeoff_mass_kg(MID_DESIGN)[0]
    for column in range(6):
        bigger = MID_DESIGN.copy()
        bigger[0, column] *= 1.2
        assert takeoff_mass_kg(bigger)[0] > base, f"column {column} adds no mass"


def test_principle_2_monotonic_goodness_each_talent_improves_along_its_resource():
    """Each talent has one direction of improvement, reached by spending a morphological resource:
    more battery -> more range, more packages -> more capacity, higher disk loading -> more speed."""
    battery = evaluate(_vary(3, np.linspace(60, 180, 13))).talents[:, 0]
    assert np.all(np.diff(battery) > 0)
    packages = evaluate(_vary(5, np.arange(2.0, 8.0))).talents[:, 2]
    assert np.all(np.diff(packages) == 1)
    speed = evaluate(_vary(4, np.linspace(0.25, 0.15, 11))).talents[:, 1]
    assert np.all(np.diff(speed) > 0)


def test_principle_4_talents_conflict():
    """Improving one talent costs another somewhere in the design space."""
    more_packages = evaluate(_vary(5, np.arange(2.0, 8.0))).talents
    assert np.all(np.diff(more_packages[:, 0]) < 0), "more packages must cost range"
    smaller_props = evaluate(_vary(4, np.linspace(0.25, 0.15, 11))).talents
    assert np.all(np.diff(smaller_props[:, 0]) < 0), "more speed (disk loading) must cost range"


def test_principle_4_conflict_on_the_front(paper_budget_fronts):
    front = paper_budget_fronts["mrta"]
    assert spearmanr(front["capacity"], front["range_km"]).statistic < -0.5
    for capacity, level in front.groupby("capacity"):
        if len(level) >= 10:
            assert spearmanr(level["range_km"], level["speed_kmh"]).statistic < -0.5, capacity


def test_constraints_flag_overlapping_propellers_and_weak_motors():
    names = list(CONSTRAINT_NAMES)
    overlapping = MID_DESIGN.copy()
    overlapping[0, 4] = 0.295  # diameter + clearance > rail length 0.26 and width 0.30
    g = evaluate(overlapping).constraints[0]
    assert g[names.index("rail_clearance")] > 0 and g[names.index("width_clearance")] > 0
    weak = MID_DESIGN.copy()
    weak[0, 2], weak[0, 5] = 100.0, 7.0
    assert evaluate(weak).constraints[0][names.index("thrust_to_weight")] > 0
    assert np.all(evaluate(MID_DESIGN).constraints[0] <= 0)


def test_srta_bounds_scale_the_upper_bounds_only():
    srta = srta_bounds(3.5)
    assert srta.lower == MRTA_BOUNDS.lower
    np.testing.assert_allclose(srta.xu[:5], MRTA_BOUNDS.xu[:5] * 3.5)
    assert srta.upper[5] == 24.0  # floor(7 x 3.5): whole packages
    with pytest.raises(ValueError):
        srta_bounds(0.5)


def test_bounds_reject_inverted_and_non_positive_limits():
    with pytest.raises(ValueError, match="above its upper bound"):
        MorphologyBounds(lower=(0.3, 0.26, 100, 50, 0.15, 2), upper=(0.2, 0.5, 300, 180, 0.3, 7))
    with pytest.raises(ValueError, match="must be > 0"):
        MorphologyBounds(lower=(0.0, 0.26, 100, 50, 0.15, 2), upper=(0.2, 0.5, 300, 180, 0.3, 7))
