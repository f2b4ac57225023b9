"""Statistical errors of time averages from correlated series.

``blocking_error`` is the automated blocking method (Flyvbjerg & Petersen 1989, with the
plateau chosen by Jonsson's test, Phys. Rev. E 98, 043304 (2018)): the series is repeatedly
averaged in pairs; at the first blocking level where the remaining lag-1 correlations are
consistent with zero (a chi-square test on Jonsson's M_j statistic), the naive error of the
blocked series is the error of the mean.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats as _st


def blocking_error(x, alpha: float = 0.01):
    """Standard error of mean(x) for a stationary, correlated series ``x``.

    Returns ``(err, plateau)``: ``plateau`` is False when no blocking level passed the test
    (the series is too short for its correlation time) and ``err`` is then the largest-level
    estimate, which is a lower bound. Uses the last 2^d samples (d = floor(log2 n)), rescaled to
    the full length. Needs at least 8 samples (else ``nan``).
    """
    x = np.asarray(x, dtype=float)
    n_all = x.size
    if n_all < 8:
        return math.nan, False
    d = int(math.floor(math.log2(n_all)))
    y = x[n_all - 2 ** d:].copy()
    mu = y.mean()
    s = np.empty(d)
    gam = np.empty(d)
    for lvl in range(d):
        n = y.size
        dy = y - mu
        s[lvl] = np.dot(dy, dy) / n
        gam[lvl] = np.dot(dy[:-1], dy[1:]) / n if n > 1 else 0.0
        y = 0.5 * (y[0::2] + y[1::2]) if n > 1 else y
    n_lvl = 2.0 ** np.arange(d, 0, -1)           # samples at each level
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = n_lvl * (gam / s) ** 2
    terms = np.where(np.isfinite(terms), terms, 0.0)
    M = np.cumsum(terms[::-1])[::-1]
    q = _st.chi2.ppf(1.0 - alpha, d - np.arange(d))  # M_j ~ chi^2 with d - j dof if uncorrelated
    plateau = False
    k = d - 1
    for lvl in range(d - 1):          # the last level (2 samples) cannot be judged
        if M[lvl] < q[lvl]:
            k = lvl
            plateau = True
            break
    err = math.sqrt(s[k] / (n_lvl[k] - 1.0)) if n_lvl[k] > 1 else math.nan
    err *= math.sqrt(2 ** d / n_all)              # the full series is this much longer
    if s[k] == 0.0:
        err = 0.0
    return float(err), plateau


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
