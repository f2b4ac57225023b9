"""Collision integrals F(theta; e_p) of eq. (8) and G(theta) of eq. (10): closed forms (series
near theta = 1), the (h, K) split of eq. (11), and independent reference evaluations (mpmath,
quadrature rules, a Monte Carlo of the collision fluxes). Derivations: MODEL.md, "The paper's
model as implemented"."""
from __future__ import annotations

import math
from fractions import Fraction
from functools import lru_cache

import numpy as np
from scipy import integrate, special

from .common import _horner, _mp

# =============================================================================== F and G
_NSER = 48          # Taylor terms in a = 1 - theta; used for |a| <= _ASER
_ASER = 0.25


def _series_coefficients(n=_NSER):
    """Taylor coefficients in a of A, B and h = H/a (exact rational recursion, then float)."""
    c = [Fraction(1)]      # (-1)^k binom(1/2, k)
    m = [Fraction(1)]      # int_0^1 (1-c^2)^k dc
    for k in range(1, n + 3):
        c.append(c[-1] * Fraction(2 * k - 3, 2 * k))
        m.append(m[-1] * Fraction(2 * k, 2 * k + 1))
    al = [c[k] * m[k] for k in range(n + 2)]
    be = [c[k] * (m[k] - m[k + 1]) for k in range(n + 2)]
    # H = (6 - 2a) B - 2 (1 - a) A  ->  H_k = 6 be_k - 2 be_{k-1} - 2 al_k + 2 al_{k-1};  H_0 = 0
    Hc = [6 * be[k] - 2 * al[k] + (2 * al[k - 1] - 2 * be[k - 1] if k else 0) for k in range(n + 2)]
    assert Hc[0] == 0
    return (np.array([float(v) for v in al[:n]]), np.array([float(v) for v in be[:n]]),
            np.array([float(v) for v in Hc[1:n + 1]]))


_AL, _BE, _HH = _series_coefficients()


def _lam(a, theta=None):
    """Lam(a) = artanh(sqrt a)/sqrt a, continued to a < 0 as arctan(sqrt(-a))/sqrt(-a); a <= 1.

    Pass ``theta`` = 1 - a when it is known exactly: for theta < 1.1e-16, 1 - theta rounds to 1
    and ln(1 - a) would be -inf, while ln(theta) is exact."""
    a = np.asarray(a, dtype=float)
    out = np.ones_like(a)
    sa = np.sqrt(np.abs(a))
    pos, neg = a > 0, a < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        # artanh(sqrt a) = ln((1 + sqrt a)/sqrt(theta)), theta = 1 - a (no cancellation as a -> 1)
        lth = np.log1p(-a) if theta is None else np.log(np.asarray(theta, dtype=float))
        out = np.where(pos, (np.log1p(sa) - 0.5 * lth) / np.where(pos, sa, 1.0), out)
        out = np.where(neg, np.arctan(sa) / np.where(neg, sa, 1.0), out)
    return out


def _theta_array(theta):
    th = np.asarray(theta, dtype=float)
    if th.ndim == 0:   # the same test without np.any (solver calls: scalars)
        bad = not 0.0 <= float(th) < math.inf
    else:
        bad = np.any(th < 0) or np.any(~np.isfinite(th))
    if bad:
        raise ValueError("theta must be finite and >= 0")
    return th


def _parts_closed(th, a):
    """(A, B, h) in closed form, a = 1 - theta != 0 (call under np.errstate(divide, invalid))."""
    lam = _lam(a, th)
    t2lam = np.where(th == 0, 0.0, th * th * lam)            # theta^2 Lam -> 0 as theta -> 0
    tlam = np.where(th == 0, 0.0, th * lam)
    A_c = 0.5 * (1.0 + tlam)
    B_c = (2.0 - th - t2lam) / (8.0 * a)
    H_c = (4.0 + 2.0 * th) * B_c - 2.0 * th * A_c
    return A_c, B_c, H_c / a


def _parts(theta):
    """(A, B, h) with H = (1 - theta) h; series for |1 - theta| <= 1/4, closed forms otherwise."""
    th = _theta_array(theta)
    a = 1.0 - th
    near = np.abs(a) <= _ASER
    if th.ndim == 0:   # a scalar needs only its own branch (the solvers' calls)
        if near:
            return tuple(np.asarray(_horner(c, a)) for c in (_AL, _BE, _HH))
        with np.errstate(divide="ignore", invalid="ignore"):
            return tuple(np.asarray(v) for v in _parts_closed(th, a))
    an = np.where(near, a, 0.0)
    A_s, B_s, h_s = _horner(_AL, an), _horner(_BE, an), _horner(_HH, an)
    with np.errstate(divide="ignore", invalid="ignore"):
        A_c, B_c, h_c = _parts_closed(np.where(near, 0.5, th), np.where(near, 0.5, a))
    return np.where(near, A_s, A_c), np.where(near, B_s, B_c), np.where(near, h_s, h_c)


def G(theta):
    """G(theta) of eq. (10): 4 int_0^1 (theta + (1-theta)c^2)^{3/2} dc = 1 + 3/2 theta + 3/2 theta^2 Lam."""
    th = _theta_array(theta)
    A, B, _ = _parts(th)
    return 4.0 * (th * A + (1.0 - th) * B)  # eq. (10)


def F(theta, e_p):
    """F(theta; e_p) of eq. (8), = (2/3)[H(theta) + (1 - e_p) M(theta)] (MODEL.md)."""
    th = _theta_array(theta)
    A, B, h = _parts(th)
    H = (1.0 - th) * h
    M = 4.0 * B + th * (A - B)
    return (2.0 / 3.0) * (H + (1.0 - np.asarray(e_p, dtype=float)) * M)  # eq. (8)


def eq11_parts(theta):
    """(h, K) of eq. (11) divided by (1 - e_p): F - (1-e_p) G = (2/3)[(1-theta) h - (1-e_p) K]."""
    th = _theta_array(theta)
    A, B, h = _parts(th)
    return h, 5.0 * th * A + (2.0 - 5.0 * th) * B


def F_closed_explicit(theta, e_p):
    """F from the single explicit formula of MODEL.md (no series; for the tests)."""
    th = np.asarray(theta, dtype=float)
    lam = _lam(1.0 - th)
    e = np.asarray(e_p, dtype=float)
    num = 16 - 8 * e - (10 - 2 * e) * th + 3 * (1 + e) * th**2 - th**2 * (12 - 3 * (1 + e) * th) * lam
    return num / (12.0 * (1.0 - th))


def G_closed_explicit(theta):
    th = np.asarray(theta, dtype=float)
    return 1.0 + 1.5 * th + 1.5 * th**2 * _lam(1.0 - th)


def FG_mp(theta, e_p, dps=50):
    """(F, G) from the closed forms in mpmath at ``dps`` digits (a cross-check, not vectorised)."""
    mp = _mp()
    with mp.workdps(dps):
        th = mp.mpf(theta)
        e = mp.mpf(e_p)
        a = 1 - th
        if a == 0:
            return mp.mpf(4) / 3 * (1 - e), mp.mpf(4)
        lam = mp.atanh(mp.sqrt(a)) / mp.sqrt(a) if a > 0 else mp.atan(mp.sqrt(-a)) / mp.sqrt(-a)
        Gv = 1 + 3 * th / 2 + 3 * th**2 * lam / 2
        Fv = (16 - 8 * e - (10 - 2 * e) * th + 3 * (1 + e) * th**2 - th**2 * (12 - 3 * (1 + e) * th) * lam) \
            / (12 * a)
        return Fv, Gv


def FG_mp_quad(theta, e_p, dps=30):
    """(F, G) from mpmath quadrature of the reduced 1-D integrals (independent of the closed form)."""
    mp = _mp()
    with mp.workdps(dps):
        th, e = mp.mpf(theta), mp.mpf(e_p)

        def q(c):
            return th + (1 - th) * c * c
        Gv = 4 * mp.quad(lambda c: q(c) ** mp.mpf(1.5), [0, 1])
        Fv = mp.mpf(2) / 3 * mp.quad(lambda c: mp.sqrt(q(c)) * ((8 - 4 * e) * c * c - (1 + e) * th * (1 - c * c)),
                                     [0, 1])
        return Fv, Gv


# ---------------------------------------------------------------- quadrature variants
def _integrands_st(s, tp, theta, e_p):
    """Eq. (8)/(10) integrands after t = theta t', without the weight s^{-1/2} e^{-s-t'}."""
    r = s + theta * tp
    return np.sqrt(r) * ((8 - 4 * e_p) * s - (1 + e_p) * theta * tp) / 6.0, r ** 1.5


@lru_cache(maxsize=None)
def _gl_rules(n):
    xs, ws = special.roots_genlaguerre(n, -0.5)   # weight s^{-1/2} e^{-s}
    xt, wt = special.roots_laguerre(n)            # weight e^{-t'}
    xl, wl = special.roots_legendre(n)
    return xs, ws, xt, wt, 0.5 * (xl + 1.0), 0.5 * wl


def FG_gauss_laguerre(theta, e_p, n):
    """Tensor Gauss-(generalised-)Laguerre rule of order n on the original double integrals."""
    xs, ws, xt, wt, _, _ = _gl_rules(n)
    S, T = np.meshgrid(xs, xt, indexing="ij")
    W = np.outer(ws, wt)
    f, g = _integrands_st(S, T, float(theta), float(e_p))
    return float(np.sum(W * f)), float(np.sum(W * g))


def FG_gauss_legendre(theta, e_p, n):
    """Gauss-Legendre rule of order n on the reduced 1-D integrals over c in [0, 1]."""
    _, _, _, _, c, w = _gl_rules(n)
    th = float(theta)
    q = th + (1 - th) * c * c
    f = (2.0 / 3.0) * np.sum(w * np.sqrt(q) * ((8 - 4 * e_p) * c * c - (1 + e_p) * th * (1 - c * c)))
    return float(f), float(4.0 * np.sum(w * q ** 1.5))


def FG_adaptive_2d(theta, e_p, epsrel=1e-13):
    """Adaptive nested quadrature (scipy quad) of the original double integrals (s = x^2, t = theta t')."""
    th, e = float(theta), float(e_p)
    opts = dict(epsabs=0.0, epsrel=epsrel, limit=200)

    def inner(x, which):
        def fz(tp):
            f, g = _integrands_st(x * x, tp, th, e)
            return (f if which == 0 else g) * math.exp(-tp)
        return integrate.quad(fz, 0.0, np.inf, **opts)[0] * math.exp(-x * x)

    out = []
    for which in (0, 1):
        # ds s^{-1/2} e^{-s} = 2 e^{-x^2} dx
        out.append(2.0 * integrate.quad(lambda x: inner(x, which), 0.0, np.inf, **opts)[0])
    return out[0], out[1]


def FG_adaptive_1d(theta, e_p, epsrel=2e-14):
    """Adaptive quadrature (scipy quad) of the reduced 1-D integrals."""
    th, e = float(theta), float(e_p)
    opts = dict(epsabs=0.0, epsrel=epsrel, limit=200)
    f = integrate.quad(lambda c: math.sqrt(th + (1 - th) * c * c) * ((8 - 4 * e) * c * c - (1 + e) * th * (1 - c * c)),
                       0.0, 1.0, **opts)[0]
    g = integrate.quad(lambda c: (th + (1 - th) * c * c) ** 1.5, 0.0, 1.0, **opts)[0]
    return 2.0 / 3.0 * f, 4.0 * g


# =============================================================================== Monte Carlo check
def mc_collision_fluxes(theta, e_p, n_samples, seed=0, T_z=1.0, chunk=1_000_000):
    """Independent Monte Carlo check of the prefactors of eqs. (8) and (10).

    Pairs v1, v2 from eq. (6) (v_x, v_y ~ N(0, T_xy), v_z ~ N(0, T_z), T_xy = theta T_z) and unit
    normals n uniform on the sphere; a pair collides if (v2 - v1).n < 0, at the rate (v1 - v2).n per
    unit solid angle and cross-section; v*_j = v_j + (-1)^j (1+e_p)[(v1-v2).n] n / 2; q_z (eq. 7) and
    q_pp = (1/2) sum (v_j^2 - v*_j^2). The collision rate density integrated over the container is
    (1/2) (2 r_p)^2 int n^2 dV  int dOmega = (1/2) 4 r_p^2 (N^2 g/(2 L^2 T_z)) 4 pi, so
    Q = 4 pi (N r_p/L)^2 (g/T_z) E[Theta (v1-v2).n q]. Returns the ratios of these MC fluxes to
    eqs. (8), (10) and of Q_z/Q_pp, with 1-sigma standard errors (batch statistics) as a dict."""
    rng = np.random.default_rng(seed)
    T_xy = theta * T_z
    sd = np.sqrt([T_xy, T_xy, T_z])
    sums = np.zeros(2)
    batches = []
    left = int(n_samples)
    while left > 0:
        m = min(chunk, left)
        left -= m
        v1 = rng.standard_normal((m, 3)) * sd
        v2 = rng.standard_normal((m, 3)) * sd
        n = rng.standard_normal((m, 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        gn = np.einsum("ij,ij->i", v1 - v2, n)          # (v1 - v2).n
        coll = gn > 0                                    # (v2 - v1).n < 0: approaching
        dv = (0.5 * (1 + e_p) * gn)[:, None] * n
        v1s, v2s = v1 - dv, v2 + dv                      # (-1)^j with j = 1, 2
        qz = 0.5 * (v1[:, 2] ** 2 + v2[:, 2] ** 2 - v1s[:, 2] ** 2 - v2s[:, 2] ** 2)
        qpp = 0.5 * (np.sum(v1**2 + v2**2, axis=1) - np.sum(v1s**2 + v2s**2, axis=1))
        w = np.where(coll, gn, 0.0)
        b = np.array([np.mean(w * qz), np.mean(w * qpp)])
        batches.append(b)
        sums += b * m
    E = sums / n_samples
    B = np.array(batches)
    err = B.std(axis=0, ddof=1) / np.sqrt(len(B)) if len(B) > 1 else np.full(2, np.nan)
    # ratios MC / paper: Q_z = (1+e_p) C sqrt(T_z) F, Q_pp = (1-e_p^2) C sqrt(T_z) G, C = (N r/L)^2 g sqrt(pi)
    pref = 4.0 * math.pi / T_z / (math.sqrt(math.pi) * math.sqrt(T_z))
    Fv, Gv = float(F(theta, e_p)), float(G(theta))
    rz = pref * E[0] / ((1 + e_p) * Fv) if Fv != 0 else np.nan
    rpp = pref * E[1] / ((1 - e_p**2) * Gv) if e_p < 1 else np.nan
    out = {"theta": theta, "e_p": e_p, "n_samples": int(n_samples), "E_qz": E[0], "E_qpp": E[1],
           "E_qz_err": err[0], "E_qpp_err": err[1], "ratio_Qz": rz,
           "ratio_Qz_err": abs(rz) * err[0] / abs(E[0]) if E[0] else np.nan,
           "ratio_Qpp": rpp, "ratio_Qpp_err": abs(rpp) * err[1] / abs(E[1]) if E[1] else np.nan}
    if e_p < 1 and Fv != 0:
        pred = (1 + e_p) * Fv / ((1 - e_p**2) * Gv)
        r = (E[0] / E[1]) / pred
        # delta method for the ratio of means (batch covariance)
        cov = np.cov(B.T, ddof=1) / len(B) if len(B) > 1 else np.full((2, 2), np.nan)
        rel = np.sqrt(cov[0, 0] / E[0] ** 2 + cov[1, 1] / E[1] ** 2 - 2 * cov[0, 1] / (E[0] * E[1]))
        out.update({"ratio_Qz_over_Qpp": r, "ratio_Qz_over_Qpp_err": abs(r) * rel})
    return out
