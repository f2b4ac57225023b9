"""Statistical errors of time averages from correlated series.

``blocking_error``: automated blocking (Flyvbjerg & Petersen 1989; plateau by Jonsson's test, Phys.
Rev. E 98, 043304 (2018)), with the plateau value corrected for the lag-1 correlation left between
blocks. The derivation, the AR(1) measurements behind the correction and the rejected
alternatives are in MODEL.md, "Error bars (stats.py)"; tests/test_stats.py checks the estimator.
"""
from __future__ import annotations

import functools
import math

import numpy as np


def blocking_levels(x):
    """The blocking curve of ``x``: per level k (block size 2^k), arrays ``(n, s, gamma, used)``:
    number of blocks, their variance (around the level's mean, divided by n), lag-1
    autocovariance (divided by n), and the number of original samples they cover."""
    y = np.asarray(x, dtype=float).copy()
    ns, ss, gs, used = [], [], [], []
    size = 1
    while y.size >= 2:
        n = y.size
        dy = y - y.mean()
        ns.append(n)
        ss.append(float(np.dot(dy, dy)) / n)
        gs.append(float(np.dot(dy[:-1], dy[1:])) / n)
        used.append(n * size)
        if n % 2:
            y = y[1:]                      # drop the oldest block so the rest pairs up
        y = 0.5 * (y[0::2] + y[1::2])
        size *= 2
    return np.array(ns, dtype=float), np.array(ss), np.array(gs), np.array(used, dtype=float)


def blocking_error(x, alpha: float = 0.01, correct: bool = True, min_blocks: int = 32):
    """Standard error of mean(x) for a stationary, correlated series ``x``.

    Returns ``(err, plateau)``. ``plateau`` is True only if the test passed at a level with at
    least ``min_blocks`` blocks: with fewer, the test has no power (a lag-1 correlation of 0.3
    among 24 blocks passes), so a "plateau" there means the series is too short for its
    correlation time; ``err`` is then still that level's estimate, but likely too small. When no
    level passes, ``err`` is the next-to-largest level's estimate (a lower bound).
    ``correct=False`` gives Jonsson's plain estimate at the plateau (biased low, see the module
    docstring). Needs at least 8 samples (else ``nan``).
    """
    x = np.asarray(x, dtype=float)
    n_all = x.size
    if n_all < 8:
        return math.nan, False
    n, s, gam, used = blocking_levels(x)
    d = n.size
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = n * (gam / s) ** 2
    terms = np.where(np.isfinite(terms), terms, 0.0)
    M = np.cumsum(terms[::-1])[::-1]
    q = _chi2_quantiles(1.0 - alpha, d)   # M_j ~ chi^2 with d - j dof if uncorrelated
    plateau = False
    k = d - 2                         # the last level (2 blocks) cannot be judged nor used
    for lvl in range(d - 1):
        if M[lvl] < q[lvl]:
            k = lvl
            plateau = bool(n[lvl] >= min_blocks)
            break
    if s[k] == 0.0:
        return 0.0, plateau
    var = s[k] / (n[k] - 1.0)
    if correct:
        rho = gam[k] / s[k]
        rho += (1.0 + 3.0 * rho) / n[k]
        var *= max(1.0 + 2.0 * rho, 1.0)
    var *= used[k] / n_all                    # level k covers used[k] of the n_all samples
    return float(math.sqrt(var)), plateau


@functools.lru_cache(maxsize=None)
def _chi2_quantiles(p: float, d: int):
    """chi2.ppf(p, d - j) for j = 0..d-1, as scipy.stats computes it (2 gammaincinv(k/2, p)), without
    importing scipy.stats (about 1 s of every job's start-up)."""
    from scipy.special import gammaincinv
    k = d - np.arange(d)
    return 2.0 * gammaincinv(k / 2.0, p)


def decay_time(x, min_span: int = 50, bound: bool = False):
    """Lag, in samples (interpolated), at which the autocorrelation of ``x`` first falls below 1/e:
    for an exponential autocorrelation it is the integrated correlation time; for the MD series it
    is their short-time decay, the one that sets the cost of sampling less often (MODEL.md,
    "Sampling interval"). ``None`` for a constant series or one shorter than ``min_span`` such lags
    (the mean subtracted from a short series biases the autocorrelation low). With ``bound``, a
    series whose autocorrelation stays above 1/e over the n / min_span lags looked at gives that
    number of lags instead: a lower bound (the low bias only makes it smaller)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2:
        return None
    dx = x - x.mean()
    if not np.any(dx):
        return None
    f = np.fft.rfft(dx, 2 * n)
    c = np.fft.irfft(f * np.conj(f), 2 * n)[:n // min_span + 1]
    rho = c / c[0]
    below = np.flatnonzero(rho < math.exp(-1.0))
    if below.size == 0:
        return float(n // min_span) if bound else None
    k = int(below[0])
    return float(k - 1 + (rho[k - 1] - math.exp(-1.0)) / (rho[k - 1] - rho[k]))


def naive_error(x):
    """The i.i.d. standard error std/sqrt(n): wrong for correlated data (kept for tests)."""
    x = np.asarray(x, dtype=float)
    return float(x.std(ddof=1) / math.sqrt(x.size))


def ratio_error(a, b):
    """mean(a)/mean(b) and its blocking error, by the delta method on the paired series."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ma, mb = a.mean(), b.mean()
    r = ma / mb
    err, plateau = blocking_error((a - r * b) / mb)
    return float(r), err, plateau


def batch_ratio(num, den):
    """Ratio sum(num)/sum(den) over batches (rows) and its batch-means error, per column.

    ``num`` and ``den`` have shape (n_batches, ...). Bins where a batch has no counts are
    handled by the linearised ratio estimator; bins without any counts give ``nan``.
    """
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    nb = num.shape[0]
    N = num.sum(axis=0)
    D = den.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = np.where(D > 0, N / D, np.nan)
        dbar = D / nb
        resid = (num - R * den) / dbar            # per-batch linearised deviations
        var = (resid ** 2).sum(axis=0) / (nb * (nb - 1.0)) if nb > 1 else np.full_like(R, np.nan)
    return R, np.sqrt(var)


def batch_mean(x):
    """Mean over batches (rows) and its batch-means error, per column."""
    x = np.asarray(x, dtype=float)
    nb = x.shape[0]
    m = x.mean(axis=0)
    e = x.std(axis=0, ddof=1) / math.sqrt(nb) if nb > 1 else np.full_like(m, np.nan)
    return m, e
