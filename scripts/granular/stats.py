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
    """chi2.ppf(p, d - j) for j = 0..d-1 (= 2 gammaincinv(k/2, p)), without scipy: importing
    scipy.special costs a simulate job about 0.3 CPU s."""
    return np.array([2.0 * gamma_p_inverse(k / 2.0, p) for k in range(d, 0, -1)])


def gamma_pq(a: float, x: float):
    """Regularised incomplete gamma functions (P(a, x), Q(a, x) = 1 - P): P by its series below
    x = a + 1, else Q by Lentz's continued fraction (Numerical Recipes, 6.2); the other as 1 - it."""
    if x <= 0.0:
        return 0.0, 1.0
    front = math.exp(-x + a * math.log(x) - math.lgamma(a))
    if x < a + 1.0:
        term = total = 1.0 / a
        ap = a
        for _ in range(100000):
            ap += 1.0
            term *= x / ap
            total += term
            if abs(term) < abs(total) * 1e-17:
                break
        P = total * front
        return P, 1.0 - P
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    dd = 1.0 / b
    h = dd
    for i in range(1, 100000):
        an = -i * (i - a)
        b += 2.0
        dd = an * dd + b
        dd = dd if abs(dd) > tiny else tiny
        c = b + an / c
        c = c if abs(c) > tiny else tiny
        dd = 1.0 / dd
        h *= dd * c
        if abs(dd * c - 1.0) < 1e-16:
            break
    Q = front * h
    return 1.0 - Q, Q


def gamma_p_inverse(a: float, p: float) -> float:
    """x with P(a, x) = p (0 < p < 1): Newton's method on log P (p < 1/2) or log Q against log x,
    from the Wilson-Hilferty estimate (for a < 1 in the lower tail, x^a / Gamma(a + 1) = p)."""
    from statistics import NormalDist
    if not 0.0 < p < 1.0 or a <= 0.0:
        raise ValueError(f"gamma_p_inverse needs a > 0 and 0 < p < 1, got a = {a}, p = {p}")
    lower = p < 0.5
    z = NormalDist().inv_cdf(p)
    x = a * max(1.0 - 1.0 / (9.0 * a) + z / (3.0 * math.sqrt(a)), 0.1) ** 3
    if lower and a < 1.0:
        x = min(x, math.exp((math.log(p) + math.lgamma(a + 1.0)) / a))
    target = math.log(p) if lower else math.log1p(-p)
    u = math.log(x)
    for _ in range(200):
        x = math.exp(u)
        P, Q = gamma_pq(a, x)
        dens = math.exp(-x + a * u - math.lgamma(a))          # x dP/dx
        if lower:
            du = (math.log(P) - target) / (dens / P) if P > 0.0 else -2.0     # (P underflowed)
        else:
            du = (math.log(Q) - target) / (-dens / Q) if Q > 0.0 else 2.0
        du = max(-2.0, min(2.0, du))
        u -= du
        if abs(du) < 4e-16 * max(1.0, abs(u)):
            break
    return math.exp(u)


def decay_lags(x, min_span: int = 50):
    """``(lags, resolved)``: the lag, in samples (interpolated), at which the autocorrelation of
    ``x`` first falls below 1/e, looked for over n / min_span lags (the mean subtracted from a
    short series biases the autocorrelation low). Not falling that far (``resolved`` False), that
    number of lags is a lower bound (the low bias only makes it smaller). ``(None, False)`` for a
    constant series or one of fewer than 2 samples."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2:
        return None, False
    dx = x - x.mean()
    if not np.any(dx):
        return None, False
    f = np.fft.rfft(dx, 2 * n)
    c = np.fft.irfft(f * np.conj(f), 2 * n)[:n // min_span + 1]
    rho = c / c[0]
    below = np.flatnonzero(rho < math.exp(-1.0))
    if below.size == 0:
        return float(n // min_span), False
    k = int(below[0])
    return float(k - 1 + (rho[k - 1] - math.exp(-1.0)) / (rho[k - 1] - rho[k])), True


def decay_time(x, min_span: int = 50, bound: bool = False):
    """The 1/e lag of :func:`decay_lags`: for an exponential autocorrelation it is the integrated
    correlation time; for the MD series it is their short-time decay, the one that sets the cost
    of sampling less often (MODEL.md, "Sampling interval"). ``None`` if it is not resolved within
    n / min_span lags, unless ``bound``: then that lower bound. ``None`` for a constant series."""
    lags, resolved = decay_lags(x, min_span)
    return lags if resolved or bound else None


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
