"""Calibration of a score against trial outcomes: does P_F (or any metric) tell the grasps that
lift from those that do not, how sure is that, and what could a perfect predictor reach here?

Pure functions on numbers already measured (no geometry, no physics). The inputs are trials:
``score`` (n,) float (P_F, or any metric; a probability in [0, 1] for the calibration
statistics), ``outcome`` (n,) bool (the trial succeeded), ``part`` (n,) labels (the group inside
which pairs are compared: a part, or a part and method) and ``grasp`` (n,) labels (a grasp is
``(part, grasp)``: several trials of one grasp are its repeats).

The statistics of :func:`calibration_report`:

- **AUC** (pooled): P(score of a success > score of a failure) over all (success, failure)
  pairs of trials, ties 1/2 (the Mann-Whitney U / (n_pos n_neg), exact).
- **AUC within part**: the same, counting only pairs of trials of the same part: concordant
  pairs summed over parts / (success, failure) pairs summed over parts; and each part's own AUC.
  A constant offset between parts changes the pooled AUC, not this one.
- **Spearman**: the rank correlation (average ranks for ties) of each grasp's score (mean over
  its trials) against its empirical success rate (successes / trials), over grasps.
- **Brier**: mean (score - outcome)^2 over trials; over grasps, mean (score - rate)^2.
- **Reliability**: trials binned by score; per bin the count, mean score and success rate with
  its Wilson 95 % interval (trials counted as independent, which repeats of one grasp are not:
  the interval is optimistic where bins hold few grasps).
- **Interval** ``lo, hi``: a cluster bootstrap stratified by part. A resample draws, inside each
  part, as many grasps as the part has, uniformly with replacement, and takes every trial of each
  drawn grasp (a grasp drawn twice counts twice), so trials of one grasp, which share their
  score and much of their fate, move together. The interval is the 2.5 and 97.5 percentiles of
  the statistic over the resamples where it is defined. A resample is an integer multiplicity
  per grasp, and every statistic a weighted sum over cells (distinct (grasp, score) pairs,
  one per grasp for P_F), numpy over blocks of resamples: 1000 resamples of 5000 trials on
  1000 grasps take about 0.5 s of CPU, linear in grasps (and in cells, for a per-trial score).
- **Ceiling** ``mean, lo, hi``: what a perfect predictor would reach on this set: outcomes drawn
  Bernoulli(score) for the same trials (same grasps, same number of trials per grasp), many
  times; the mean and the 2.5 / 97.5 percentiles of each statistic over the draws (1000 draws
  cost about as much as 1000 resamples).

Undefined values are None (null in JSON): an AUC with one class absent, a Spearman with a
constant side, an interval with no defined resample. Everything random comes from the
``numpy.random.Generator`` passed in: the same generator state gives the same numbers.

:func:`stratified_selection` picks a calibration set from a plan. The Wilson interval is
:func:`sim.stats.wilson_interval`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata

from sim.stats import Z95, wilson_interval

__all__ = ["BINS", "DRAWS", "LEVEL", "RESAMPLES", "bin_index", "brier", "calibration",
           "calibration_report", "paired_auc_difference", "reliability_bins", "roc_auc",
           "stratified_selection"]

BINS = 10
RESAMPLES = 1000
DRAWS = 1000
LEVEL = 0.95
_BLOCK = 128  # resamples or draws computed at once: memory is a few _BLOCK x trials arrays;
# fixed (not sized from the data), so the stream of random numbers drawn never depends on it


# ----------------------------------------------------------------------------- inputs


def _labels(labels, count: int) -> np.ndarray:
    """``labels`` (bool or 0/1) as a (count,) bool array; ValueError otherwise."""
    y = np.asarray(labels).reshape(-1)
    if y.dtype != bool:
        if y.size and not np.isin(y, (0, 1)).all():
            raise ValueError("success labels must be booleans or 0/1")
        y = y.astype(bool)
    if len(y) != count:
        raise ValueError(f"{count} scores but {len(y)} success labels")
    return y


def _finite(scores) -> np.ndarray:
    """``scores`` as (N,) float64; ValueError unless finite."""
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if not np.isfinite(s).all():
        raise ValueError("scores must be finite")
    return s


def _scores_labels(p_f, success) -> tuple[np.ndarray, np.ndarray]:
    """``p_f`` as (N,) float64 in [0, 1] and ``success`` as (N,) bool; ValueError otherwise."""
    p = np.asarray(p_f, dtype=np.float64).reshape(-1)
    if not np.isfinite(p).all() or ((p < 0) | (p > 1)).any():
        raise ValueError("p_f must be finite probabilities in [0, 1]")
    return p, _labels(success, len(p))


def _edges(bins) -> np.ndarray:
    """Bin edges: ``bins`` equal bins on [0, 1] for an int, else the given increasing edges."""
    if isinstance(bins, (int, np.integer)) and not isinstance(bins, bool):
        if bins < 1:
            raise ValueError(f"bins must be a positive integer, got {bins!r}")
        return np.arange(bins + 1) / bins  # correctly rounded: 0.3, not 0.30000000000000004
    edges = np.asarray(bins, dtype=np.float64).reshape(-1) if not isinstance(bins, bool) else None
    if edges is None or len(edges) < 2 or not np.isfinite(edges).all() \
            or (np.diff(edges) <= 0).any():
        raise ValueError(f"bins must be a positive integer or at least two increasing edges, "
                         f"got {bins!r}")
    return edges


def bin_index(values, edges) -> np.ndarray:
    """(N,) int: the bin of each value; bin k is ``[edges[k], edges[k+1])``, the last one closed.

    ``values``: (N,) float; ``edges``: (K+1,) increasing. ValueError for a value outside
    ``[edges[0], edges[-1]]``.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    e = np.asarray(edges, dtype=np.float64)
    if ((v < e[0]) | (v > e[-1])).any():
        raise ValueError(f"values must lie in [{e[0]:g}, {e[-1]:g}], the range of the bins")
    return np.minimum(np.searchsorted(e, v, side="right") - 1, len(e) - 2)


# ----------------------------------------------------------------------------- single numbers


def brier(p_f, success) -> float | None:
    """Brier score ``mean((p_f - success)^2)`` in [0, 1] (0 is perfect), None for no trials.

    ``p_f``: (N,) predicted probabilities of success in [0, 1]; ``success``: (N,) bool or 0/1,
    the simulated outcomes (lifted or not).
    """
    p, y = _scores_labels(p_f, success)
    if len(p) == 0:
        return None
    return float(np.mean((p - y) ** 2))


def roc_auc(scores, labels) -> float | None:
    """Area under the ROC curve in [0, 1]: P(score of a positive > score of a negative), ties 1/2.

    ``scores``: (N,) finite floats (here P_F, any monotone score works); ``labels``: (N,) bool or
    0/1. Computed by the Mann-Whitney U statistic with average ranks for ties,
    ``(R_pos - n_pos (n_pos + 1) / 2) / (n_pos n_neg)``, exactly the pair count
    ``(#{s_pos > s_neg} + 0.5 #{s_pos == s_neg}) / (n_pos n_neg)``. None when a class is absent
    (the area is undefined). 0.5 is chance; below 0.5 the score ranks failures higher.
    """
    s = _finite(scores)
    y = _labels(labels, len(s))
    positives = int(y.sum())
    negatives = len(y) - positives
    if positives == 0 or negatives == 0:
        return None
    rank_sum = float(rankdata(s)[y].sum())
    return (rank_sum - positives * (positives + 1) / 2.0) / (positives * negatives)


def reliability_bins(p_f, success, bins=BINS, z: float = Z95) -> list[dict]:
    """The reliability diagram: trials grouped by P_F (or any probability) into bins.

    ``p_f``: (N,) in [0, 1]; ``success``: (N,) bool or 0/1; ``bins``: a count of equal bins on
    [0, 1] (bin k is ``[k / bins, (k + 1) / bins)``, the last one closed: ``p_f == 1.0`` falls in
    it, ``0.0`` in the first) or the increasing edges themselves. Returns one dict per bin in
    order, ``{"lo", "hi", "count", "mean_p_f", "success_rate", "success_lo", "success_hi"}``:
    ``mean_p_f`` is the mean score of the bin's trials, ``success_rate`` their fraction
    succeeded and ``success_lo, success_hi`` its Wilson interval (:func:`wilson_interval`, 95 %
    at the default z); all four None for an empty bin. A calibrated score has ``success_rate``
    close to ``mean_p_f``.
    """
    edges = _edges(bins)
    p, y = _scores_labels(p_f, success)
    k = len(edges) - 1
    index = bin_index(p, edges)
    count = np.bincount(index, minlength=k)
    p_sum = np.bincount(index, weights=p, minlength=k)
    y_sum = np.bincount(index, weights=y.astype(np.float64), minlength=k)
    lo, hi = wilson_interval(y_sum, count, z)

    def known(x, i):
        return float(x) if count[i] else None

    return [{"lo": float(edges[i]), "hi": float(edges[i + 1]), "count": int(count[i]),
             "mean_p_f": known(p_sum[i] / max(count[i], 1), i),
             "success_rate": known(y_sum[i] / max(count[i], 1), i),
             "success_lo": known(lo[i], i), "success_hi": known(hi[i], i)}
            for i in range(k)]


def calibration(p_f, success, bins=BINS) -> dict:
    """The ``calibration`` object of metrics.json: does P_F predict simulated lift success?

    ``p_f``: (N,) planned robustness of every simulated trial (all methods pooled);
    ``success``: (N,) bool, the trial lifted the part. Returns ``{"trials", "positives"
    (successes), "brier", "roc_auc", "bins"}`` (:func:`brier`, :func:`roc_auc`,
    :func:`reliability_bins`). :func:`calibration_report` adds intervals and the ceiling.
    """
    p, y = _scores_labels(p_f, success)
    return {"trials": len(p), "positives": int(y.sum()), "brier": brier(p, y),
            "roc_auc": roc_auc(p, y), "bins": reliability_bins(p, y, bins)}


# ----------------------------------------------------------------------------- the trial set


def _codes(values, count: int, name: str) -> tuple[list, np.ndarray]:
    """The sorted distinct labels of (count,) ``values`` (plain Python values), each row's code."""
    a = np.asarray(values)
    if a.ndim != 1 or len(a) != count:
        raise ValueError(f"{name} must be one label per trial ({count}), got shape {a.shape}")
    names, code = np.unique(a, return_inverse=True)
    return names.tolist(), code.reshape(-1).astype(np.int64)


class _Sums:
    """Sums of the columns of (b, m) arrays by a fixed (m,) int ``index`` in [0, size): one
    ``np.bincount`` over the rows at once, its flat index kept per row count (hot: the bootstrap
    and the ceiling call it for every block)."""

    def __init__(self, index: np.ndarray, size: int):
        self.index, self.size = index, size
        self._flat: dict[int, np.ndarray] = {}
        # one grasp a cell (a score per grasp, as P_F): cells are the grasps, in order
        self._identity = size == len(index) and bool((index == np.arange(size)).all())

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(b, size): ``x`` (b, m) summed by the index."""
        if self._identity:
            return x
        rows = x.shape[0]
        flat = self._flat.get(rows)
        if flat is None:
            flat = self._flat[rows] = (self.index[None, :]
                                       + self.size * np.arange(rows)[:, None]).ravel()
        return np.bincount(flat, weights=x.ravel(), minlength=rows * self.size).reshape(
            rows, self.size)


@dataclass(frozen=True, eq=False)
class _Levels:
    """Items ordered by score inside groups: the distinct (group, score) pairs are the levels.

    level : (m,) int, the level of each item; levels are numbered in order of group, then score
    count : L, the number of levels
    group_starts : (G,) int, the first level of each group (a group's levels are consecutive)
    """

    level: np.ndarray
    count: int
    group_starts: np.ndarray
    sums: _Sums  # (b, m) -> (b, L): summed over the items of each level

    @classmethod
    def of(cls, score: np.ndarray, group: np.ndarray | None = None) -> "_Levels":
        """Levels of (m,) ``score`` inside (m,) int ``group`` (one group when None), m >= 1."""
        group = np.zeros(len(score), dtype=np.int64) if group is None else group
        order = np.lexsort((score, group))
        s, g = score[order], group[order]
        new_group = np.r_[True, g[1:] != g[:-1]]
        new_level = new_group | np.r_[True, s[1:] != s[:-1]]
        level = np.empty(len(score), dtype=np.int64)
        level[order] = np.cumsum(new_level) - 1
        count = int(new_level.sum())
        return cls(level, count, np.flatnonzero(new_group[new_level]), _Sums(level, count))

    def ranks(self, w: np.ndarray) -> np.ndarray:
        """(b, m) average ranks (one group) in the multiset where item i appears w[:, i] times:
        a level of total weight W after V lower ones ranks V + (W + 1) / 2, the mean of the
        ranks V + 1 .. V + W it spans (the ranks of a resample with repeats)."""
        level_w = self.sums(w)
        rank = np.cumsum(level_w, axis=1) - level_w + (level_w + 1) / 2
        return rank[:, self.level]


@dataclass(frozen=True, eq=False)
class _Cells:
    """The trials counted per cell, a distinct (grasp, score) pair: every statistic is a sum
    over cells, with grasp multiplicities (a resample) or drawn successes (the ceiling).

    part_names : sorted distinct part labels (plain Python values)
    grasp_part : (C,) int, the part code of each grasp (grasps numbered by part, then label)
    grasp_trials, grasp_score : (C,) float, each grasp's trials and their mean score
    grasp, score, trials, successes : (m,) each cell's grasp, score and counts
    pooled, within : the cells' levels by score, over all and inside each part
    grasp_levels, rate_levels : the grasps' levels by ``grasp_score`` and by their observed
        success rate (for the Spearman ranks)
    per_grasp : (b, m) over cells -> (b, C) summed into grasps
    """

    part_names: list
    grasp_part: np.ndarray
    grasp_trials: np.ndarray
    grasp_score: np.ndarray
    grasp: np.ndarray
    score: np.ndarray
    trials: np.ndarray
    successes: np.ndarray
    pooled: _Levels
    within: _Levels
    grasp_levels: _Levels
    rate_levels: _Levels
    per_grasp: _Sums

    @property
    def grasps(self) -> int:
        return len(self.grasp_part)

    @classmethod
    def of(cls, score, outcome, part, grasp) -> "_Cells":
        """From (n,) trials, n >= 1 (the inputs of :func:`calibration_report`)."""
        s = _finite(score)
        y = _labels(outcome, len(s))
        part_names, part_code = _codes(part, len(s), "part")
        _, grasp_code = _codes(grasp, len(s), "grasp")
        _, trial_grasp = np.unique(part_code * (int(grasp_code.max()) + 1) + grasp_code,
                                   return_inverse=True)
        trial_grasp = trial_grasp.reshape(-1)
        grasps = int(trial_grasp.max()) + 1
        grasp_part = np.zeros(grasps, dtype=np.int64)
        grasp_part[trial_grasp] = part_code
        cells = _Levels.of(s, trial_grasp)  # a level here is a (grasp, score) pair
        cell_grasp = np.zeros(cells.count, dtype=np.int64)
        cell_grasp[cells.level] = trial_grasp
        cell_score = np.zeros(cells.count)
        cell_score[cells.level] = s
        trials = np.bincount(cells.level, minlength=cells.count).astype(np.float64)
        successes = np.bincount(cells.level, weights=y.astype(np.float64), minlength=cells.count)
        grasp_trials = np.bincount(cell_grasp, weights=trials, minlength=grasps)
        grasp_score = np.bincount(cell_grasp, weights=cell_score * trials,
                                  minlength=grasps) / grasp_trials
        single = np.bincount(cell_grasp, minlength=grasps)[cell_grasp] == 1
        grasp_score[cell_grasp[single]] = cell_score[single]  # exactly its score, for ties
        rate = np.bincount(cell_grasp, weights=successes, minlength=grasps) / grasp_trials
        return cls(part_names, grasp_part, grasp_trials, grasp_score, cell_grasp, cell_score,
                   trials, successes, _Levels.of(cell_score),
                   _Levels.of(cell_score, grasp_part[cell_grasp]), _Levels.of(grasp_score),
                   _Levels.of(rate), _Sums(cell_grasp, grasps))


# ----------------------------------------------------------------------------- kernels


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    """numerator / denominator elementwise, NaN where the denominator is 0."""
    numerator, denominator = np.broadcast_arrays(numerator, denominator)
    return np.divide(numerator, denominator, out=np.full(numerator.shape, np.nan),
                     where=denominator > 0)


def _auc_sums(pos: np.ndarray, neg: np.ndarray, levels: _Levels) -> tuple[np.ndarray, np.ndarray]:
    """Concordant-pair and pair counts per group, ``(b, G)`` each.

    pos, neg : (b, L) weight of successes and of failures at each level (levels in order of
        group, then score). A success beats every failure of its group at a lower level and
        ties (1/2) with those at its own level.
    """
    below = np.cumsum(neg, axis=1) - neg
    sizes = np.diff(np.r_[levels.group_starts, levels.count])
    below -= np.repeat(below[:, levels.group_starts], sizes, axis=1)  # this group's only
    concordant = np.add.reduceat(pos * (below + 0.5 * neg), levels.group_starts, axis=1)
    pairs = (np.add.reduceat(pos, levels.group_starts, axis=1)
             * np.add.reduceat(neg, levels.group_starts, axis=1))
    return concordant, pairs


def _weighted_pearson(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(b,) Pearson correlation of the rows of x and y (b, C) with weights w (b, C); NaN for a
    constant side (of ranks, which are multiples of 1/2: their spread is then exactly 0)."""
    total = w.sum(axis=1, keepdims=True)
    dx = x - (w * x).sum(axis=1, keepdims=True) / total
    dy = y - (w * y).sum(axis=1, keepdims=True) / total
    spread = np.sqrt((w * dx * dx).sum(axis=1) * (w * dy * dy).sum(axis=1))
    return _ratio((w * dx * dy).sum(axis=1), spread)


def _stats(cells: _Cells, success: np.ndarray, failure: np.ndarray, w: np.ndarray,
           rate_ranks: np.ndarray, probability: bool) -> dict[str, np.ndarray]:
    """Every statistic for b resamples or b outcome draws at once: (b,) each, ``per_part``
    (b, P).

    success, failure : (b, m) weight of each cell's successes and failures
    w : (b, C) weight of each grasp (its multiplicity in a resample)
    rate_ranks : (b, C) ranks of the grasps' success rates in the same multiset
    """
    conc, pairs = _auc_sums(cells.pooled.sums(success), cells.pooled.sums(failure), cells.pooled)
    conc_p, pairs_p = _auc_sums(cells.within.sums(success), cells.within.sums(failure),
                                cells.within)
    out = {"auc": _ratio(conc[:, 0], pairs[:, 0]),
           "auc_within_part": _ratio(conc_p.sum(axis=1), pairs_p.sum(axis=1)),
           "per_part": _ratio(conc_p, pairs_p),
           "spearman": _weighted_pearson(cells.grasp_levels.ranks(w), rate_ranks, w)}
    if probability:
        s = cells.score[None]
        out["brier_trials"] = ((success * (s - 1) ** 2 + failure * s ** 2).sum(axis=1)
                               / (success + failure).sum(axis=1))
        rate = _ratio(cells.per_grasp(success), w * cells.grasp_trials)  # NaN: not drawn
        out["brier_rates"] = (np.where(w > 0, w * (cells.grasp_score - rate) ** 2, 0.0)
                              .sum(axis=1) / w.sum(axis=1))
    return out


def _blocks(count: int, compute) -> dict[str, np.ndarray]:
    """``compute(b)`` for blocks of b <= _BLOCK rows until ``count`` rows, concatenated."""
    blocks = [compute(min(_BLOCK, count - start)) for start in range(0, count, _BLOCK)]
    return {key: np.concatenate([blk[key] for blk in blocks]) for key in blocks[0]}


def _observed(cells: _Cells, w: np.ndarray, probability: bool) -> dict[str, np.ndarray]:
    """The statistics of the observed outcomes with grasp multiplicities w (b, C)."""
    on_cells = w[:, cells.grasp]
    return _stats(cells, on_cells * cells.successes, on_cells * (cells.trials - cells.successes),
                  w, cells.rate_levels.ranks(w), probability)


def _resample(cells: _Cells, rng: np.random.Generator, b: int) -> np.ndarray:
    """(b, C) grasp multiplicities of b cluster-bootstrap resamples (stratified by part). The
    draws depend on the parts' grasp counts only, not on the score: two scores of the same
    trials get the same resamples from generators in the same state."""
    # grasps are numbered by part: each part's grasps are consecutive, from members[0]
    drawn = np.concatenate([rng.integers(0, len(members), size=(b, len(members))) + members[0]
                            for members in (np.flatnonzero(cells.grasp_part == p)
                                            for p in range(len(cells.part_names)))], axis=1)
    return np.bincount((drawn + cells.grasps * np.arange(b)[:, None]).ravel(),
                       minlength=b * cells.grasps).reshape(b, cells.grasps).astype(np.float64)


def _bootstrap(cells: _Cells, rng: np.random.Generator, resamples: int,
               probability: bool) -> dict[str, np.ndarray]:
    """Every statistic over ``resamples`` cluster-bootstrap resamples (stratified by part)."""
    return _blocks(resamples, lambda b: _observed(cells, _resample(cells, rng, b), probability))


def _ceiling(cells: _Cells, rng: np.random.Generator, draws: int) -> dict[str, np.ndarray]:
    """Every statistic over ``draws`` draws of outcomes Bernoulli(score) for the same trials
    (drawn as Binomial(trials, score) per cell: the same distribution)."""
    def compute(b: int) -> dict[str, np.ndarray]:
        success = rng.binomial(cells.trials.astype(np.int64), cells.score,
                               size=(b, len(cells.score))).astype(np.float64)
        rate = cells.per_grasp(success) / cells.grasp_trials
        return _stats(cells, success, cells.trials - success, np.ones((b, cells.grasps)),
                      rankdata(rate, axis=1), True)

    return _blocks(draws, compute)


# ----------------------------------------------------------------------------- the report


def _interval(values: np.ndarray, level: float) -> tuple[float | None, float | None]:
    """Percentile interval of the finite values, (None, None) when there are none."""
    finite = values[np.isfinite(values)]
    if not len(finite):
        return None, None
    lo, hi = np.quantile(finite, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def _statistic(value: float, boot: np.ndarray, ceiling: np.ndarray | None, level: float) -> dict:
    """``{"value", "lo", "hi"[, "ceiling"]}`` of one statistic from its value (NaN: undefined),
    its bootstrap values (B,) and its values under perfect-predictor draws (M,), if any."""
    defined = bool(np.isfinite(value))
    lo, hi = _interval(boot, level) if defined else (None, None)
    out = {"value": float(value) if defined else None, "lo": lo, "hi": hi}
    if ceiling is not None:
        finite = ceiling[np.isfinite(ceiling)]
        c_lo, c_hi = _interval(ceiling, level)
        out["ceiling"] = {"mean": float(finite.mean()) if len(finite) else None,
                          "lo": c_lo, "hi": c_hi}
    return out


def _check_run(level: float, **counts) -> None:
    """ValueError unless ``level`` is in (0, 1) and every count (resamples, draws) is an
    integer >= 1."""
    for name, count in counts.items():
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"{name} must be a positive integer, got {count!r}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")


def calibration_report(score, outcome, part, grasp, rng: np.random.Generator, *,
                       probability: bool = True, resamples: int = RESAMPLES, draws: int = DRAWS,
                       bins=BINS, level: float = LEVEL) -> dict:
    """How well a score predicts trial outcomes, with intervals and a perfect-predictor ceiling.

    score : (n,) float, one per trial (P_F of the trial's grasp, or any metric)
    outcome : (n,) bool or 0/1, the trial succeeded
    part : (n,) labels (str or int): pairs are compared inside a part for the within-part AUC
    grasp : (n,) labels (str or int), unique inside a part: trials of one grasp are resampled
        together
    rng : the generator of the bootstrap and of the ceiling's draws (two streams spawned from it)
    probability : the score is a probability in [0, 1] (ValueError otherwise): the Brier scores,
        the reliability bins and the ceilings are computed; False (a ranking-only metric) leaves
        them out
    resamples, draws : bootstrap resamples and perfect-predictor draws (>= 1)
    bins : reliability bins (a count on [0, 1], or edges); level : the interval's coverage

    Returns (plain JSON values; see the module docstring for the definitions)::

        {"trials", "grasps", "parts", "successes", "resamples", "draws",
         "auc", "auc_within_part", "spearman", "brier_trials", "brier_rates":
             {"value", "lo", "hi", "ceiling": {"mean", "lo", "hi"}},
         "per_part": [{"part", "grasps", "trials", "successes", "auc": {...}}],
         "reliability": reliability_bins(score, outcome, bins)}

    ``brier_*``, ``ceiling`` and ``reliability`` only when ``probability``.
    """
    _check_run(level, resamples=resamples, draws=draws)
    if probability:
        _scores_labels(score, outcome)
    keys = ["auc", "auc_within_part", "spearman"]
    keys += ["brier_trials", "brier_rates"] if probability else []
    y = _labels(outcome, len(_finite(score)))
    report = {"trials": len(y), "grasps": 0, "parts": 0, "successes": int(y.sum()),
              "resamples": int(resamples), "draws": int(draws) if probability else None}
    if not len(y):
        _codes(part, 0, "part")  # still one label per trial
        _codes(grasp, 0, "grasp")
        nothing = np.full(1, np.nan)
        report.update({key: _statistic(np.nan, nothing, nothing if probability else None, level)
                       for key in keys}, per_part=[])
    else:
        cells = _Cells.of(score, y, part, grasp)
        report.update(grasps=cells.grasps, parts=len(cells.part_names))
        boot_rng, ceiling_rng = rng.spawn(2)
        point = _observed(cells, np.ones((1, cells.grasps)), probability)
        boot = _bootstrap(cells, boot_rng, int(resamples), probability)
        ceiling = _ceiling(cells, ceiling_rng, int(draws)) if probability else None

        def stat(key: str, column: int | None = None) -> dict:
            def pick(a):
                return a if column is None else a[:, column]
            return _statistic(pick(point[key])[0], pick(boot[key]),
                              None if ceiling is None else pick(ceiling[key]), level)

        def count(weights, p: int) -> int:
            return int(np.bincount(cells.grasp_part, weights=weights,
                                   minlength=len(cells.part_names))[p])

        grasp_successes = cells.per_grasp(cells.successes[None])[0]
        report.update({key: stat(key) for key in keys}, per_part=[
            {"part": name, "grasps": count(None, p), "trials": count(cells.grasp_trials, p),
             "successes": count(grasp_successes, p), "auc": stat("per_part", p)}
            for p, name in enumerate(cells.part_names)])
    if probability:
        report["reliability"] = reliability_bins(score, y, bins)
    return report


def paired_auc_difference(score_a, score_b, outcome, part, grasp, rng: np.random.Generator,
                          *, resamples: int = RESAMPLES, level: float = LEVEL) -> dict:
    """The AUC of ``score_b`` minus that of ``score_a`` on the same trials, with a paired
    interval: both AUCs are computed on every one of the same cluster-bootstrap resamples, and
    the interval is the percentiles of their differences.

    score_a, score_b : (n,) finite floats, two scores of each trial (e.g. P_F and P_S);
    outcome, part, grasp : as :func:`calibration_report`; rng : a generator in the state given
    to :func:`calibration_report` of either score, whose bootstrap (the first of the two
    streams spawned from it) then draws exactly these resamples; resamples >= 1; level.

    Returns ``{"trials", "auc", "auc_within_part": {"value", "lo", "hi"}, "per_part":
    [{"part", "auc": {...}}]}``, None values where either AUC is undefined.
    """
    _check_run(level, resamples=resamples)
    y = _labels(outcome, len(_finite(score_a)))
    if len(_finite(score_b)) != len(y):
        raise ValueError(f"{len(y)} trials of the first score but {len(_finite(score_b))} of "
                         "the second")
    if not len(y):
        nothing = _statistic(np.nan, np.full(1, np.nan), None, level)
        return {"trials": 0, "auc": nothing, "auc_within_part": dict(nothing), "per_part": []}
    cells = [_Cells.of(s, y, part, grasp) for s in (score_a, score_b)]
    keys = ("auc", "auc_within_part", "per_part")

    def difference(w: np.ndarray) -> dict[str, np.ndarray]:
        a, b = (_observed(c, w, False) for c in cells)
        return {key: b[key] - a[key] for key in keys}

    boot_rng = rng.spawn(2)[0]
    point = difference(np.ones((1, cells[0].grasps)))
    boot = _blocks(int(resamples), lambda b: difference(_resample(cells[0], boot_rng, b)))
    return {"trials": len(y),
            **{key: _statistic(point[key][0], boot[key], None, level) for key in keys[:2]},
            "per_part": [{"part": name, "auc": _statistic(point["per_part"][0, p],
                                                          boot["per_part"][:, p], None, level)}
                         for p, name in enumerate(cells[0].part_names)]}


# ----------------------------------------------------------------------------- selection


def stratified_selection(grasp_ids, p_f, per_bin: int, rng: np.random.Generator, *,
                         bins=BINS) -> list:
    """A calibration set from one pose of a plan: up to ``per_bin`` grasps from every P_F bin.

    grasp_ids : (N,) distinct ids (int or str) of the pose's planned grasps (a tau-0 plan, so
        that low P_F is represented)
    p_f : (N,) their P_F in [0, 1]
    per_bin : grasps drawn from each bin (>= 1); a bin with fewer gives all of its grasps
    rng : the generator of the draws (uniform without replacement inside a bin)
    bins : a count of equal bins on [0, 1] (10) or the increasing edges (last bin closed)

    Returns the chosen ids (plain Python values) in the order they have in ``grasp_ids``. Only
    bins with more than ``per_bin`` grasps consume random numbers, in bin order.
    """
    if isinstance(per_bin, bool) or not isinstance(per_bin, (int, np.integer)) or per_bin < 1:
        raise ValueError(f"per_bin must be a positive integer, got {per_bin!r}")
    ids = np.asarray(grasp_ids)
    p = np.asarray(p_f, dtype=np.float64).reshape(-1)
    if ids.ndim != 1 or len(ids) != len(p):
        raise ValueError(f"{len(p)} P_F values but grasp ids of shape {ids.shape}")
    if len(np.unique(ids)) != len(ids):
        raise ValueError("grasp ids must be distinct")
    if not np.isfinite(p).all():
        raise ValueError("p_f must be finite")
    edges = _edges(bins)
    index = bin_index(p, edges)
    chosen = np.zeros(len(p), dtype=bool)
    for k in range(len(edges) - 1):
        members = np.flatnonzero(index == k)
        if len(members) > per_bin:
            members = rng.choice(members, size=per_bin, replace=False)
        chosen[members] = True
    return ids[chosen].tolist()
