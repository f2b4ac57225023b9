"""Statistical tests of measured samples and profiles against a reference: Kolmogorov-Smirnov,
chi^2, max-t (Bonferroni) and Hotelling over batches, height layers, log-density slopes, energy drift."""
from __future__ import annotations

import math

import numpy as np

from .. import engine


def ks_normal(v, T):
    """Kolmogorov-Smirnov test of velocity components v against N(0, T): (D, p)."""
    from scipy import stats as st
    r = st.kstest(np.asarray(v, dtype=float).ravel() / math.sqrt(T), "norm")
    return float(r.statistic), float(r.pvalue)


def isothermal_chi2(T_bins, err_bins, T_ref):
    """chi^2 of profile temperatures against one common temperature: (chi2, dof, p-value).

    ``T_bins``/``err_bins`` are arrays (any shape, e.g. component x bin); nan entries are ignored.
    """
    from scipy import stats as st
    T_bins = np.asarray(T_bins, dtype=float)
    err_bins = np.asarray(err_bins, dtype=float)
    ok = np.isfinite(T_bins) & np.isfinite(err_bins) & (err_bins > 0)
    zz = (T_bins[ok] - T_ref) / err_bins[ok]
    chi2 = float((zz ** 2).sum())
    dof = int(ok.sum()) - 1
    return chi2, dof, float(st.chi2.sf(chi2, dof)) if dof > 0 else math.nan


def max_t_test(d):
    """Test that every column mean of d (batches x k) is 0: the largest |t| (batch means, nb - 1
    dof) with a Bonferroni correction, valid whatever the correlations between the columns
    (Hotelling's T^2 is not usable here: energy conservation makes one combination of the layer
    temperatures nearly noise-free, so it tests the reference far beyond the data's resolution).
    Returns (max |t|, k, nb - 1, p-value)."""
    from scipy import stats as st
    d = np.asarray(d, dtype=float)
    nb, k = d.shape
    t = d.mean(axis=0) / (d.std(axis=0, ddof=1) / math.sqrt(nb))
    tmax = float(np.max(np.abs(t)))
    return tmax, k, nb - 1, float(min(1.0, k * 2.0 * st.t.sf(tmax, nb - 1)))


def hotelling(d):
    """Hotelling's T^2 test that the mean of the rows of d (batches x k) is 0, with the
    covariance between the k columns estimated from the batches: (F, dof1, dof2, p-value)."""
    from scipy import stats as st
    d = np.asarray(d, dtype=float)
    nb, k = d.shape
    if nb <= k:
        raise ValueError(f"Hotelling's test needs more batches ({nb}) than quantities ({k})")
    m = d.mean(axis=0)
    S = np.cov(d, rowvar=False).reshape(k, k)
    t2 = float(nb * m @ np.linalg.solve(S, m))
    F = (nb - k) / (k * (nb - 1.0)) * t2
    return F, k, nb - k, float(st.f.sf(F, k, nb - k))


def layer_groups(counts, min_counts, n_layers):
    """Split the bins with at least min_counts samples into n_layers contiguous groups of about
    equal counts (lists of bin indices)."""
    idx = np.nonzero(np.asarray(counts) >= min_counts)[0]
    c = np.cumsum(np.asarray(counts, dtype=float)[idx])
    edges = np.searchsorted(c, c[-1] * np.arange(1, n_layers) / n_layers)
    return [g for g in np.split(idx, edges) if g.size]


def profile_test(prof_batches, ref_bins, groups, cols):
    """Per-batch layer temperatures minus the reference: Hotelling test over (component, layer).

    ``prof_batches`` is (batch, bin, column) of the engine's profile accumulators, ``ref_bins``
    the reference T per bin (count-weighted within each layer and batch), ``cols`` a list of
    column tuples, each averaged into one component (e.g. [(PR_VX2,), (PR_VY2,), (PR_VZ2,)]).
    Returns (F, k, dof, p, max |T/ref - 1|)."""
    pr = np.asarray(prof_batches, dtype=float)
    d, rel = [], []
    for cc in cols:
        for g in groups:
            n = pr[:, g, engine.PR_N].sum(axis=1)
            T = sum(pr[:, g, c].sum(axis=1) for c in cc) / (len(cc) * n)
            ref = (pr[:, g, engine.PR_N] * ref_bins[g]).sum(axis=1) / n
            d.append(T - ref)
            rel.append(abs(T.mean() / ref.mean() - 1.0))
    F, k, dof, p = max_t_test(np.stack(d, axis=1))
    return F, k, dof, p, float(max(rel))


def isotropy_test(prof_batches, groups):
    """Hotelling test of T_z - (T_x + T_y)/2 = 0 in every layer: (F, k, dof, p, max |T_z/T_xy - 1|)."""
    pr = np.asarray(prof_batches, dtype=float)
    d, rel = [], []
    for g in groups:
        n = pr[:, g, engine.PR_N].sum(axis=1)
        tz = pr[:, g, engine.PR_VZ2].sum(axis=1) / n
        txy = 0.5 * (pr[:, g, engine.PR_VX2].sum(axis=1) + pr[:, g, engine.PR_VY2].sum(axis=1)) / n
        d.append(tz - txy)
        rel.append(abs(tz.mean() / txy.mean() - 1.0))
    F, k, dof, p = max_t_test(np.stack(d, axis=1))
    return F, k, dof, p, float(max(rel))


def log_slope(z, n, n_err, correction=None):
    """Weighted least-squares slope of ln n (+ correction) against z: (slope, error)."""
    z = np.asarray(z, dtype=float)
    y = np.log(n)
    if correction is not None:
        y = y + correction
    w = np.asarray(n, dtype=float) / np.asarray(n_err, dtype=float)   # 1/sigma of ln n
    A = np.stack([z, np.ones_like(z)], axis=1) * w[:, None]
    coef, *_ = np.linalg.lstsq(A, y * w, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    res = (A @ coef - y * w)
    dof = max(len(z) - 2, 1)
    scale = max(float(res @ res) / dof, 1.0)      # inflate if the fit is worse than the errors
    return float(coef[0]), float(math.sqrt(cov[0, 0] * scale))


def energy_drift(etot, e0):
    """Largest relative deviation of the total-energy series from e0."""
    etot = np.asarray(etot, dtype=float)
    return float(np.max(np.abs(etot / e0 - 1.0))) if etot.size else 0.0
