"""Aggregate statistics across seeds: mean, standard error, bootstrap CI, IQM.

All functions take NumPy-compatible arrays and reduce one axis (the seed axis). NaNs (e.g. an
update in which no episode finished) are ignored.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Aggregate(NamedTuple):
    """Per-configuration summary over seeds (each field has the input's shape minus ``axis``)."""

    mean: np.ndarray
    stderr: np.ndarray
    ci_low: np.ndarray  # 95% percentile-bootstrap interval of the mean
    ci_high: np.ndarray
    iqm: np.ndarray  # interquartile mean (Agarwal et al., 2021)
    count: np.ndarray  # number of non-NaN seeds (diverged runs excluded)
    num_diverged: np.ndarray | int = 0  # seeds left out as diverged (``aggregate(diverged=)``)


def _trimmed_mean_1d(x: np.ndarray) -> float:
    x = np.sort(x[~np.isnan(x)])
    if x.size == 0:
        return float("nan")
    cut = int(np.floor(0.25 * x.size))
    return float(x[cut : x.size - cut].mean())


def iqm(x, axis: int = 0) -> np.ndarray:
    """Interquartile mean (Agarwal et al., 2021): the 25%-trimmed mean, as
    ``scipy.stats.trim_mean(x, 0.25)`` (drops ``floor(n / 4)`` values at each end; NaNs ignored).
    """
    x = np.moveaxis(np.asarray(x, np.float64), axis, -1)
    return (
        np.apply_along_axis(_trimmed_mean_1d, -1, x)
        if x.ndim > 1
        else np.float64(_trimmed_mean_1d(x))
    )


def bootstrap_ci(
    x, axis: int = 0, num_resamples: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile-bootstrap confidence interval of the mean along ``axis``."""
    x = np.moveaxis(np.asarray(x, np.float64), axis, -1)
    n = x.shape[-1]
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(num_resamples, n))
    with np.errstate(invalid="ignore"), _nanwarn_off():
        means = np.nanmean(x[..., idx], axis=-1)  # [..., num_resamples]
        alpha = (1.0 - confidence) / 2.0
        lo, hi = np.nanpercentile(means, [100 * alpha, 100 * (1 - alpha)], axis=-1)
    return lo, hi


class _nanwarn_off:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        return self._w.__exit__(*exc)


def aggregate(
    x, axis: int = 0, num_resamples: int = 2000, seed: int = 0, diverged=None
) -> Aggregate:
    """Mean, standard error, 95% bootstrap CI and IQM of ``x`` along the seed ``axis``.

    ``diverged``: bool, broadcastable to ``x``; those entries are left out (as NaN) and counted
    in ``num_diverged``."""
    x = np.asarray(x, np.float64)
    num_diverged = 0
    if diverged is not None:
        diverged = np.broadcast_to(np.asarray(diverged, bool), x.shape)
        x = np.where(diverged, np.nan, x)
        num_diverged = diverged.sum(axis=axis)
    with _nanwarn_off():
        count = np.sum(~np.isnan(x), axis=axis)
        mean = np.nanmean(x, axis=axis)
        std = np.nanstd(x, axis=axis, ddof=1) if x.shape[axis] > 1 else np.zeros_like(mean)
        stderr = std / np.sqrt(np.maximum(count, 1))
        lo, hi = bootstrap_ci(x, axis, num_resamples, seed=seed)
        return Aggregate(mean, stderr, lo, hi, iqm(x, axis), count, num_diverged)


__all__ = ["Aggregate", "aggregate", "bootstrap_ci", "iqm"]
