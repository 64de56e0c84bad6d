"""Small statistics shared by the trial side (per-grasp success rates) and the evaluation
(reliability bins): the Wilson score interval of a binomial rate."""

from __future__ import annotations

import numpy as np

Z95 = 1.959964  # the standard normal's 97.5 % quantile: a two-sided 95 % interval


def wilson_interval(successes, trials, z: float = Z95) -> tuple[np.ndarray, np.ndarray]:
    """The Wilson score interval of a binomial rate: ``(lo, hi)`` float arrays, broadcast shape.

    successes, trials : counts, array-like of the same (broadcastable) shape, 0 <= k <= n
    z : the normal quantile (1.959964 for 95 %)

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = k/n``; lo is 0 at
    k = 0 and hi 1 at k = n exactly; NaN where ``trials`` is 0 (no rate to bound).
    """
    k, n = np.broadcast_arrays(np.asarray(successes, dtype=np.float64),
                               np.asarray(trials, dtype=np.float64))
    if not (np.isfinite(k).all() and np.isfinite(n).all()) or ((k < 0) | (k > n)).any():
        raise ValueError("wilson_interval needs counts with 0 <= successes <= trials")
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        z2n = z * z / n
        centre = (p + z2n / 2) / (1 + z2n)
        half = z / (1 + z2n) * np.sqrt(p * (1 - p) / n + z2n / (4 * n))
    lo = np.where(k == 0, 0.0, np.clip(centre - half, 0.0, 1.0))
    hi = np.where(k == n, 1.0, np.clip(centre + half, 0.0, 1.0))
    empty = n == 0
    return np.where(empty, np.nan, lo), np.where(empty, np.nan, hi)
