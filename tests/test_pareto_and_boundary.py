"""Talent Pareto stage and boundary model (docs/design.md §4)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from codesign_core.io import CorruptFileError
from codesign_core.talents.boundary import TalentBoundary, fit_boundary
from codesign_core.talents.pareto import (
    PARETO_COLUMNS,
    beyond_front_mask,
    derive_run_seeds,
    merge_fronts,
    run_nsga2,
)
from codesign_core.talents.uav_model import MRTA_BOUNDS, evaluate
from codesign_core.vocabulary import TALENT_COLUMNS
from tests.helpers import HAND_MADE


def test_run_seeds_are_deterministic_and_distinct():
    assert derive_run_seeds(7, 6) == derive_run_seeds(7, 6)
    assert len(set(derive_run_seeds(7, 6))) == 6
    assert derive_run_seeds(7, 6) != derive_run_seeds(8, 6)


def test_nsga2_run_is_deterministic_for_its_seed():
    a = run_nsga2(MRTA_BOUNDS, pop_size=16, generations=3, seed=5)
    b = run_nsga2(MRTA_BOUNDS, pop_size=16, generations=3, seed=5)
    assert a.equals(b)


def test_merged_front_is_feasible_non_dominated_and_recomputable(paper_budget_fronts):
    front = paper_budget_fronts["mrta"]
    assert list(front.columns) == list(PARETO_COLUMNS)
    assert front["capacity"].dtype == np.int64 and (front["packages"] == front["capacity"]).all()
    evaluation = evaluate(front[list(PARETO_COLUMNS[:6])].to_numpy(float))
    assert (evaluation.constraints <= 0).all()
    np.testing.assert_allclose(evaluation.talents, front[list(TALENT_COLUMNS)].to_numpy(float), rtol=1e-9)
    talents = front[list(TALENT_COLUMNS)].to_numpy(float)
    assert not beyond_front_mask(talents, talents).any(), "a front point dominates another"
    assert set(front["run"]) == set(range(6)), "every run contributes to the merged front"


def test_front_resembles_the_reference_in_span_and_shape(paper_budget_fronts, reference_front):
    ours, ref = paper_budget_fronts["mrta"], reference_front
    # span (reference: range 4.1-14.8 km, speed 19.8-41.8 km/h, 2-7 packages)
    assert sorted(ours["capacity"].unique()) == sorted(ref["capacity"].unique()) == [2, 3, 4, 5, 6, 7]
    assert 3.0 <= ours["range_km"].min() <= 8.0 and 10.0 <= ours["range_km"].max() <= 17.0
    assert 18.0 <= ours["speed_kmh"].min() <= 32.0 and 35.0 <= ours["speed_kmh"].max() <= 50.0
    # shape: more packages -> less range and more speed, in both fronts
    for front in (ours, ref):
        assert spearmanr(front["capacity"], front["range_km"]).statistic < -0.5
        assert spearmanr(front["capacity"], front["speed_kmh"]).statistic > 0.2
        medians = front.groupby("capacity")["range_km"].median().to_numpy()
        assert np.all(np.diff(medians) < 0)


def test_merge_refuses_when_nothing_is_feasible():
    population = run_nsga2(MRTA_BOUNDS, pop_size=8, generations=1, seed=0)
    population["feasible"] = False
    with pytest.raises(ValueError, match="no feasible design"):
        merge_fronts([population])


# ---------------------------------------------------------------- boundary model
def test_decode_is_exactly_paper_equations_7_and_8():
    y = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.25], [0.3, 0.9]])
    out = HAND_MADE.decode(y)
    r = y[:, 0] * 10.0 + 4.0
    lo, hi = 30.0 - 0.5 * r, 44.0 - r
    np.testing.assert_allclose(out["range_km"], r)
    np.testing.assert_allclose(out["speed_kmh"], y[:, 1] * (hi - lo) + lo)
    np.testing.assert_array_equal(out["capacity"], np.clip(np.floor(12.0 - 0.5 * r), 2, 7))
    assert out["capacity"].dtype == np.int64


def test_decode_clips_outside_the_unit_square_and_rejects_nan():
    np.testing.assert_allclose(HAND_MADE.decode([[-1.0, 2.0]])["range_km"], [4.0])
    with pytest.raises(ValueError):
        HAND_MADE.decode([[np.nan, 0.5]])
    with pytest.raises(ValueError):
        HAND_MADE.decode(np.zeros((3, 3)))


def test_mrta_decoded_talents_stay_on_the_front(paper_budget_fronts):
    front = paper_budget_fronts["mrta"]
    boundary = fit_boundary(front, beyond_front_samples=5000)
    assert boundary.range_min_km == front["range_km"].min() and boundary.range_max_km == front["range_km"].max()
    assert boundary.capacity_r2 > 0.95
    # measured: 5.3 % dominate a Pareto point at all, none by more than 1 % (docs/pareto.md)
    assert boundary.beyond_front_fraction < 0.08
    assert boundary.beyond_front_deep[0] < 0.005  # deeper than 1 %
    lo, hi = boundary.speed_band(front["range_km"].to_numpy())
    inside = ((front["speed_kmh"] >= lo - 1e-6) & (front["speed_kmh"] <= hi + 1e-6)).mean()
    assert 0.8 <= inside <= 0.95  # a 5-95 % band holds ~90 % of the points


def test_the_front_envelope_decodes_every_pareto_point_exactly_and_only_achievable_capacity(
        paper_budget_fronts, tmp_path):
    from codesign_core.talents.pareto import beyond_front_mask

    front = paper_budget_fronts["mrta"]
    surface = fit_boundary(front, beyond_front_samples=2000)
    envelope = fit_boundary(front, beyond_front_samples=2000, capacity_model="front_envelope")
    assert (surface.capacity_model, envelope.capacity_model) == ("surface", "front_envelope")
    r, v, c = (front[k].to_numpy() for k in ("range_km", "speed_kmh", "capacity"))
    assert (envelope.decoded_capacity(r, v) == c).all()  # the floored surface misses a package on many
    assert (surface.decoded_capacity(r, v) < c).mean() > 0.2
    # wherever a Pareto design covers (R, v), the decoded talents are no better than that design's
    y = np.random.default_rng(1).uniform(size=(3000, 2))
    talents = envelope.decode(y)
    points = np.column_stack([talents["range_km"], talents["speed_kmh"], talents["capacity"]])
    covered = ((r[None] >= points[:, :1]) & (v[None] >= points[:, 1:2])).any(axis=1)
    assert covered.mean() > 0.5 and not beyond_front_mask(points[covered], front[["range_km", "speed_kmh",
                                                                                  "capacity"]].to_numpy()).any()
    # the points travel in boundary.json, and a broken one is refused on reading
    envelope.save(tmp_path / "boundary.json")
    assert TalentBoundary.load(tmp_path / "boundary.json") == envelope
    data = json.loads((tmp_path / "boundary.json").read_text())
    data["capacity_envelope"]["points"][0][2] = 2.5
    (tmp_path / "broken.json").write_text(json.dumps(data))
    with pytest.raises(CorruptFileError, match="capacity_envelope"):
        TalentBoundary.load(tmp_path / "broken.json")
    with pytest.raises(ValueError, match="capacity model"):
        fit_boundary(front, capacity_model="convex-hull")
    # the report's front summary names the band and the decoder a run's talents were decoded with
    from codesign_core.reporting.report_sections import front_summary

    assert "Q5 and Q95 lines" in front_summary(front, surface) and "envelope" not in front_summary(front, surface)
    assert "from the front's envelope instead" in front_summary(front, envelope)
    assert f"{len(envelope.capacity_envelope)} corners" in front_summary(front, envelope)


def test_srta_boundary_with_its_lower_quartile_quartic_surface(paper_budget_fronts):
    from codesign_core.config import SrtaCaseConfig

    front, srta = paper_budget_fronts["srta"], SrtaCaseConfig()
    assert (srta.capacity_degree, srta.capacity_quantile) == (4, 0.25)
    paper = fit_boundary(front, capacity_degree=2, beyond_front_samples=5000)
    ours = fit_boundary(front, capacity_degree=4, capacity_quantile=0.25, beyond_front_samples=5000)
    assert ours.capacity_r2 > 0.95
    # measured (any / deeper than 1 % / deeper than 5 %): 6.7 / 1.8 / 0.0 %; the paper's quadratic 31 / 21 / 7 %
    assert ours.beyond_front_deep[0] < 0.03 and ours.beyond_front_deep[1] < 0.002
    assert paper.beyond_front_deep[1] > 0.03


def test_capacity_terms_of_degree_2_are_the_papers():
    from codesign_core.talents.boundary import capacity_features, capacity_terms

    assert capacity_terms(2) == ["1", "R", "v", "R^2", "R*v", "v^2"]
    np.testing.assert_allclose(capacity_features([2.0], [3.0], 2), [[1, 2, 3, 4, 6, 9]])
    assert len(capacity_terms(4)) == 15


def test_boundary_json_round_trip_and_corrupt_files(tmp_path):
    path = tmp_path / "boundary.json"
    HAND_MADE.save(path)
    assert TalentBoundary.load(path) == HAND_MADE
    data = json.loads(path.read_text())
    assert data["capacity_surface"]["terms"] == ["1", "R", "v", "R^2", "R*v", "v^2"]
    for bad in ["", "{not json", "[1, 2]", json.dumps({**data, "schema_version": 99}),
                json.dumps({k: v for k, v in data.items() if k != "speed_band"})]:
        path.write_text(bad)
        with pytest.raises(CorruptFileError):
            TalentBoundary.load(path)
    with pytest.raises(CorruptFileError, match="not found"):
        TalentBoundary.load(tmp_path / "missing.json")


def test_within_tells_decodable_talents():
    inside = HAND_MADE.decode(np.array([[0.5, 0.5]]))
    point = np.array([[inside["range_km"][0], inside["speed_kmh"][0], inside["capacity"][0]]])
    assert HAND_MADE.within(point)[0]
    assert not HAND_MADE.within(point * np.array([[1.0, 1.0, 3.0]]))[0]  # more packages than the surface allows
    assert not HAND_MADE.within(np.array([[20.0, 30.0, 2.0]]))[0]  # beyond the range bounds


def test_boundary_file_keeps_its_layout_and_reads_unmeasured_shares(tmp_path):
    data = HAND_MADE.to_dict()
    assert list(data) == ["schema_version", "kind", "case", "n_pareto_points", "range_km", "speed_band",
                          "capacity_surface", "beyond_front"]
    assert list(data["speed_band"]) == ["quantiles", "degree", "features", "lower_coef", "upper_coef"]
    assert list(data["capacity_surface"]) == ["degree", "fit", "quantile", "terms", "coef", "r2", "min", "max",
                                              "decode"]
    assert list(data["beyond_front"]) == ["definition", "samples", "fraction", "deeper_than"]
    assert json.loads(json.dumps(data)) == data  # plain JSON types only
    unmeasured = dataclasses.replace(HAND_MADE, beyond_front_fraction=float("nan"), beyond_front_deep=())
    unmeasured.save(tmp_path / "b.json")  # NaN shares: written as NaN, read back as not measured
    loaded = TalentBoundary.load(tmp_path / "b.json")
    assert math.isnan(loaded.beyond_front_fraction) and loaded.beyond_front_deep == ()
    broken = dataclasses.replace(HAND_MADE, capacity_min=0)
    assert broken.to_dict()["capacity_surface"]["min"] == 0  # writing never refuses; reading does
    with pytest.raises(CorruptFileError, match="capacity_surface.min/max"):
        TalentBoundary.from_dict(broken.to_dict())


@pytest.mark.parametrize(("section", "key", "value", "message"), [
    (None, "kind", "talent_front", "not a talent boundary file"),
    (None, "extra", 1, "extra: Extra inputs are not permitted"),
    ("range_km", "min", float("nan"), "range_km.min: Input should be a finite number"),
    ("range_km", "min", 20.0, "range_km: min 20.0 exceeds max 14.0"),
    ("speed_band", "quantiles", [0.05], "speed_band.quantiles: List should have at least 2 items"),
    ("speed_band", "degree", 1.5, "speed_band.degree: must be a whole number, got 1.5"),
    ("capacity_surface", "coef", [1.0, 2.0], "capacity_surface.coef: 2 coefficients do not match degree 2"),
    ("capacity_surface", "quantile", 0.0, "capacity_surface.quantile: Input should be greater than 0"),
    ("capacity_surface", "min", True, "capacity_surface.min: must be a whole number, got True"),
    ("beyond_front", "deeper_than", {"0.01": 0.0}, "beyond_front.deeper_than: missing depth 0.05"),
])
def test_boundary_file_errors_are_one_line_and_name_the_file_and_field(tmp_path, section, key, value, message):
    data = HAND_MADE.to_dict()
    (data if section is None else data[section])[key] = value
    path = tmp_path / "boundary.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CorruptFileError) as caught:
        TalentBoundary.load(path)
    assert str(caught.value).startswith(f"{path}: invalid talent boundary: ")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_case_may_widen_its_own_speed_band(paper_budget_fronts):
    """``mrta.speed_quantiles`` overrides ``boundary.speed_quantiles`` for that case's fit alone: the slow
    long-range designs below the Q05 line become reachable."""
    from codesign_core.config import ConfigError, resolve_config

    cfg = resolve_config("quick", None, {"mrta": {"speed_quantiles": [0.005, 0.95]}})
    assert cfg.boundary_settings("mrta")["speed_quantiles"] == [0.005, 0.95]
    assert cfg.boundary_settings("srta")["speed_quantiles"] == [0.05, 0.95]
    front = paper_budget_fronts["mrta"]
    r, v = front["range_km"].to_numpy(), front["speed_kmh"].to_numpy()

    def share_below(levels) -> float:  # of the front's designs, below the band's lower line
        boundary = fit_boundary(front, quantiles=tuple(levels), beyond_front_samples=500)
        return float((boundary.encode(r, v)[:, 1] < 0).mean())

    assert share_below(cfg.boundary_settings("srta")["speed_quantiles"]) > 0.03
    assert share_below(cfg.boundary_settings("mrta")["speed_quantiles"]) < 0.01
    with pytest.raises(ConfigError, match="0 < low < high < 1"):
        resolve_config("quick", None, {"mrta": {"speed_quantiles": [0.5, 0.4]}})
