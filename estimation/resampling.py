"""Importance weights and resampling for particle filters, vectorised and seeded.

* :func:`normalise` turns log-weights into weights that sum to 1 (the log of their sum is
  what a filter needs for the data's likelihood).
* :func:`effective_sample_size`, ``1 / sum(w^2)``: N for equal weights, 1 when one particle
  holds all the weight. A filter resamples when it falls below a fraction of N.
* :func:`systematic_resample`, the low-variance resampler (Probabilistic Robotics, table 4.4;
  Kitagawa 1996): one uniform offset ``u`` and the positions ``(u + i) / n``, so particle j is
  drawn ``floor(n w_j)`` or ``ceil(n w_j)`` times. It returns the same indices as filterpy's
  ``monte_carlo.systematic_resample`` for the same offset (the tests check it), with three
  differences that make filterpy's unfit here: the offset comes from a seeded
  ``numpy.random.Generator`` (filterpy draws from NumPy's global state), the search is
  ``numpy.searchsorted`` (filterpy loops in Python: 30 ms for 50,000 particles), and the
  number drawn may differ from the number of particles (KLD-sampling changes it).
* :func:`kld_size` and :func:`kld_count`: KLD-sampling (Fox 2003), the number of particles
  that keeps the Kullback-Leibler distance between the sample and the belief it represents
  below ``epsilon`` with probability ``1 - delta``, from the number ``k`` of histogram bins
  the sample occupies.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.stats

__all__ = [
    "effective_sample_size",
    "kld_count",
    "kld_size",
    "normalise",
    "systematic_resample",
]


def normalise(log_weights: Any) -> tuple[np.ndarray, float]:
    """``(w, log_sum)``: the weights ``exp(log_weights)`` scaled to sum to 1, and the log of
    their sum before scaling (``-inf`` when every weight is 0; ``w`` is then uniform)."""
    lw = np.asarray(log_weights, dtype=float)
    top = float(np.max(lw)) if lw.size else -math.inf
    if not math.isfinite(top):
        return np.full(lw.size, 1.0 / max(lw.size, 1)), -math.inf
    w = np.exp(lw - top)
    total = float(w.sum())
    return w / total, top + math.log(total)


def effective_sample_size(weights: Any) -> float:
    """``1 / sum(w_i^2)`` of normalised weights ``w``: between 1 and ``len(w)``."""
    w = np.asarray(weights, dtype=float)
    return float(1.0 / np.dot(w, w))


def systematic_resample(
    weights: Any,
    rng: np.random.Generator | None = None,
    n: int | None = None,
    *,
    offset: float | None = None,
) -> np.ndarray:
    """Indices of ``n`` particles (default ``len(weights)``) drawn by systematic resampling.

    ``weights`` must be non-negative and sum to 1 (within rounding: the last cumulative sum
    is set to 1 exactly). The offset ``u`` in [0, 1) is ``offset`` if given, else drawn from
    ``rng``; index ``i`` is the first particle whose cumulative weight exceeds
    ``(u + i) / n``. The indices come out sorted.
    """
    w = np.asarray(weights, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"weights must be a non-empty 1-D array, got shape {w.shape}")
    n = w.size if n is None else int(n)
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    if offset is None:
        if rng is None:
            raise ValueError("systematic_resample needs an rng or an offset")
        offset = float(rng.random())
    if not 0.0 <= offset < 1.0:
        raise ValueError(f"offset must lie in [0, 1), got {offset}")
    cumulative = np.cumsum(w)
    cumulative[-1] = 1.0
    positions = (offset + np.arange(n)) / n
    return np.searchsorted(cumulative, positions, side="right").astype(np.intp)


def kld_size(k: Any, epsilon: float = 0.05, delta: float = 0.01) -> np.ndarray:
    """Fox's bound: ``(k - 1) / (2 epsilon) (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z)^3``
    particles for ``k`` occupied bins (0 for ``k <= 1``), ``z`` the upper ``delta`` quantile of
    the standard normal. The Wilson-Hilferty approximation of ``chi2.ppf(1 - delta, k - 1) /
    (2 epsilon)``."""
    k = np.asarray(k, dtype=float)
    z = float(scipy.stats.norm.ppf(1.0 - delta))
    km1 = np.maximum(k - 1.0, 1.0)
    a = 2.0 / (9.0 * km1)
    n = km1 / (2.0 * epsilon) * (1.0 - a + np.sqrt(a) * z) ** 3
    return np.where(k > 1.0, np.ceil(n), 0.0)


def kld_count(
    bins: np.ndarray, n_min: int, n_max: int, epsilon: float = 0.05, delta: float = 0.01
) -> int:
    """How many of a random-order sequence of samples KLD-sampling keeps.

    ``bins`` (n_max,) are the histogram bins of the candidate samples in the order they are
    drawn. Fox's algorithm draws until the count reaches ``kld_size(k)`` for the ``k`` bins
    occupied so far; here that stopping point is found in one pass: ``k`` after each prefix is
    the running count of first occurrences. The result is clamped to ``[n_min, n_max]``.
    """
    bins = np.asarray(bins)
    size = bins.size
    first = np.zeros(size, dtype=bool)
    first[np.unique(bins, return_index=True)[1]] = True
    k = np.cumsum(first)
    need = np.maximum(kld_size(k, epsilon, delta), n_min)
    enough = np.arange(1, size + 1) >= need
    n = int(np.argmax(enough)) + 1 if enough.any() else size
    return int(min(max(n, n_min), n_max))
