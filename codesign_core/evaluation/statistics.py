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
pandas 3); this module re-implements the estimators with numpy and scipy only (no Prefect, no Ray). The
resampling is ``scipy.stats.bootstrap``'s (``method="percentile"``, as rliable): the stratified bootstrap
is its multi-sample form, one sample per task column resampled independently (``paired=False``), the
statistic evaluated on the columns side by side (:func:`stratified_bootstrap_ci`);
:func:`bootstrap_mean_ci` is the plain one-sample percentile interval of a mean.

Conventions (rliable's): the scores of one policy are a float matrix of shape ``(n_runs, n_tasks)``.
A *run* is one training seed of the policy; a *task* is a stratum of the evaluation, here an evaluation
scale or an (scale, instance) cell. Entry ``[i, j]`` is the score of run ``i`` on task ``j``, here a task
completion rate in [0, 1] (the estimators do not require that range, but they refuse NaN and infinite
scores with ``ValueError``). The uncertainty quantified by every interval below is the one over
**training seeds**: runs are resampled, the evaluation cells are held fixed as strata.

Edge cases (the same everywhere):

* ``n_runs == 1``: the stratified bootstrap cannot vary the runs, every resample equals the data, so the
  interval is the point estimate at both ends, ``(point, point)``; it is returned without resampling
  (``scipy.stats.bootstrap`` refuses samples of one value). The same holds, exactly, when every run scores
  the same on each task (degenerate data, e.g. identical scores). For the probability of improvement that
  holds when *both* policies are so; if only one is, the other is still resampled.
* NaN or infinite scores, arrays that are not 2-d, empty arrays, and score matrices with different
  numbers of tasks raise ``ValueError`` with a one-line message.
* Intervals are deterministic for a given ``seed`` (``numpy.random.Generator(PCG64(seed))``).
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

__all__ = [
    "AGGREGATE_COLUMNS",
    "IMPROVEMENT_COLUMNS",
    "aggregate_table",
    "bootstrap_mean_ci",
    "crossed_mean_interval",
    "improvement_table",
    "interquartile_mean",
    "mean_score",
    "paired_seed_difference",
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
#: the instance of a row of an evaluation table, by which :func:`paired_seed_difference` pairs two policies
PAIRED_CELL_COLUMNS: tuple[str, ...] = ("n_tasks", "n_uavs", "episode_seed")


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
    from scipy import stats  # here, not at the top: scipy.stats takes 0.5 s to import
    return float(stats.trim_mean(array, 0.25, axis=None))


def mean_score(scores) -> float:
    """Mean of a score matrix of shape (n_runs, n_tasks): the mean over tasks of the mean over runs
    (rliable's ``aggregate_mean``; equal to the mean of all entries, the matrix being rectangular)."""
    array = _as_scores(scores)
    return float(np.mean(np.mean(array, axis=0)))


def _batched_iqm(batch: np.ndarray) -> np.ndarray:
    """IQM of each (n_runs, n_tasks) matrix of a (B, n_runs, n_tasks) batch -> shape (B,)."""
    from scipy import stats  # here, not at the top: scipy.stats takes 0.5 s to import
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
    from scipy import stats  # here, not at the top: scipy.stats takes 0.5 s to import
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


def group_generator(seed: int, *key) -> np.random.Generator:
    """A generator of its own for one group of a table (``key``: e.g. policy, task count, team size), from
    the table's ``seed``: a group's interval does not depend on which other groups the table holds."""
    label = "/".join(str(part) for part in key).encode()
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), zlib.crc32(label)])))


def _chunk_size(n_resamples: int, elements_per_resample: int) -> int:
    return max(1, min(n_resamples, _CHUNK_ELEMENTS // max(1, elements_per_resample)))


def _percentile_bootstrap(samples: Sequence[np.ndarray], statistic: Callable[..., np.ndarray], n_resamples: int,
                          confidence: float, rng: np.random.Generator, batch: int | None = None) -> np.ndarray:
    """``scipy.stats.bootstrap`` percentile interval of a vectorized statistic of independent 1-d samples.

    Each sample is resampled with replacement, independently of the others (``paired=False``), to its own
    size; ``statistic(*resampled, axis=-1)`` gets arrays of shape (batch, n_i) and returns shape (batch,) or
    (k, batch). Returns ``[low, high]`` (shape (2,) or (2, k)): the ``(1 -/+ confidence) / 2`` quantiles
    (linear interpolation, as ``np.quantile``) of the statistic over the resamples. Every sample must hold
    two or more values (scipy refuses fewer; callers hold single values fixed instead).
    """
    from scipy import stats  # here, not at the top: scipy.stats takes 0.5 s to import
    result = stats.bootstrap(tuple(samples), statistic, n_resamples=n_resamples, batch=batch, vectorized=True,
                             paired=False, axis=-1, confidence_level=float(confidence), method="percentile",
                             rng=rng)
    return np.array([result.confidence_interval.low, result.confidence_interval.high], dtype=float)


def bootstrap_mean_ci(values, n_resamples: int = 2000, confidence: float = 0.95,
                      rng: np.random.Generator | int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of a 1-d sample (``scipy.stats.bootstrap``).

    ``values``: the sample (e.g. one policy's completion per episode, or paired differences); NaN and
    infinite values raise ``ValueError``. ``rng``: a ``numpy.random.Generator`` (consumed, so that a caller
    drawing several intervals from one generator gets distinct resamples) or an integer seed
    (``numpy.random.Generator(PCG64(seed))``). A sample of one value, or of identical values, has every
    resample equal to itself: ``(mean, mean)`` is returned without resampling (scipy refuses a sample of
    one value).
    """
    array = np.asarray(values, dtype=float).ravel()
    if array.size < 1 or not np.isfinite(array).all():
        raise ValueError(f"values must be a non-empty sample of finite numbers, got {array.size} values")
    _check_bootstrap_args(n_resamples, confidence)
    if np.all(array == array[0]):
        point = float(np.mean(array))
        return point, point
    rng = rng if isinstance(rng, np.random.Generator) else _generator(int(rng))
    low, high = _percentile_bootstrap([array], np.mean, n_resamples, confidence, rng,
                                      _chunk_size(n_resamples, array.size))
    return float(low), float(high)


def _fixed(scores: np.ndarray) -> bool:
    """Whether every stratified resample of ``scores`` equals ``scores`` (one run, or every column constant)."""
    return bool(np.all(scores == scores[0]))


def _stratified(scores: np.ndarray, statistic: Callable[[np.ndarray], np.ndarray], n_resamples: int,
                confidence: float, seed: int) -> np.ndarray:
    """Stratified bootstrap of ``statistic`` through ``scipy.stats.bootstrap`` -> ``[low, high]`` per value.

    The stratified bootstrap (rliable's ``StratifiedBootstrap``) draws, for every resample, ``n_runs`` runs
    with replacement independently within each task column. That is scipy's multi-sample bootstrap with
    each task column as one sample and ``paired=False`` (each sample resampled independently, to its own
    size); the statistic sees the resampled columns side by side again, as a (n_runs, n_tasks) matrix.
    ``statistic`` maps a batch of shape (b, n_runs, n_tasks) to (b,) or (k, b). Resamples are processed in
    batches of at most ``_CHUNK_ELEMENTS`` scores (a fixed function of the shape, so results depend only on
    the seed).
    """

    def on_matrices(*columns: np.ndarray, axis: int = -1) -> np.ndarray:
        matrices = np.stack(columns, axis=-1)  # (..., n_runs, n_tasks)
        flat = matrices.reshape(-1, *matrices.shape[-2:])
        values = np.asarray(statistic(flat), dtype=float)
        return values.reshape(*values.shape[:-1], *matrices.shape[:-2])

    return _percentile_bootstrap(list(scores.T), on_matrices, n_resamples, confidence, _generator(seed),
                                 _chunk_size(n_resamples, scores.size))


def stratified_bootstrap_samples(scores, n_resamples: int = 2000, seed: int = 0) -> np.ndarray:
    """The stratified bootstrap resamples of ``scores``, shape (n_resamples, n_runs, n_tasks).

    ``scores``: shape (n_runs, n_tasks). Each resample draws ``n_runs`` runs with replacement
    independently within each task column (tasks are strata, as in rliable's ``StratifiedBootstrap``).
    These are exactly the matrices that :func:`stratified_bootstrap_ci` evaluates for the same ``seed``:
    they are recorded from the same ``scipy.stats.bootstrap`` call. With one run (or constant columns)
    every resample is the data.
    """
    array = _as_scores(scores)
    _check_bootstrap_args(n_resamples, 0.5)
    if _fixed(array):
        return np.repeat(array[None], n_resamples, axis=0)
    seen: list[np.ndarray] = []

    def record(batch: np.ndarray) -> np.ndarray:
        seen.append(batch.copy())
        return batch.mean(axis=(1, 2))

    _stratified(array, record, n_resamples, 0.5, seed)
    return np.concatenate(seen, axis=0)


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


def _stratified_intervals(scores: np.ndarray, statistics: Sequence[Callable], n_resamples: int,
                          confidence: float, seed: int) -> np.ndarray:
    """Percentile intervals of several statistics on the same stratified resamples -> shape (2, k)."""
    if _fixed(scores):
        points = np.array([float(statistic(scores)) for statistic in statistics])
        return np.stack([points, points])
    return _stratified(scores, lambda batch: np.stack([_apply(s, batch) for s in statistics]), n_resamples,
                       confidence, seed)


def stratified_bootstrap_ci(scores, statistic: Callable = interquartile_mean, n_resamples: int = 2000,
                            confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Stratified bootstrap percentile interval of ``statistic(scores)`` over training runs.

    ``scores``: shape (n_runs, n_tasks). ``statistic``: maps an (n_runs, n_tasks) matrix to a float
    (e.g. :func:`interquartile_mean`, :func:`mean_score`; these two and ``np.mean`` are evaluated
    vectorized over all resamples, any other callable once per resample). Each of the ``n_resamples``
    resamples draws ``n_runs`` runs with replacement independently within each task column (tasks are
    strata; rliable's ``StratifiedBootstrap``): ``scipy.stats.bootstrap`` with one sample per task column,
    ``paired=False``, ``method="percentile"``, ``rng=numpy.random.Generator(PCG64(seed))``, so the interval
    is deterministic for a given seed. Returns ``(low, high)``, the ``(1 - confidence) / 2`` and
    ``(1 + confidence) / 2`` quantiles of the statistic over the resamples.

    With ``n_runs == 1`` (or when every run scores the same on each task) every resample equals the data:
    ``(point, point)`` is returned, with ``point = statistic(scores)``, without resampling.
    """
    array = _as_scores(scores)
    _check_bootstrap_args(n_resamples, confidence)
    low, high = _stratified_intervals(array, [statistic], n_resamples, confidence, seed)[:, 0]
    return float(low), float(high)


def probability_of_improvement_ci(scores_x, scores_y, n_resamples: int = 2000, confidence: float = 0.95,
                                  seed: int = 0) -> tuple[float, float]:
    """Stratified bootstrap percentile interval of :func:`probability_of_improvement` P(X > Y).

    ``scores_x``: (n_runs_x, n_tasks), ``scores_y``: (n_runs_y, n_tasks). Each resample draws the runs of
    X and, independently, the runs of Y with replacement within each task column (rliable's
    ``StratifiedIndependentBootstrap``), and evaluates P(X > Y) on the pair: ``scipy.stats.bootstrap`` with
    the ``2 * n_tasks`` columns as independent samples (``paired=False``, ``method="percentile"``).
    Deterministic for a given ``seed``. Returns ``(low, high)``. If both policies have a single run (or
    constant columns), the point estimate is returned at both ends; if only one has, only the other one
    varies (it is held fixed outside the resampling).
    """
    x = _as_scores(scores_x, "scores_x")
    y = _as_scores(scores_y, "scores_y")
    _same_tasks(x, y)
    _check_bootstrap_args(n_resamples, confidence)
    fixed_x, fixed_y = _fixed(x), _fixed(y)
    if fixed_x and fixed_y:
        point = probability_of_improvement(x, y)
        return point, point
    n_tasks = x.shape[1]

    def poi(*columns: np.ndarray, axis: int = -1) -> np.ndarray:
        bx = x if fixed_x else np.stack(columns[:n_tasks], axis=-1)
        by = y if fixed_y else np.stack(columns[-n_tasks:], axis=-1)
        batch = np.broadcast_shapes(bx.shape[:-2], by.shape[:-2])
        bx, by = np.broadcast_to(bx, batch + bx.shape[-2:]), np.broadcast_to(by, batch + by.shape[-2:])
        return _poi_per_task(bx, by).mean(axis=-1)

    columns = ([] if fixed_x else list(x.T)) + ([] if fixed_y else list(y.T))
    low, high = _percentile_bootstrap(columns, poi, n_resamples, confidence, _generator(seed),
                                      _chunk_size(n_resamples, (x.shape[0] + y.shape[0]) * n_tasks))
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
        (iqm_low, mean_low), (iqm_high, mean_high) = _stratified_intervals(
            scores, [interquartile_mean, mean_score], n_resamples, confidence, seed)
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


def paired_seed_difference(evaluation: pd.DataFrame, reference: str, other: str, n_resamples: int = 2000,
                           confidence: float = 0.95, seed: int = 0,
                           cells: Sequence[str] = PAIRED_CELL_COLUMNS) -> dict[str, float]:
    """Mean of ``reference - other`` over the same (training seed, instance) pairs, with a t interval of the
    crossed design.

    Rows sharing a (training seed, cell) are averaged first; both policies must cover the same pairs
    (``ValueError`` otherwise). The differences form a (seeds S, instances I) matrix ``d``: every training
    seed plays every instance, so a seed's effect is shared by all instances and an instance's by all seeds
    (a two-way crossed design, ``d[s, i] = mu + a_s + b_i + e_si``). The estimand is ``mu``, the mean over new
    training seeds *and* new instances, so the interval must carry both sources:

        SE^2 = var(seed means) / S + var(instance means) / I          (sample variances, ddof 1)

    (an unbiased moment estimate of ``var(a)/S + var(b)/I`` plus, counted twice, the small ``var(e)/(S I)``:
    conservative; never below the interaction's mean square over S I, which seed and instance means can
    cancel), with the Welch-Satterthwaite degrees of freedom of the two terms and Student's t. With
    3 seeds and a large seed effect the interval widens to t(2) = 4.30 standard errors; with seeds that
    agree it is the instances' t interval. Why not a bootstrap: resampling 3 seeds cannot see a seed variance
    larger than the 3 seeds show (the bootstrap variance of a mean of S draws is (S - 1)/S = 2/3 of the
    unbiased one), so a crossed percentile interval covered 91 % and 78 % at nominal 95 % in two simulated
    regimes (seed sd 0.012 and 0.03 against instance sd 0.05 and 0.02, noise 0.05, 3 seeds, 100 instances), and
    the former two-stage bootstrap, which redrew the seeds inside every instance and so averaged the seed effect
    away, 83 % and 37 %;
    ``tests/test_statistics.py`` simulates seed effects and instance noise and requires >= 90 %.

    With one training seed only the instances vary (the interval says nothing of other seeds); with one
    instance only the seeds do. ``n_resamples`` and ``seed`` are accepted for the callers' uniform signature
    and do not change the (closed-form) result. Returns ``{"pairs", "seeds", "instances", "mean_difference",
    "ci_low", "ci_high", "standard_error", "dof"}``.
    """
    del n_resamples, seed
    keys = ["training_seed", *cells]
    means_by_pair = evaluation.groupby(["policy", *keys], sort=True)["completion_rate"].mean()
    x, y = means_by_pair.loc[reference], means_by_pair.loc[other]
    if not x.index.equals(y.index):
        raise ValueError(f"{reference!r} and {other!r} are not scored on the same (training seed, "
                         f"instance) pairs ({len(x)} vs {len(y)})")
    difference = (x - y).unstack(list(cells))  # (seeds, cells)
    if difference.isna().any().any():
        raise ValueError(f"some training seed of {reference!r} lacks an instance the others have")
    low, high, se, dof = crossed_mean_interval(difference.to_numpy(dtype=float), confidence)
    n_seeds, n_cells = difference.shape
    return {"pairs": int(difference.size), "seeds": int(n_seeds), "instances": int(n_cells),
            "mean_difference": float(difference.to_numpy().mean()), "ci_low": low, "ci_high": high,
            "standard_error": se, "dof": dof}


def crossed_mean_interval(matrix, confidence: float = 0.95) -> tuple[float, float, float, float]:
    """The t interval of the grand mean of ``matrix`` (S training seeds, I instances), every seed having played
    every instance: ``(low, high, standard_error, degrees_of_freedom)``; see :func:`paired_seed_difference`
    for the estimator and why it is not a bootstrap. A matrix of one value gives ``(x, x, 0, inf)``."""
    from scipy import stats

    matrix = _as_scores(matrix, "matrix")
    _check_bootstrap_args(1, confidence)
    n_seeds, n_cells = matrix.shape
    seed_term = matrix.mean(axis=1).var(ddof=1) / n_seeds if n_seeds > 1 else 0.0
    cell_term = matrix.mean(axis=0).var(ddof=1) / n_cells if n_cells > 1 else 0.0
    spread = ((seed_term ** 2 / (n_seeds - 1) if n_seeds > 1 else 0.0)
              + (cell_term ** 2 / (n_cells - 1) if n_cells > 1 else 0.0))
    dof = (seed_term + cell_term) ** 2 / spread if spread > 0 else float("inf")
    if n_seeds > 1 and n_cells > 1:  # never below the interaction's own share, which the means can cancel
        residual = matrix - matrix.mean(axis=1, keepdims=True) - matrix.mean(axis=0, keepdims=True) + matrix.mean()
        interaction = float((residual ** 2).sum()) / ((n_seeds - 1) * (n_cells - 1)) / matrix.size
        if interaction > seed_term + cell_term:
            seed_term, cell_term, dof = interaction, 0.0, float((n_seeds - 1) * (n_cells - 1))
    standard_error = float(np.sqrt(seed_term + cell_term))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, dof)) * standard_error if standard_error > 0 else 0.0
    mean = float(matrix.mean())
    return mean - half, mean + half, standard_error, float(dof)
