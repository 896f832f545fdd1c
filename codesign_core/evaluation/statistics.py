"""Aggregate estimators over training seeds (runs), following Agarwal et al. (2021).

Method: R. Agarwal, M. Schwarzer, P. S. Castro, A. Courville, M. G. Bellemare, "Deep Reinforcement
Learning at the Edge of the Statistical Precipice", NeurIPS 2021 (arXiv:2108.13264), and its library
``rliable`` (https://github.com/google-research/rliable). With few training seeds per policy, a claim
such as "the co-design policy beats the fixed-talent baseline" should rest on

* the **interquartile mean** (IQM) of all run x task scores rather than the mean or the median
  (:func:`interquartile_mean`, rliable's ``aggregate_iqm``);
* **stratified bootstrap** percentile intervals over runs, tasks being the strata
  (:func:`stratified_bootstrap_ci`, rliable's ``StratifiedBootstrap``);
* the **probability of improvement** P(X > Y), a per-task Mann-Whitney U probability averaged over
  tasks (:func:`probability_of_improvement`, :func:`probability_of_improvement_ci`, rliable's
  ``probability_of_improvement`` with ``StratifiedIndependentBootstrap``).

rliable itself is not a dependency (its 1.2.0 release pins ``arch < 8``, which does not import under
pandas 3); this module re-implements the estimators with numpy and scipy only (no Prefect, no Ray).

Conventions (rliable's): the scores of one policy are a float matrix of shape ``(n_runs, n_tasks)``.
A *run* is one training seed of the policy; a *task* is a stratum of the evaluation, here an evaluation
scale or an (scale, instance) cell. Entry ``[i, j]`` is the score of run ``i`` on task ``j``, here a task
completion rate in [0, 1] (the estimators do not require that range, but they refuse NaN and infinite
scores with ``ValueError``). The uncertainty quantified by every interval below is the one over
**training seeds**: runs are resampled, the evaluation cells are held fixed as strata.

Edge cases (the same everywhere):

* ``n_runs == 1``: the stratified bootstrap cannot vary the runs, every resample equals the data, so the
  interval is the point estimate at both ends, ``(point, point)``; it is returned without resampling.
  For the probability of improvement that holds when *both* policies have a single run; if only one has,
  the other is still resampled.
* NaN or infinite scores, arrays that are not 2-d, empty arrays, and score matrices with different
  numbers of tasks raise ``ValueError`` with a one-line message.
* Intervals are deterministic for a given ``seed`` (``numpy.random.Generator(PCG64(seed))``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import numpy as np
import pandas as pd
from scipy import stats

__all__ = [
    "AGGREGATE_COLUMNS",
    "IMPROVEMENT_COLUMNS",
    "aggregate_table",
    "improvement_table",
    "interquartile_mean",
    "mean_score",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "score_matrices",
    "stratified_bootstrap_ci",
    "stratified_bootstrap_samples",
]

#: columns of :func:`aggregate_table`
AGGREGATE_COLUMNS: tuple[str, ...] = (
    "policy", "n_runs", "n_tasks", "iqm", "iqm_low", "iqm_high", "mean", "mean_low", "mean_high",
)
#: columns of :func:`improvement_table`
IMPROVEMENT_COLUMNS: tuple[str, ...] = (
    "reference", "policy", "n_runs_reference", "n_runs", "n_tasks",
    "probability_of_improvement", "poi_low", "poi_high",
)

#: the bootstrap works in chunks of at most this many resampled scores (bounds memory; results depend
#: only on the seed, since the chunking is fixed)
_CHUNK_ELEMENTS = 1 << 22


# --------------------------------------------------------------------------------------------- checks
def _as_scores(scores, name: str = "scores") -> np.ndarray:
    """``scores`` as a finite, non-empty float array of shape (n_runs, n_tasks); ValueError otherwise."""
    try:
        array = np.asarray(scores, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric: {exc}") from None
    if array.ndim != 2:
        raise ValueError(f"{name} must be a 2-d array of shape (n_runs, n_tasks), got shape {array.shape}")
    if array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"{name} must have at least one run and one task, got shape {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        raise ValueError(f"{name} contain NaN or infinite values ({int(bad.sum())} of {array.size} entries)")
    return array


def _check_bootstrap_args(n_resamples: int, confidence: float) -> None:
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"n_resamples must be an integer >= 1, got {n_resamples!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def _same_tasks(x: np.ndarray, y: np.ndarray) -> None:
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"scores_x and scores_y must have the same number of tasks, got {x.shape[1]} and "
                         f"{y.shape[1]}")


# ----------------------------------------------------------------------------------------- estimators
def interquartile_mean(scores) -> float:
    """Interquartile mean (IQM) of a score matrix: the mean of the middle 50 % of all run x task scores.

    ``scores``: shape (n_runs, n_tasks), one row per training run (seed), one column per task (stratum).
    The matrix is flattened and ``scipy.stats.trim_mean(flat, 0.25)`` is returned, i.e. ``int(0.25 * n)``
    of the ``n = n_runs * n_tasks`` scores are cut from each end (8 scores: the mean of the middle 4).
    Identical to rliable's ``aggregate_iqm``. Robust to outlying runs, unlike the mean, and less noisy
    than the median.
    """
    array = _as_scores(scores)
    return float(stats.trim_mean(array, 0.25, axis=None))


def mean_score(scores) -> float:
    """Mean of a score matrix of shape (n_runs, n_tasks): the mean over tasks of the mean over runs
    (rliable's ``aggregate_mean``; equal to the mean of all entries, the matrix being rectangular)."""
    array = _as_scores(scores)
    return float(np.mean(np.mean(array, axis=0)))


def _batched_iqm(batch: np.ndarray) -> np.ndarray:
    """IQM of each (n_runs, n_tasks) matrix of a (B, n_runs, n_tasks) batch -> shape (B,)."""
    return stats.trim_mean(batch.reshape(batch.shape[0], -1), 0.25, axis=1)


def _batched_mean(batch: np.ndarray) -> np.ndarray:
    return batch.mean(axis=1).mean(axis=1)


def _poi_per_task(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(x > y) + 0.5 P(x = y) over all run pairs, per task, for batches.

    ``x``: (..., n_x, n_tasks), ``y``: (..., n_y, n_tasks) -> (..., n_tasks). Computed from mid-ranks of
    the pooled runs: U_x = (rank sum of x) - n_x (n_x + 1) / 2 is the Mann-Whitney U statistic, which
    counts the pairs with x > y plus half the ties; dividing by n_x n_y gives the probability.
    """
    n_x, n_y = x.shape[-2], y.shape[-2]
    ranks = stats.rankdata(np.concatenate([x, y], axis=-2), method="average", axis=-2)
    u_x = ranks[..., :n_x, :].sum(axis=-2) - n_x * (n_x + 1) / 2.0
    return u_x / (n_x * n_y)


def probability_of_improvement(scores_x, scores_y) -> float:
    """Probability of improvement P(X > Y) of policy X over policy Y (rliable's definition).

    ``scores_x``: shape (n_runs_x, n_tasks); ``scores_y``: shape (n_runs_y, n_tasks), the same tasks in
    the same column order (the run counts may differ). For each task, the probability that a random run
    of X scores higher than a random run of Y, ties counting one half,
    ``mean over all run pairs (i, k) of [x_i > y_k] + 0.5 [x_i = y_k]`` (the Mann-Whitney U statistic
    divided by ``n_runs_x * n_runs_y``); the result is the average over tasks. Always
    ``P(X > Y) + P(Y > X) == 1``; 0.5 means no detectable difference. Example: X = [[1], [2]],
    Y = [[1], [0]] -> (0.5 + 1 + 1 + 1) / 4 = 0.875.
    """
    x = _as_scores(scores_x, "scores_x")
    y = _as_scores(scores_y, "scores_y")
    _same_tasks(x, y)
    return float(np.mean(_poi_per_task(x, y)))


# ---------------------------------------------------------------------------------------- bootstrap
def _generator(seed: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seed))


def _stratified_chunks(rng: np.random.Generator, scores: np.ndarray, n_resamples: int,
                       chunk: int) -> Iterator[np.ndarray]:
    """Stratified resamples of ``scores`` (n_runs, n_tasks) in chunks of shape (b, n_runs, n_tasks).

    Entry ``[b, i, j]`` is ``scores[k, j]`` with ``k`` drawn uniformly from the runs, independently for
    every resample ``b``, slot ``i`` and task ``j``: runs are drawn with replacement within each task
    column, so each column of a resample only holds values of that column.
    """
    n_runs, n_tasks = scores.shape
    columns = np.arange(n_tasks)
    for start in range(0, n_resamples, chunk):
        size = min(chunk, n_resamples - start)
        rows = rng.integers(0, n_runs, size=(size, n_runs, n_tasks))
        yield scores[rows, columns]


def _chunk_size(n_resamples: int, elements_per_resample: int) -> int:
    return max(1, min(n_resamples, _CHUNK_ELEMENTS // max(1, elements_per_resample)))


def stratified_bootstrap_samples(scores, n_resamples: int = 2000, seed: int = 0) -> np.ndarray:
    """The stratified bootstrap resamples of ``scores``, shape (n_resamples, n_runs, n_tasks).

    ``scores``: shape (n_runs, n_tasks). Each resample draws ``n_runs`` runs with replacement
    independently within each task column (tasks are strata, as in rliable's ``StratifiedBootstrap``).
    These are exactly the matrices that :func:`stratified_bootstrap_ci` evaluates for the same ``seed``.
    """
    array = _as_scores(scores)
    _check_bootstrap_args(n_resamples, 0.5)
    chunk = _chunk_size(n_resamples, array.size)
    return np.concatenate(list(_stratified_chunks(_generator(seed), array, n_resamples, chunk)), axis=0)


#: statistics with a vectorized form over a batch of resamples (others are applied resample by resample)
_BATCHED: tuple[tuple[Callable, Callable[[np.ndarray], np.ndarray]], ...] = (
    (interquartile_mean, _batched_iqm),
    (mean_score, _batched_mean),
    (np.mean, _batched_mean),
)


def _apply(statistic: Callable, batch: np.ndarray) -> np.ndarray:
    batched = next((fast for known, fast in _BATCHED if statistic is known), None)
    if batched is not None:
        return np.asarray(batched(batch), dtype=float)
    return np.fromiter((float(statistic(sample)) for sample in batch), dtype=float, count=batch.shape[0])


def _bootstrap_distribution(scores: np.ndarray, statistics: Sequence[Callable], n_resamples: int,
                            seed: int) -> np.ndarray:
    """Values of each statistic on the same stratified resamples -> shape (n_resamples, len(statistics))."""
    chunk = _chunk_size(n_resamples, scores.size)
    parts = [np.stack([_apply(statistic, batch) for statistic in statistics], axis=1)
             for batch in _stratified_chunks(_generator(seed), scores, n_resamples, chunk)]
    return np.concatenate(parts, axis=0)


def _percentile_interval(distribution: np.ndarray, confidence: float) -> np.ndarray:
    """Percentile interval per column of a (n_resamples, k) distribution -> shape (2, k)."""
    alpha = (1.0 - float(confidence)) / 2.0
    return np.quantile(distribution, [alpha, 1.0 - alpha], axis=0)


def stratified_bootstrap_ci(scores, statistic: Callable = interquartile_mean, n_resamples: int = 2000,
                            confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Stratified bootstrap percentile interval of ``statistic(scores)`` over training runs.

    ``scores``: shape (n_runs, n_tasks). ``statistic``: maps an (n_runs, n_tasks) matrix to a float
    (e.g. :func:`interquartile_mean`, :func:`mean_score`; these two and ``np.mean`` are evaluated
    vectorized over all resamples, any other callable once per resample). Each of the ``n_resamples``
    resamples draws ``n_runs`` runs with replacement independently within each task column (tasks are
    strata; rliable's ``StratifiedBootstrap``); all resample indices are drawn at once from
    ``numpy.random.Generator(PCG64(seed))``, so the interval is deterministic for a given seed. Returns
    ``(low, high)``, the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of the statistic
    over the resamples.

    With ``n_runs == 1`` every resample equals the data: ``(point, point)`` is returned, with
    ``point = statistic(scores)``, without resampling.
    """
    array = _as_scores(scores)
    _check_bootstrap_args(n_resamples, confidence)
    if array.shape[0] == 1:
        point = float(statistic(array))
        return point, point
    low, high = _percentile_interval(_bootstrap_distribution(array, [statistic], n_resamples, seed),
                                     confidence)[:, 0]
    return float(low), float(high)


def probability_of_improvement_ci(scores_x, scores_y, n_resamples: int = 2000, confidence: float = 0.95,
                                  seed: int = 0) -> tuple[float, float]:
    """Stratified bootstrap percentile interval of :func:`probability_of_improvement` P(X > Y).

    ``scores_x``: (n_runs_x, n_tasks), ``scores_y``: (n_runs_y, n_tasks). Each resample draws the runs of
    X and, independently, the runs of Y with replacement within each task column (rliable's
    ``StratifiedIndependentBootstrap``), and evaluates P(X > Y) on the pair. Deterministic for a given
    ``seed``. Returns ``(low, high)``. If both policies have a single run, the point estimate is returned
    at both ends; if only one has, only the other one varies.
    """
    x = _as_scores(scores_x, "scores_x")
    y = _as_scores(scores_y, "scores_y")
    _same_tasks(x, y)
    _check_bootstrap_args(n_resamples, confidence)
    if x.shape[0] == 1 and y.shape[0] == 1:
        point = probability_of_improvement(x, y)
        return point, point
    rng = _generator(seed)
    chunk = _chunk_size(n_resamples, (x.shape[0] + y.shape[0]) * x.shape[1])
    values = []
    for start in range(0, n_resamples, chunk):
        size = min(chunk, n_resamples - start)
        bx = next(_stratified_chunks(rng, x, size, size))
        by = next(_stratified_chunks(rng, y, size, size))
        values.append(_poi_per_task(bx, by).mean(axis=-1))
    low, high = _percentile_interval(np.concatenate(values)[:, None], confidence)[:, 0]
    return float(low), float(high)


# ------------------------------------------------------------------------------------------- tables
def _task_columns(task_cols: str | Sequence[str]) -> list[str]:
    columns = [task_cols] if isinstance(task_cols, str) else list(task_cols)
    if not columns:
        raise ValueError("task_cols must name at least one column")
    return columns


def score_matrices(frame: pd.DataFrame, policy_col: str = "policy", run_col: str = "run",
                   task_cols: str | Sequence[str] = ("n_tasks", "n_uavs"),
                   score_col: str = "completion_rate") -> dict[object, pd.DataFrame]:
    """Long-format scores -> one (n_runs, n_tasks) score matrix per policy.

    ``frame``: one row per policy x run x task cell (a run is a training seed, a task the evaluation
    cell given by ``task_cols``, e.g. the scale ``("n_tasks", "n_uavs")`` or the scale and the
    ``episode_seed``); several rows in one cell (e.g. several episodes of a scale) are averaged first.
    Returns ``{policy: DataFrame}`` sorted by policy, each indexed by run (sorted) with one column per
    task (sorted; a tuple per column when there are several task columns). Raises ``ValueError`` for
    missing columns, an empty frame, NaN keys or scores, and a policy lacking some run x task cell
    (every run of a policy must be scored on every task).
    """
    tasks = _task_columns(task_cols)
    keys = [policy_col, run_col, *tasks]
    missing = [c for c in [*keys, score_col] if c not in frame.columns]
    if missing:
        raise ValueError(f"frame lacks column(s) {missing}")
    if frame.empty:
        raise ValueError("frame has no rows")
    if frame[keys].isna().any().any():
        raise ValueError(f"frame has NaN in the key columns {keys}")
    scores = pd.to_numeric(frame[score_col], errors="coerce").astype(float)
    if not np.isfinite(scores.to_numpy()).all():
        raise ValueError(f"column '{score_col}' has NaN, infinite or non-numeric scores")
    cells = frame[keys].assign(**{score_col: scores}).groupby(keys, sort=True)[score_col].mean()
    matrices = {}
    for policy, group in cells.groupby(level=policy_col, sort=True):
        matrix = group.droplevel(policy_col).unstack(tasks if len(tasks) > 1 else tasks[0])
        holes = int(matrix.isna().to_numpy().sum())
        if holes:
            raise ValueError(f"policy {policy!r} lacks {holes} of {matrix.size} run x task cells (every run "
                             f"must be scored on every task)")
        matrices[policy] = matrix
    return matrices


def aggregate_table(frame: pd.DataFrame, policy_col: str = "policy", run_col: str = "run",
                    task_cols: str | Sequence[str] = ("n_tasks", "n_uavs"), score_col: str = "completion_rate",
                    n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0) -> pd.DataFrame:
    """IQM and mean of each policy over its training runs, with stratified bootstrap intervals.

    ``frame``: long format, one row per policy x run x task cell (see :func:`score_matrices`; rows
    sharing a cell are averaged). Per policy, the (n_runs, n_tasks) matrix gives ``iqm``
    (:func:`interquartile_mean`) and ``mean`` (:func:`mean_score`), each with the percentile interval
    (``*_low``, ``*_high``) of the stratified bootstrap over **training seeds** (runs), the evaluation
    cells being the strata. Both intervals use the same resamples (every policy the same ``seed``), so
    they equal :func:`stratified_bootstrap_ci` with that seed. A policy with one run gets intervals
    equal to its point estimates. Returns one row per policy (sorted), columns :data:`AGGREGATE_COLUMNS`.
    """
    _check_bootstrap_args(n_resamples, confidence)
    rows = []
    for policy, matrix in score_matrices(frame, policy_col, run_col, task_cols, score_col).items():
        scores = matrix.to_numpy(dtype=float)
        iqm, mean = interquartile_mean(scores), mean_score(scores)
        if scores.shape[0] == 1:
            (iqm_low, mean_low), (iqm_high, mean_high) = (iqm, mean), (iqm, mean)
        else:
            distribution = _bootstrap_distribution(scores, [interquartile_mean, mean_score], n_resamples, seed)
            (iqm_low, mean_low), (iqm_high, mean_high) = _percentile_interval(distribution, confidence)
        rows.append({"policy": policy, "n_runs": scores.shape[0], "n_tasks": scores.shape[1],
                     "iqm": iqm, "iqm_low": float(iqm_low), "iqm_high": float(iqm_high),
                     "mean": mean, "mean_low": float(mean_low), "mean_high": float(mean_high)})
    return pd.DataFrame(rows, columns=list(AGGREGATE_COLUMNS))


def improvement_table(frame: pd.DataFrame, reference_policy, policy_col: str = "policy", run_col: str = "run",
                      task_cols: str | Sequence[str] = ("n_tasks", "n_uavs"), score_col: str = "completion_rate",
                      n_resamples: int = 2000, confidence: float = 0.95, seed: int = 0) -> pd.DataFrame:
    """Probability that ``reference_policy`` improves on each other policy, with its interval.

    ``frame``: long format as for :func:`aggregate_table`. For every other policy Y (sorted), the row
    holds ``probability_of_improvement`` = P(reference > Y) (:func:`probability_of_improvement`; per
    evaluation cell over all pairs of training runs, averaged over cells) and ``poi_low``, ``poi_high``
    from :func:`probability_of_improvement_ci` (stratified bootstrap over the **training seeds** of both
    policies, evaluation cells as strata). Every policy must be scored on the same set of tasks as the
    reference (``ValueError`` otherwise). Columns :data:`IMPROVEMENT_COLUMNS`; no rows when the reference
    is the only policy.
    """
    _check_bootstrap_args(n_resamples, confidence)
    matrices = score_matrices(frame, policy_col, run_col, task_cols, score_col)
    if reference_policy not in matrices:
        raise ValueError(f"reference policy {reference_policy!r} is not in column '{policy_col}'")
    reference = matrices[reference_policy]
    x = reference.to_numpy(dtype=float)
    rows = []
    for policy, matrix in matrices.items():
        if policy == reference_policy:
            continue
        if set(matrix.columns) != set(reference.columns):
            raise ValueError(f"policy {policy!r} is scored on other tasks than the reference "
                             f"{reference_policy!r} ({matrix.shape[1]} vs {reference.shape[1]} tasks)")
        y = matrix[reference.columns].to_numpy(dtype=float)
        low, high = probability_of_improvement_ci(x, y, n_resamples, confidence, seed)
        rows.append({"reference": reference_policy, "policy": policy, "n_runs_reference": x.shape[0],
                     "n_runs": y.shape[0], "n_tasks": x.shape[1],
                     "probability_of_improvement": probability_of_improvement(x, y),
                     "poi_low": low, "poi_high": high})
    return pd.DataFrame(rows, columns=list(IMPROVEMENT_COLUMNS))
