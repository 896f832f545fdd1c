"""codesign_core.evaluation.statistics: rliable-style estimators (IQM, stratified bootstrap, probability of improvement)
checked against values worked out by hand."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from codesign_core.evaluation.statistics import (
    AGGREGATE_COLUMNS,
    IMPROVEMENT_COLUMNS,
    aggregate_table,
    bootstrap_mean_ci,
    crossed_mean_interval,
    improvement_table,
    interquartile_mean,
    mean_score,
    paired_seed_difference,
    probability_of_improvement,
    probability_of_improvement_ci,
    score_matrices,
    stratified_bootstrap_ci,
    stratified_bootstrap_samples,
)


# ------------------------------------------------------------------------------------------------ IQM
def test_iqm_of_eight_values_is_the_mean_of_the_middle_four():
    # sorted: 0.0 0.1 | 0.2 0.3 0.5 0.6 | 0.9 1.0 -> (0.2 + 0.3 + 0.5 + 0.6) / 4 = 0.4
    scores = np.array([[0.9, 0.2], [0.0, 0.5], [1.0, 0.3], [0.1, 0.6]])
    assert interquartile_mean(scores) == pytest.approx(0.4)
    assert mean_score(scores) == pytest.approx(3.6 / 8)


def test_iqm_ignores_an_outlying_run_the_mean_does_not():
    # 4 runs x 2 tasks; one failed run scores 0 everywhere. Sorted: 0 0 | 0.8 0.8 0.8 0.8 | 0.8 0.8
    scores = np.array([[0.8, 0.8], [0.8, 0.8], [0.8, 0.8], [0.0, 0.0]])
    assert interquartile_mean(scores) == pytest.approx(0.8)
    assert mean_score(scores) == pytest.approx(0.6)


def test_iqm_cuts_int_quarter_from_each_end():
    # 10 values: int(2.5) = 2 cut from each end -> mean of 2..7 = 4.5 (scipy.stats.trim_mean's rule)
    scores = np.arange(10.0).reshape(5, 2)
    assert interquartile_mean(scores) == pytest.approx(4.5)


# ------------------------------------------------------------------------------ probability of improvement
def test_probability_of_improvement_single_task_by_hand():
    # pairs (x, y): (1,1) tie 0.5; (1,0) 1; (2,1) 1; (2,0) 1 -> 3.5 / 4
    assert probability_of_improvement([[1], [2]], [[1], [0]]) == pytest.approx(0.875)
    assert probability_of_improvement([[1], [0]], [[1], [2]]) == pytest.approx(0.125)


def test_probability_of_improvement_averages_over_tasks():
    # task 0 as above (0.875); task 1: x = [0, 0], y = [1, 0] -> pairs 0, 0.5, 0, 0.5 -> 0.25
    x = np.array([[1, 0], [2, 0]])
    y = np.array([[1, 1], [0, 0]])
    assert probability_of_improvement(x, y) == pytest.approx((0.875 + 0.25) / 2)


def test_probability_of_improvement_different_run_counts_and_complement():
    # x = [0.5, 0.7, 0.9], y = [0.6, 0.7]: pairs > : (0.7,0.6) (0.9,0.6) (0.9,0.7) = 3, ties: (0.7,0.7) = 1
    x = np.array([[0.5], [0.7], [0.9]])
    y = np.array([[0.6], [0.7]])
    assert probability_of_improvement(x, y) == pytest.approx(3.5 / 6)
    rng = np.random.default_rng(3)
    a, b = rng.integers(0, 4, size=(5, 3)) / 4, rng.integers(0, 4, size=(4, 3)) / 4  # many ties
    assert probability_of_improvement(a, b) + probability_of_improvement(b, a) == pytest.approx(1.0)
    assert probability_of_improvement(a, a) == pytest.approx(0.5)


def test_probability_of_improvement_matches_mann_whitney_u():
    rng = np.random.default_rng(4)
    x, y = rng.integers(0, 5, size=(6, 2)) / 4, rng.integers(0, 5, size=(7, 2)) / 4
    expected = np.mean([stats.mannwhitneyu(x[:, j], y[:, j]).statistic / (6 * 7) for j in range(2)])
    assert probability_of_improvement(x, y) == pytest.approx(expected)


# --------------------------------------------------------------------------------- stratified bootstrap
def _columns_far_apart(n_runs: int, seed: int = 0) -> np.ndarray:
    """Column j holds values in [j, j + 0.1]: column means are far apart."""
    rng = np.random.default_rng(seed)
    return np.arange(3)[None, :] + 0.1 * rng.random((n_runs, 3))


def test_every_resample_keeps_each_column_within_its_own_values():
    scores = _columns_far_apart(6)
    samples = stratified_bootstrap_samples(scores, n_resamples=500, seed=1)
    assert samples.shape == (500, 6, 3)
    for j in range(3):
        assert np.isin(samples[:, :, j], scores[:, j]).all()
        means = samples[:, :, j].mean(axis=1)
        assert (means >= scores[:, j].min()).all() and (means <= scores[:, j].max()).all()
    # not trivial: resamples do differ from the data
    assert not np.all(samples == scores[None])


def test_statistic_sees_the_same_stratified_resamples():
    scores = _columns_far_apart(5)
    seen = []

    def column_means(matrix):
        seen.append(matrix.mean(axis=0))
        return float(matrix.mean())

    stratified_bootstrap_ci(scores, column_means, n_resamples=200, seed=2)
    seen = np.array(seen)
    assert seen.shape == (200, 3)
    assert ((seen >= scores.min(axis=0)) & (seen <= scores.max(axis=0))).all()
    expected = stratified_bootstrap_samples(scores, n_resamples=200, seed=2).mean(axis=1)
    np.testing.assert_allclose(seen, expected)


def test_interval_contains_the_point_is_deterministic_and_matches_generic_path():
    scores = _columns_far_apart(8)
    for statistic in (interquartile_mean, mean_score):
        low, high = stratified_bootstrap_ci(scores, statistic, n_resamples=1000, seed=5)
        assert low <= statistic(scores) <= high
        assert low < high
        assert stratified_bootstrap_ci(scores, statistic, n_resamples=1000, seed=5) == (low, high)
        assert stratified_bootstrap_ci(scores, statistic, n_resamples=1000, seed=6) != (low, high)
        # the vectorized path equals applying the statistic resample by resample
        generic = stratified_bootstrap_ci(scores, lambda m, f=statistic: f(m), n_resamples=200, seed=5)
        assert generic == pytest.approx(stratified_bootstrap_ci(scores, statistic, n_resamples=200, seed=5))


def test_interval_by_hand_two_resamples():
    # 2 runs x 1 task [[0], [1]]: a resample's mean is 0, 0.5 or 1; with confidence close to 1 the
    # interval spans the extreme resamples seen, which for 2000 resamples are 0 and 1
    low, high = stratified_bootstrap_ci([[0.0], [1.0]], mean_score, n_resamples=2000, confidence=0.999)
    assert (low, high) == (0.0, 1.0)


def test_interval_narrows_with_more_runs():
    few = _columns_far_apart(5)
    many = np.tile(few, (10, 1))  # the same empirical distribution per column, 10 x the runs
    low_f, high_f = stratified_bootstrap_ci(few, mean_score, seed=0)
    low_m, high_m = stratified_bootstrap_ci(many, mean_score, seed=0)
    assert high_m - low_m < 0.6 * (high_f - low_f)


def test_columns_are_resampled_independently_not_paired():
    # two identical columns: a paired scheme (the same runs drawn for every task) would keep them equal in
    # every resample; the stratified one draws each column on its own, so they (almost) never are
    scores = np.repeat(np.arange(6.0)[:, None], 2, axis=1)
    samples = stratified_bootstrap_samples(scores, n_resamples=1000, seed=0)
    assert np.mean(np.all(samples[:, :, 0] == samples[:, :, 1], axis=1)) < 0.02


def test_bootstrap_distribution_of_the_mean_matches_its_exact_moments():
    # one task, 10 runs: the bootstrap means have expectation mean(x) and variance var(x, ddof=0) / 10
    x = np.array([0.1, 0.3, 0.35, 0.4, 0.5, 0.55, 0.7, 0.8, 0.9, 1.0])
    means = stratified_bootstrap_samples(x[:, None], n_resamples=4000, seed=3).mean(axis=(1, 2))
    assert means.mean() == pytest.approx(x.mean(), abs=0.005)
    assert means.var() == pytest.approx(x.var() / x.size, rel=0.1)


def test_interval_by_hand_tiny_case():
    # 2 runs x 1 task [[0], [1]]: a resample's mean is 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4, so the
    # 10 % and 90 % quantiles are 0 and 1, the 30 % and 70 % quantiles both 0.5
    assert stratified_bootstrap_ci([[0.0], [1.0]], mean_score, confidence=0.8) == (0.0, 1.0)
    assert stratified_bootstrap_ci([[0.0], [1.0]], mean_score, confidence=0.4) == (0.5, 0.5)
    assert bootstrap_mean_ci([0.0, 1.0], confidence=0.8) == (0.0, 1.0)
    assert bootstrap_mean_ci([0.0, 1.0], confidence=0.4) == (0.5, 0.5)


def _hand_stratified_ci(scores, batched_statistic, n_resamples, confidence, seed):
    """The stratified bootstrap written out: runs drawn with replacement within each task column."""
    rng = np.random.default_rng(seed)
    n_runs, n_tasks = scores.shape
    rows = rng.integers(0, n_runs, size=(n_resamples, n_runs, n_tasks))
    values = batched_statistic(scores[rows, np.arange(n_tasks)])
    return tuple(np.quantile(values, [(1 - confidence) / 2, (1 + confidence) / 2]))


def test_intervals_agree_with_a_hand_written_bootstrap():
    scores = np.random.default_rng(7).random((6, 4))
    by_hand = {interquartile_mean: lambda b: stats.trim_mean(b.reshape(len(b), -1), 0.25, axis=1),
               mean_score: lambda b: b.mean(axis=(1, 2))}
    for statistic, batched in by_hand.items():
        expected = _hand_stratified_ci(scores, batched, 20000, 0.9, seed=11)
        assert stratified_bootstrap_ci(scores, statistic, 20000, 0.9, seed=1) == pytest.approx(expected, abs=0.01)
    x, y = scores, scores[:5] - 0.1
    rng = np.random.default_rng(5)
    columns = np.arange(4)
    poi = [probability_of_improvement(x[rng.integers(0, 6, (6, 4)), columns], y[rng.integers(0, 5, (5, 4)), columns])
           for _ in range(4000)]
    expected = np.quantile(poi, [0.05, 0.95])
    assert probability_of_improvement_ci(x, y, 4000, 0.9, seed=1) == pytest.approx(tuple(expected), abs=0.03)
    values = scores.ravel()
    means = values[np.random.default_rng(2).integers(0, values.size, (20000, values.size))].mean(axis=1)
    assert bootstrap_mean_ci(values, 20000, 0.9, rng=4) == pytest.approx(tuple(np.quantile(means, [0.05, 0.95])),
                                                                         abs=0.005)


def test_intervals_cover_a_known_mean_at_about_their_level():
    # 200 data sets of 8 runs x 3 tasks drawn around a known mean 0.6: the 95 % intervals of the mean
    # cover it about 95 % of the time (a little less: the percentile bootstrap is narrow for few runs),
    # the 50 % intervals about half the time; intervals that were too wide or too narrow would fail
    rng = np.random.default_rng(0)
    hits = {0.95: 0, 0.5: 0}
    for k in range(200):
        scores = 0.6 + rng.normal(0.0, 0.1, size=(8, 3))
        for level in hits:
            low, high = stratified_bootstrap_ci(scores, mean_score, n_resamples=500, confidence=level, seed=k)
            hits[level] += low <= 0.6 <= high
    assert 0.86 <= hits[0.95] / 200 <= 0.99
    assert 0.35 <= hits[0.5] / 200 <= 0.62


def test_degenerate_scores_give_the_point_without_warnings():
    same = np.full((5, 3), 0.7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert stratified_bootstrap_ci(same, interquartile_mean) == (pytest.approx(0.7),) * 2
        assert stratified_bootstrap_ci(same, mean_score) == (mean_score(same),) * 2
        assert probability_of_improvement_ci(same, same) == (0.5, 0.5)
        assert bootstrap_mean_ci(np.full(4, 0.3)) == (np.mean(np.full(4, 0.3)),) * 2
        # constant within each task (every run scores the same per task): resamples equal the data too
        per_task = np.tile([0.2, 0.9, 0.4], (4, 1))
        assert stratified_bootstrap_ci(per_task, mean_score) == (mean_score(per_task),) * 2
        frame = pd.DataFrame({"policy": "A", "run": np.repeat([0, 1, 2], 2), "n_tasks": [50, 100] * 3,
                              "n_uavs": [5, 10] * 3, "completion_rate": 1.0})
        row = aggregate_table(frame).iloc[0]
        assert row["iqm_low"] == row["iqm"] == row["iqm_high"] == 1.0
        assert row["mean_low"] == row["mean"] == row["mean_high"] == 1.0


def test_bootstrap_mean_ci():
    rng = np.random.default_rng(8)
    few, many = rng.random(10), rng.random(200)
    low, high = bootstrap_mean_ci(few)
    assert low < few.mean() < high
    assert bootstrap_mean_ci(few, 2000, rng=3) == bootstrap_mean_ci(few, 2000, rng=3)
    assert bootstrap_mean_ci(few, rng=3) != bootstrap_mean_ci(few, rng=4)
    # one generator for several intervals: consumed, so the second interval uses other resamples
    shared = np.random.default_rng(0)
    assert bootstrap_mean_ci(few, rng=shared) != bootstrap_mean_ci(few, rng=shared)
    low_m, high_m = bootstrap_mean_ci(many)
    assert high_m - low_m < 0.5 * (high - low)  # width shrinks as 1 / sqrt(n)
    assert bootstrap_mean_ci([0.25]) == (0.25, 0.25)
    with pytest.raises(ValueError, match="finite"):
        bootstrap_mean_ci([0.1, np.nan])
    with pytest.raises(ValueError, match="finite"):
        bootstrap_mean_ci([])


def test_single_run_interval_is_the_point_estimate():
    scores = np.array([[0.2, 0.9, 0.4]])
    assert stratified_bootstrap_ci(scores, interquartile_mean) == (interquartile_mean(scores),) * 2
    assert stratified_bootstrap_ci(scores, mean_score) == (pytest.approx(0.5),) * 2
    assert probability_of_improvement_ci([[0.5]], [[0.2]]) == (1.0, 1.0)


def test_probability_of_improvement_ci():
    x = _columns_far_apart(6, seed=1)
    y = x - 0.02
    point = probability_of_improvement(x, y)
    low, high = probability_of_improvement_ci(x, y, n_resamples=1000, seed=3)
    assert 0.0 <= low <= point <= high <= 1.0 and low < high
    assert probability_of_improvement_ci(x, y, n_resamples=1000, seed=3) == (low, high)
    # X dominates Y in every cell: every resample gives 1
    assert probability_of_improvement_ci(x + 1, x, n_resamples=200) == (1.0, 1.0)
    # the reverse comparison brackets the complement 1 - P(X > Y)
    low_y, high_y = probability_of_improvement_ci(y, x, n_resamples=1000, seed=3)
    assert low_y < 1 - point < high_y


def test_probability_of_improvement_ci_one_policy_with_one_run_still_varies_the_other():
    low, high = probability_of_improvement_ci([[0.5]], [[0.0], [0.5], [1.0]], n_resamples=1000)
    assert low < high
    assert low >= 0.0 and high <= 1.0


# -------------------------------------------------------------------------------------------- tables
def _long_frame() -> pd.DataFrame:
    """policy A: 2 runs x 2 scales, 2 episodes per cell; policy B: 2 runs x 2 scales, 1 episode."""
    rows = []
    a = {(0, 50): [0.4, 0.6], (0, 100): [0.3, 0.3], (1, 50): [0.8, 0.8], (1, 100): [0.5, 0.7]}
    for (run, n_tasks), rates in a.items():
        rows += [{"policy": "A", "run": run, "n_tasks": n_tasks, "n_uavs": n_tasks // 10, "completion_rate": r,
                  "episode_seed": k} for k, r in enumerate(rates)]
    b = {(0, 50): 0.2, (0, 100): 0.1, (1, 50): 0.5, (1, 100): 0.4}
    for (run, n_tasks), rate in b.items():
        rows.append({"policy": "B", "run": run, "n_tasks": n_tasks, "n_uavs": n_tasks // 10,
                     "completion_rate": rate, "episode_seed": 0})
    return pd.DataFrame(rows)


def test_score_matrices_average_cells():
    matrices = score_matrices(_long_frame())
    assert list(matrices) == ["A", "B"]
    # A's cells (episodes averaged): run 0 -> (50: 0.5, 100: 0.3); run 1 -> (50: 0.8, 100: 0.6); tasks sorted
    a = matrices["A"]
    assert list(a.columns) == [(50, 5), (100, 10)]
    np.testing.assert_allclose(a.to_numpy(), [[0.5, 0.3], [0.8, 0.6]])


def test_aggregate_table():
    table = aggregate_table(_long_frame(), n_resamples=500, seed=0)
    assert list(table.columns) == list(AGGREGATE_COLUMNS)
    assert list(table["policy"]) == ["A", "B"]
    assert list(table["n_runs"]) == [2, 2] and list(table["n_tasks"]) == [2, 2]
    a, b = table.iloc[0], table.iloc[1]
    # A: values 0.3 0.5 0.6 0.8 -> IQM = mean of the middle 2 = 0.55; mean 0.55
    assert a["iqm"] == pytest.approx(0.55) and a["mean"] == pytest.approx(0.55)
    # B: values 0.1 0.2 0.4 0.5 -> IQM 0.3, mean 0.3
    assert b["iqm"] == pytest.approx(0.3) and b["mean"] == pytest.approx(0.3)
    for row in (a, b):
        assert row["iqm_low"] <= row["iqm"] <= row["iqm_high"]
        assert row["mean_low"] <= row["mean"] <= row["mean_high"]
    # the table's intervals are stratified_bootstrap_ci's for the same seed
    scores = score_matrices(_long_frame())["A"].to_numpy()
    assert (a["iqm_low"], a["iqm_high"]) == pytest.approx(stratified_bootstrap_ci(scores, interquartile_mean,
                                                                                  n_resamples=500, seed=0))
    assert (a["mean_low"], a["mean_high"]) == pytest.approx(stratified_bootstrap_ci(scores, mean_score,
                                                                                    n_resamples=500, seed=0))
    # mean of a resample of [[0.5, 0.3], [0.8, 0.6]] lies in [0.4, 0.7]
    assert 0.4 <= a["mean_low"] and a["mean_high"] <= 0.7


def test_aggregate_table_single_run_and_one_task_column():
    frame = _long_frame().query("run == 0")
    table = aggregate_table(frame, task_cols="n_tasks")
    a = table.iloc[0]
    assert a["n_runs"] == 1 and a["n_tasks"] == 2
    assert a["iqm_low"] == a["iqm"] == a["iqm_high"] == pytest.approx(0.4)


def test_improvement_table():
    frame = _long_frame()
    table = improvement_table(frame, "A", n_resamples=500)
    assert list(table.columns) == list(IMPROVEMENT_COLUMNS)
    assert len(table) == 1
    row = table.iloc[0]
    assert (row["reference"], row["policy"], row["n_runs_reference"], row["n_runs"], row["n_tasks"]) == \
        ("A", "B", 2, 2, 2)
    # scale 50: A = [0.5, 0.8], B = [0.2, 0.5] -> pairs 1, 0.5, 1, 1 = 0.875
    # scale 100: A = [0.3, 0.6], B = [0.1, 0.4] -> pairs 1, 0, 1, 1 = 0.75   -> mean 0.8125
    assert row["probability_of_improvement"] == pytest.approx(0.8125)
    assert row["poi_low"] <= 0.8125 <= row["poi_high"] and row["poi_high"] <= 1.0
    reverse = improvement_table(frame, "B", n_resamples=500).iloc[0]
    assert reverse["probability_of_improvement"] == pytest.approx(1 - 0.8125)
    assert improvement_table(frame.query("policy == 'A'"), "A").empty


# -------------------------------------------------------------------------------------------- errors
@pytest.mark.parametrize("call", [
    lambda bad: interquartile_mean(bad),
    lambda bad: mean_score(bad),
    lambda bad: stratified_bootstrap_ci(bad, interquartile_mean),
    lambda bad: probability_of_improvement(bad, np.zeros((2, 2))),
    lambda bad: probability_of_improvement_ci(np.zeros((2, 2)), bad),
])
def test_nan_scores_are_refused(call):
    bad = np.array([[0.5, np.nan], [0.2, 0.3]])
    with pytest.raises(ValueError, match="NaN"):
        call(bad)


def test_shape_errors():
    with pytest.raises(ValueError, match="same number of tasks"):
        probability_of_improvement(np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="same number of tasks"):
        probability_of_improvement_ci(np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="2-d"):
        interquartile_mean([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="at least one run"):
        stratified_bootstrap_ci(np.zeros((0, 2)), mean_score)
    with pytest.raises(ValueError, match="n_resamples"):
        stratified_bootstrap_ci(np.zeros((2, 2)), mean_score, n_resamples=0)
    with pytest.raises(ValueError, match="confidence"):
        stratified_bootstrap_ci(np.zeros((2, 2)), mean_score, confidence=1.5)


def test_table_errors():
    frame = _long_frame()
    with pytest.raises(ValueError, match="NaN"):
        aggregate_table(frame.assign(completion_rate=frame["completion_rate"].where(frame.index != 0)))
    with pytest.raises(ValueError, match="lacks 1 of 4"):
        aggregate_table(frame.drop(index=frame.index[(frame.policy == "B") & (frame.run == 1)
                                                     & (frame.n_tasks == 50)]))
    with pytest.raises(ValueError, match="lacks column"):
        aggregate_table(frame, run_col="training_seed")
    with pytest.raises(ValueError, match="reference policy 'C'"):
        improvement_table(frame, "C")
    other_tasks = frame[~((frame.policy == "B") & (frame.n_tasks == 100))]
    with pytest.raises(ValueError, match="other tasks"):
        improvement_table(other_tasks, "A")


def test_adding_a_policy_moves_no_other_policy_s_interval():
    import pandas as pd

    from codesign_core.evaluation.harness import paired_difference, summarize

    rng = np.random.default_rng(4)

    def rows(policy: str) -> pd.DataFrame:
        return pd.DataFrame({"policy": policy, "n_tasks": 50, "n_uavs": 5, "episode_seed": np.arange(40),
                             "completion_rate": rng.uniform(0.7, 0.95, 40), "reachability_bound": 48})

    table = pd.concat([rows("codesign"), rows("nearest")], ignore_index=True)
    wider = pd.concat([table, rows("codesign@best-of-8"), rows("baseline-a")], ignore_index=True)
    before, after = summarize(table).set_index("policy"), summarize(wider).set_index("policy")
    pd.testing.assert_frame_equal(before, after.loc[before.index])
    pd.testing.assert_frame_equal(paired_difference(table, "codesign", "nearest"),
                                  paired_difference(wider, "codesign", "nearest"))


# ---------------------------------------------------------------- the paired difference over seeds x instances
def _crossed_differences(rng, seed_sd: float, instance_sd: float, noise_sd: float, seeds: int = 3,
                         instances: int = 100, mean: float = 0.02) -> np.ndarray:
    """Simulated paired differences (seeds, instances): a mean, a training-seed effect shared by every instance,
    an instance effect shared by every seed, and noise."""
    return (mean + seed_sd * rng.standard_normal((seeds, 1)) + instance_sd * rng.standard_normal((1, instances))
            + noise_sd * rng.standard_normal((seeds, instances)))


@pytest.mark.parametrize("seed_sd, instance_sd, noise_sd", [
    (0.012, 0.05, 0.05),   # seeds that differ as the single robot's (+0.037 / +0.034 / +0.011)
    (0.03, 0.02, 0.05),    # the seeds dominate
    (0.0, 0.05, 0.05),     # seeds that agree: the instances dominate
    (0.012, 0.0, 0.05),    # no instance effect
])
def test_paired_difference_interval_covers_the_mean_over_new_seeds_and_instances(seed_sd, instance_sd, noise_sd):
    rng, trials, hits = np.random.default_rng(11), 1000, 0
    for _ in range(trials):
        low, high, _, _ = crossed_mean_interval(_crossed_differences(rng, seed_sd, instance_sd, noise_sd))
        hits += low <= 0.02 <= high
    assert hits / trials >= 0.90


def test_paired_difference_interval_widens_with_a_seed_effect_the_instances_do_not_show():
    # three seeds, 100 instances each, no instance noise at all: seeds at +0.037, +0.034, +0.011
    per_seed = np.array([0.037, 0.034, 0.011])
    rows = [{"policy": policy, "training_seed": s, "n_tasks": 50, "n_uavs": 1, "episode_seed": i,
             "completion_rate": 0.5 + (per_seed[s] if policy == "A" else 0.0)}
            for policy in ("A", "B") for s in range(3) for i in range(100)]
    result = paired_seed_difference(pd.DataFrame(rows), "A", "B")
    assert result["seeds"] == 3 and result["instances"] == 100 and result["pairs"] == 300
    assert result["mean_difference"] == pytest.approx(per_seed.mean())
    half = stats.t.ppf(0.975, 2) * per_seed.std(ddof=1) / np.sqrt(3)  # the t interval over the 3 seed means
    assert (result["ci_low"], result["ci_high"]) == pytest.approx((per_seed.mean() - half, per_seed.mean() + half))
    assert result["ci_low"] < 0.011 and result["ci_high"] > 0.037  # not the +-0.0015 of averaging seeds away


def test_crossed_interval_edge_cases():
    low, high, se, _ = crossed_mean_interval(np.full((3, 5), 0.25))
    assert (low, high, se) == (0.25, 0.25, 0.0)
    one_seed = np.array([[0.0, 0.1, 0.2, 0.3]])
    low, high, se, dof = crossed_mean_interval(one_seed)  # the instances' t interval
    assert dof == pytest.approx(3) and se == pytest.approx(one_seed.std(ddof=1) / 2)
    with pytest.raises(ValueError):
        crossed_mean_interval(np.array([[np.nan, 0.1]]))
