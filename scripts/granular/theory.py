"""Analytic model of van der Meer & Reimann, "Temperature Anisotropy in a Driven Granular Gas".

Units SI with m = k = 1 (T in m^2/s^2, energy fluxes in W for m = 1 kg). Equation numbers are the
paper's. Contents:

* collision integrals F(theta; e_p), G(theta) of eqs. (8), (10): closed forms, series near
  theta = 1, high-precision (mpmath) references and quadrature variants;
* energy fluxes Q_z, Q_pp, Q_w, Q_in, eqs. (8), (10), (12), (13);
* psi(gamma) of eq. (13): footnote [f3] (triangle) and the ballistic plate model it comes from,
  which also gives psi for the sine;
* solvers: eq. (11) (elastic side walls), eqs. (4)+(5) (general), frequency matching (Fig. 3),
  and :func:`theory_grid` (xarray predictions on a cartesian parameter grid);
* model variants: ``model='kinetic'`` (eq. 13 x sqrt 2) and ``model='corrected'`` (named, derived
  corrections in granular.corrections; derivations in MODEL.md); ``model='paper'`` is the default.

Reduction of the double integrals (eqs. 8, 10)
----------------------------------------------
Put s = x^2, t = theta y^2 and go to polar coordinates x = r cos(phi), y = r sin(phi); the radial
integral is int r^5 exp(-r^2) dr = 1 and c = cos(phi) leaves

    G = 4 int_0^1 q(c)^{3/2} dc,   F = (2/3) int_0^1 q(c)^{1/2} [(8-4e_p) c^2 - (1+e_p) theta (1-c^2)] dc,

with q(c) = theta + a c^2, a := 1 - theta. With A = int q^{1/2} dc and B = int c^2 q^{1/2} dc,

    A = [1 + theta Lam(a)] / 2,   B = [2 - theta - theta^2 Lam(a)] / (8 a),
    Lam(a) = artanh(sqrt a)/sqrt a (a > 0),  arctan(sqrt(-a))/sqrt(-a) (a < 0),  1 (a = 0),

so that  G(theta) = 1 + (3/2) theta + (3/2) theta^2 Lam(1-theta)  and
F(theta; e_p) = [16 - 8e_p - (10-2e_p) theta + 3(1+e_p) theta^2 - theta^2 (12 - 3(1+e_p) theta) Lam]
/ (12 (1 - theta)).  Exact anchors: G(1) = 4, F(1; e_p) = (4/3)(1 - e_p), G(0) = 1, F(0) = (4-2e_p)/3.

Division of eq. (11) by (1 - e_p): with eps = 1 - e_p,
(3/2) F = H + eps M  and  (3/2)[F - eps G] = H - eps K, where
H = (4 + 2 theta) B - 2 theta A  (no e_p; H(1) = 0, H = (1-theta) h(theta), h(1) = 8/5),
M = 4B + theta(A - B),  K = 5 theta A + (2 - 5 theta) B  (K(1) = 4).
Eq. (11) is therefore (1 - theta) h(theta) = (1 - e_p) K(theta): theta(e_p = 1) = 1 exactly and
1 - theta = (5/2)(1 - e_p) + O((1-e_p)^2), which is eq. (11a). Near theta = 1 (|a| <= 1/4) A, B and
h are evaluated from their Taylor series in a (coefficients from int_0^1 (1-c^2)^n dc), so no
cancellation occurs; the series converges for |a| < 1.

The ballistic plate model behind footnote [f3] (and psi for the sine)
--------------------------------------------------------------------
Particles arrive at the plate from the Maxwellian gas above with the flux distribution
|v| exp(-v^2/(2 T_z)) (v < 0), uniformly in time, and fly ballistically (no gravity over the plate's
stroke; only the plate's own motion z_b(t) with velocity V_b(t) matters). Every collision is elastic
in the plate frame (v -> 2 V_b - v); a particle can be hit again before it escapes (the plate
catches it), which is where erf(2/gamma), erf(3/gamma) of [f3] come from. With c the incoming speed,
y = c/u and x = 1/gamma = u / sqrt(2 T_z), let eta(y) = y <gain>(c) / u^2, where <gain> is the mean
kinetic-energy gain (v_out^2 - c^2)/2 over the arrival phase. Then

    psi(gamma) = (1/2) x^2 int_0^oo eta(y) exp(-x^2 y^2) dy.

Triangle (|V_b| = u = 4 a f): a particle slower than u is hit only by the rising plate,
gain = 2u^2 + 2uc; for c > u a fraction (c+u)/(2c) is hit by the rising plate (same gain) and
(c-u)/(2c) by the falling one, leaving with w = c - 2u; if w < u the rising plate catches it again
with probability 1 for w < 0 and (u-w)/(u+w) for 0 < w < u (uniform hit height; exact geometry),
giving w' = 2u - w. Hence eta = 2y + 2y^2 (y < 1), -3 + 8y - y^2 (1 < y < 2), 9 - 2y + y^2
(2 < y < 3), 4y (y > 3), and the Gaussian moments of this piecewise quadratic reproduce [f3]
term by term (tested). The same code with z_b = a sin(2 pi f t) gives psi for the sine
(:func:`psi_sine`); eta = 4 y <V_b^2>/u^2 = 4y above 3 max|V_b| / u for both drives, so psi -> 1.

Normalisation (a disagreement with the paper): the prefactor 1/2 above is what reproduces [f3]
together with eq. (13). The downward particle flux of the Maxwellian gas at the plate is
n(0) sqrt(T_z/(2 pi)) (the same flux the paper's eq. (12) uses for the side walls); with it the
prefactor would be 1/sqrt(2), i.e. eq. (13) with ``psi`` from [f3] is sqrt(2) smaller than the
energy input of the very model [f3] is derived from (also in the gamma -> oo limit:
Q_in -> 2 sqrt(2) N g <V_b^2> / sqrt(pi T_z), the standard small-amplitude result). The fluxes
here follow eq. (13) as printed; :data:`KINETIC_QIN_FACTOR` = sqrt(2) is the factor that would
make it consistent.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np
from scipy import integrate, optimize, special

from .params import ParameterError  # the project's common input-error type (names the parameter)
from .params import _number        # number conversion with the same named errors as the engine
from .params import DRIVES as BOX_DRIVES, GRID_AXES, SPECS  # the parameters' names, units, defaults

G_DEFAULT = SPECS["g"].default
DRIVES = tuple(d for d in BOX_DRIVES if d != "static")  # the model needs a moving plate
PSI_MODELS = ("exact", "unity")
KINETIC_QIN_FACTOR = math.sqrt(2.0)  # Q_in(kinetic flux n0 sqrt(T/2pi)) / Q_in(eq. 13)
QIN_MODELS = ("paper", "kinetic")   # eq. (13) as printed | times KINETIC_QIN_FACTOR (not the default)


def qin_factor(qin_model):
    """1 for eq. (13) as printed ('paper'), sqrt(2) for the kinetic plate flux ('kinetic')."""
    if qin_model not in QIN_MODELS:
        raise ParameterError("qin_model", f"unknown qin_model {qin_model!r}; choose one of {QIN_MODELS}")
    return 1.0 if qin_model == "paper" else KINETIC_QIN_FACTOR


class TheoryError(ValueError):
    """The model has no (stationary) solution for the given parameters, or a solve failed."""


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


def _horner(coef, a):
    out = np.zeros_like(a)
    for cf in coef[::-1]:
        out = out * a + cf
    return out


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
    if np.any(th < 0) or np.any(~np.isfinite(th)):
        raise ValueError("theta must be finite and >= 0")
    return th


def _parts(theta):
    """(A, B, h) with H = (1 - theta) h; series for |1 - theta| <= 1/4, closed forms otherwise."""
    th = _theta_array(theta)
    a = 1.0 - th
    near = np.abs(a) <= _ASER
    an = np.where(near, a, 0.0)
    A_s, B_s, h_s = _horner(_AL, an), _horner(_BE, an), _horner(_HH, an)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = _lam(np.where(near, 0.5, a), np.where(near, 0.5, th))
        t2lam = np.where(th == 0, 0.0, th * th * lam)            # theta^2 Lam -> 0 as theta -> 0
        tlam = np.where(th == 0, 0.0, th * lam)
        A_c = 0.5 * (1.0 + tlam)
        B_c = (2.0 - th - t2lam) / (8.0 * np.where(near, 1.0, a))
        H_c = (4.0 + 2.0 * th) * B_c - 2.0 * th * A_c
        h_c = H_c / np.where(near, 1.0, a)
    return np.where(near, A_s, A_c), np.where(near, B_s, B_c), np.where(near, h_s, h_c)


def G(theta):
    """G(theta) of eq. (10): 4 int_0^1 (theta + (1-theta)c^2)^{3/2} dc = 1 + 3/2 theta + 3/2 theta^2 Lam."""
    th = _theta_array(theta)
    A, B, _ = _parts(th)
    return 4.0 * (th * A + (1.0 - th) * B)  # eq. (10)


def F(theta, e_p):
    """F(theta; e_p) of eq. (8), = (2/3)[H(theta) + (1 - e_p) M(theta)] (see module docstring)."""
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
    """F from the single explicit formula of the module docstring (no series; for the tests)."""
    th = np.asarray(theta, dtype=float)
    lam = _lam(1.0 - th)
    e = np.asarray(e_p, dtype=float)
    num = 16 - 8 * e - (10 - 2 * e) * th + 3 * (1 + e) * th**2 - th**2 * (12 - 3 * (1 + e) * th) * lam
    return num / (12.0 * (1.0 - th))


def G_closed_explicit(theta):
    th = np.asarray(theta, dtype=float)
    return 1.0 + 1.5 * th + 1.5 * th**2 * _lam(1.0 - th)


# ---------------------------------------------------------------- high-precision references
def _mp():
    import mpmath
    return mpmath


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


# =============================================================================== fluxes
def plate_speed(drive, a, f):
    """u of eq. (13): pi sqrt(2) a f (sine), 4 a f (triangle)."""
    if drive == "sine":
        return math.pi * math.sqrt(2.0) * a * f
    if drive == "triangle":
        return 4.0 * a * f
    raise ParameterError("drive", f"unknown drive {drive!r}; choose one of {DRIVES}")


def gamma_of(T_z, u):
    """gamma = sqrt(2 T_z / u^2), eq. (13)."""
    return np.sqrt(2.0 * np.asarray(T_z, dtype=float)) / u


def _pp_prefactor(N, r_p, L, g):
    return (N * r_p / L) ** 2 * g * math.sqrt(math.pi)


def Q_z(T_xy, T_z, N, r_p, L, e_p, g=G_DEFAULT):
    """Eq. (8): (1 + e_p) (N r_p / L)^2 g sqrt(pi T_z) F(T_xy / T_z)."""
    return (1 + e_p) * _pp_prefactor(N, r_p, L, g) * np.sqrt(T_z) * F(np.asarray(T_xy) / T_z, e_p)


def Q_pp(T_xy, T_z, N, r_p, L, e_p, g=G_DEFAULT):
    """Eq. (10): (1 - e_p^2) (N r_p / L)^2 g sqrt(pi T_z) G(T_xy / T_z)."""
    return (1 - e_p**2) * _pp_prefactor(N, r_p, L, g) * np.sqrt(T_z) * G(np.asarray(T_xy) / T_z)


def Q_w(T_xy, N, L, e_w):
    """Eq. (12): 4 (1 - e_w^2) N T_xy^{3/2} / (L sqrt(2 pi))."""
    return 4.0 * (1 - e_w**2) * N * np.asarray(T_xy, dtype=float) ** 1.5 / (L * math.sqrt(2 * math.pi))


def Q_in(T_z, N, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper"):
    """Eq. (13): 2 N g u^2 psi(gamma) / sqrt(pi T_z) (times sqrt(2) for qin_model='kinetic')."""
    u = plate_speed(drive, a, f)
    return (qin_factor(qin_model) * 2.0 * N * g * u**2 * psi(gamma_of(T_z, u), drive, psi_model)
            / np.sqrt(math.pi * np.asarray(T_z)))


def fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper",
           model="paper", corrections=None):
    """All four fluxes (dict) at given temperatures; model/corrections as in :func:`solve`."""
    if model != "paper" or corrections:
        qm, cs = _model_args(model, qin_model, corrections)
        if cs is not None:
            from . import corrections as C
            return C.fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, cs)
        qin_model = qm
    return {"Q_in": Q_in(T_z, N, drive, a, f, g, psi_model, qin_model), "Q_pp": Q_pp(T_xy, T_z, N, r_p, L, e_p, g),
            "Q_w": Q_w(T_xy, N, L, e_w), "Q_z": Q_z(T_xy, T_z, N, r_p, L, e_p, g)}


# =============================================================================== psi(gamma)
# ---- triangle: footnote [f3]
_ETA_TRI = {  # eta(y) on [k-1, k] as (p, q, r): p + q y + r y^2 (derived, see module docstring)
    1: (0, 2, 2), 2: (-3, 8, -1), 3: (9, -2, 1)}


def _eta_moments_tri(n):
    """mu_k = int_0^3 eta(y) y^k dy (exact fractions), k = 0..n."""
    mus = []
    for k in range(n + 1):
        s = Fraction(0)
        for hi, (p, q, r) in _ETA_TRI.items():
            lo = hi - 1
            for coef, j in ((p, 0), (q, 1), (r, 2)):
                s += coef * Fraction(hi ** (k + j + 1) - lo ** (k + j + 1), k + j + 1)
        mus.append(s)
    return mus


def _tri_series_coefficients(n=40):
    """psi = sum_n c_n gamma^{-2n}: psi = e^{-9x^2} + (x^2/2) int_0^3 eta e^{-x^2 y^2} dy, x = 1/gamma."""
    mu = _eta_moments_tri(2 * n)
    cs = [Fraction(1)]
    for k in range(1, n + 1):
        cs.append(Fraction((-9) ** k, math.factorial(k))
                  + Fraction(1, 2) * (-1) ** (k - 1) * mu[2 * k - 2] / math.factorial(k - 1))
    return cs


_TRI_SER_FRAC = _tri_series_coefficients()
_TRI_SER = np.array([float(c) for c in _TRI_SER_FRAC])
GAMMA_SERIES_TRI = 4.0   # psi_triangle switches from [f3] to the 1/gamma^2 series here
_GAMMA_ERFC_TRI = 1.0    # below: the erfc-regrouped form of [f3] (the printed form cancels as gamma -> 0)


def _psi_tri_closed(gamma):
    """[f3] as printed (erf form) for gamma >= 1, regrouped with erfc for gamma < 1 (no cancellation)."""
    g = np.asarray(gamma, dtype=float)
    x = 1.0 / g
    e1, e4, e9 = np.exp(-x * x), np.exp(-4 * x * x), np.exp(-9 * x * x)
    head = 0.25 * (2 + 3 * e1 - 6 * e4 + 3 * e9)
    pre = math.sqrt(math.pi) / (8.0 * g)
    c1, c2, c3 = special.erfc(x), special.erfc(2 * x), special.erfc(3 * x)
    small = (6 * (c2 - c1) + 18 * (c2 - c3) + g * g * (2 - 3 * c1 + 2 * c2 - c3))
    big = (6 + 3 * g * g) * special.erf(x) - (24 + 2 * g * g) * special.erf(2 * x) + (18 + g * g) * special.erf(3 * x)
    return head + pre * np.where(g < _GAMMA_ERFC_TRI, small, big)


def _psi_tri_series(gamma):
    x2 = 1.0 / np.asarray(gamma, dtype=float) ** 2
    return _horner(_TRI_SER, x2)


def psi_triangle_minus_one(gamma):
    """psi_triangle - 1 with full relative accuracy for gamma >= GAMMA_SERIES_TRI (series), else psi - 1."""
    g = np.asarray(gamma, dtype=float)
    x2 = 1.0 / np.maximum(g, GAMMA_SERIES_TRI) ** 2
    out = np.where(g >= GAMMA_SERIES_TRI, x2 * _horner(_TRI_SER[1:], x2), psi_triangle(g) - 1.0)
    return out if out.ndim else float(out)


def psi_triangle(gamma):
    """psi(gamma) for triangular driving, footnote [f3]; series in 1/gamma^2 for gamma >= 4."""
    g = np.asarray(gamma, dtype=float)
    if np.any(~(g > 0)):
        raise ValueError("gamma must be > 0")
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        big = g >= GAMMA_SERIES_TRI
        out = np.where(big, _psi_tri_series(np.where(big, g, GAMMA_SERIES_TRI)),
                       _psi_tri_closed(np.where(big, 1.0, g)))
    return out if out.ndim else float(out)


def psi_triangle_mp(gamma, dps=60):
    """[f3] evaluated in mpmath at ``dps`` digits (reference)."""
    mp = _mp()
    with mp.workdps(dps):
        g = mp.mpf(gamma)
        x = 1 / g
        return (mp.mpf(1) / 4 * (2 + 3 * mp.exp(-x**2) - 6 * mp.exp(-4 * x**2) + 3 * mp.exp(-9 * x**2))
                + mp.sqrt(mp.pi) / (8 * g) * ((6 + 3 * g**2) * mp.erf(x) - (24 + 2 * g**2) * mp.erf(2 * x)
                                             + (18 + g**2) * mp.erf(3 * x)))


def psi_from_eta_tri_exact(gamma):
    """psi from the derived piecewise-quadratic eta via exact Gaussian moments (checks [f3] term by term)."""
    g = np.asarray(gamma, dtype=float)
    x = 1.0 / g
    sp = math.sqrt(math.pi)

    def m(j, lo, hi):  # int_lo^hi y^j e^{-x^2 y^2} dy
        if j == 0:
            return sp / (2 * x) * (special.erf(hi * x) - special.erf(lo * x))
        if j == 1:
            return (np.exp(-(lo * x) ** 2) - np.exp(-(hi * x) ** 2)) / (2 * x * x)
        return (lo * np.exp(-(lo * x) ** 2) - hi * np.exp(-(hi * x) ** 2)) / (2 * x * x) + m(0, lo, hi) / (2 * x * x)
    tot = np.exp(-9 * x * x) / (0.5 * x * x)  # tail 4y for y > 3
    for hi, (p, q, r) in _ETA_TRI.items():
        lo = hi - 1
        tot = tot + p * m(0, lo, hi) + q * m(1, lo, hi) + r * m(2, lo, hi)
    return 0.5 * x * x * tot


# ---- the ballistic plate model (generic waveform; time in periods, lengths in a, speeds in a f)
class _Waveform:
    name = ""
    u = 1.0        # the paper's u of eq. (13), in units of a f
    U = 1.0        # max |V_b|
    special = ()   # phases (in [0, 1)) where the plate motion is not smooth or turns

    def z(self, t):
        raise NotImplementedError

    def v(self, t):
        raise NotImplementedError

    def seg(self, t):
        """Label of the smooth piece of the motion at time t (kinks separate pieces)."""
        return np.zeros(np.shape(t), dtype=np.int64)

    def crit(self, t0, w):
        """(n, k) times in (t0, t0 + 1), nan-padded, where the line of slope w can touch the plate
        tangentially or the plate has a kink: between them line - plate is monotone."""
        raise NotImplementedError


class _Triangle(_Waveform):
    name, u, U, special = "triangle", 4.0, 4.0, (0.0, 0.5)

    def z(self, t):
        tau = np.mod(t, 1.0)
        return np.where(tau < 0.5, -1.0 + 4.0 * tau, 3.0 - 4.0 * tau)

    def v(self, t):
        return np.where(np.mod(t, 1.0) < 0.5, 4.0, -4.0)

    def seg(self, t):
        return np.floor(2.0 * np.asarray(t)).astype(np.int64) % 2

    def crit(self, t0, w):
        t0 = np.asarray(t0, dtype=float)
        base = np.floor(2.0 * t0)[:, None] / 2.0
        cand = base + np.array([0.5, 1.0, 1.5])[None, :]
        ok = (cand > t0[:, None]) & (cand < t0[:, None] + 1.0)
        return np.where(ok, cand, np.nan)


class _Sine(_Waveform):
    name, u, U, special = "sine", math.pi * math.sqrt(2.0), 2 * math.pi, (0.0, 0.25, 0.5, 0.75)

    def z(self, t):
        return np.sin(2 * np.pi * t)

    def v(self, t):
        return 2 * np.pi * np.cos(2 * np.pi * t)

    def crit(self, t0, w):
        t0 = np.asarray(t0, dtype=float)
        w = np.broadcast_to(np.asarray(w, dtype=float), t0.shape)
        r = w / (2 * np.pi)
        inside = np.abs(r) < 1
        ph = np.arccos(np.clip(r, -1, 1)) / (2 * np.pi)
        k = np.floor(t0)[:, None] + np.array([0.0, 1.0, 2.0])[None, :]
        cand = np.concatenate([k + ph[:, None], k - ph[:, None]], axis=1)
        ok = inside[:, None] & (cand > t0[:, None]) & (cand < t0[:, None] + 1.0)
        return np.where(ok, cand, np.nan)


WAVEFORMS = {"triangle": _Triangle(), "sine": _Sine()}


def _next_hit(wf, ts, zs, w):
    """First t in (ts, ts + 1] where the line z = zs + w (t - ts) meets the plate (nan: escapes).

    After a reflection the particle rises faster than the plate; if it is not caught within one
    period it never is, since line - plate grows by w > 0 per period (w <= 0: always caught)."""
    cr = wf.crit(ts, w)
    pts = np.sort(np.concatenate([cr, (ts + 1.0)[:, None]], axis=1), axis=1)  # nan sorts last
    d = zs[:, None] + w[:, None] * (pts - ts[:, None]) - wf.z(pts)
    neg = (d <= 0) & np.isfinite(pts)
    # the first breakpoint after a reflection is a maximum of d (d grows right after the hit); a
    # value <= 0 there is round-off of a breakpoint very close to ts, never a crossing
    neg[:, 0] &= ~(pts[:, 0] < ts + 1.0)
    has = neg.any(axis=1)
    j = np.argmax(neg, axis=1)
    n = len(ts)
    hi = pts[np.arange(n), j]
    lo = np.where(j > 0, pts[np.arange(n), np.maximum(j - 1, 0)], ts)
    hi, lo = np.where(has, hi, ts + 1.0), np.where(has, lo, ts)
    # safeguarded Newton on the monotone bracket: d(lo) > 0 >= d(hi)
    x = hi.copy()
    dx = zs + w * (x - ts) - wf.z(x)
    live = has & (hi - lo > 0) & (dx != 0)
    for _ in range(200):
        if not live.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - dx / np.where(live, w - wf.v(x), 1.0)
        xn = np.where((xn > lo) & (xn < hi) & np.isfinite(xn), xn, 0.5 * (lo + hi))
        dn = zs + w * (xn - ts) - wf.z(xn)
        pos = dn > 0
        lo = np.where(live & pos, xn, lo)
        hi = np.where(live & ~pos, xn, hi)
        x, dx = np.where(live, xn, x), np.where(live, dn, dx)
        live &= (hi - lo > 4e-16 * (1.0 + np.abs(hi))) & (np.abs(dx) > 1e-15 * (1.0 + np.abs(w)))
    return np.where(has, x, np.nan)


_MAX_HITS = 120      # beyond: the particle rides the plate (relative speed -> 0) and leaves at max|V_b|
_SIG_HITS = 12       # collision sequences are told apart up to this many hits


def _trajectories(wf, c, th):
    """First hits at phases th of particles arriving with speeds c: (valid, weight, gain, sig).

    valid: a genuine first hit (V_b + c > 0 and the backward flight line stays above the plate for
    one period, which suffices by periodicity); weight = V_b(th) + c (hit rate per unit phase);
    gain = (w_final^2 - c^2)/2; sig: signature of the collision sequence (hit count up to
    _SIG_HITS and the smooth pieces of the plate motion hit), constant where the integrand is smooth.
    A particle still caught after _MAX_HITS hits moves with the plate at vanishing relative speed
    (plate frame: elastic bouncing in the plate's inertial force) and leaves it at max |V_b|."""
    th = np.asarray(th, dtype=float).ravel()
    c = np.broadcast_to(np.asarray(c, dtype=float), th.shape).ravel()
    n = th.size
    zh, vh = wf.z(th), wf.v(th)
    weight = vh + c
    valid = weight > 0
    cb = wf.crit(th - 1.0, -c)
    db = zh[:, None] + c[:, None] * (th[:, None] - cb) - wf.z(cb)
    valid &= ~np.any(np.isfinite(cb) & (db <= 0) & (cb < th[:, None]), axis=1)
    w = 2.0 * vh + c
    t, z = th.copy(), zh.copy()
    nh = np.ones(n, dtype=np.int64)
    sig = wf.seg(th).astype(np.int64)
    active = valid & (w < wf.U)
    for k in range(1, _MAX_HITS):
        if not active.any():
            break
        idx = np.nonzero(active)[0]
        tn = _next_hit(wf, t[idx], z[idx], w[idx])
        hit = np.isfinite(tn)
        ih = idx[hit]
        t[ih] = tn[hit]
        z[ih] = wf.z(t[ih])
        w[ih] = 2.0 * wf.v(t[ih]) - w[ih]
        nh[ih] += 1
        if k < _SIG_HITS:
            sig[ih] += wf.seg(t[ih]) << k
        active[:] = False
        active[ih] = w[ih] < wf.U
    w = np.where(active, wf.U, w)   # riding limit
    sig = np.where(valid, np.minimum(nh, _SIG_HITS) * (1 << _SIG_HITS) + sig, -1)
    return valid, np.where(valid, weight, 0.0), 0.5 * (w * w - c * c), sig


def plate_flux_integrals(c, waveform, M=256, order=24, extra=False):
    """(I, J) = int_0^1 (V_b + c) valid (gain, 1) d(phase) for incoming speeds c (array, units a f).

    extra=True also returns P = int (V_b + c) valid (c + w_final) and H = int (V_b + c) valid n_hits
    (momentum given and plate hits per arrival, times c; n_hits counted up to _SIG_HITS), used by
    granular.corrections.

    J must equal c (every arriving particle hits once first); I / c is the mean energy gain per
    particle. The phase integral is split where the collision sequence changes (located by
    bisection to machine precision, islands inside a grid cell included) and at the waveform's
    special phases; on each piece t = a + (b-a)(1 - cos(pi s))/2 (which also removes square-root
    end-point singularities of grazing hits) and Gauss-Legendre in s. Vectorised over c."""
    wf = WAVEFORMS[waveform] if isinstance(waveform, str) else waveform
    cs = np.atleast_1d(np.asarray(c, dtype=float))
    nc = cs.size
    # uniform nodes plus geometric clusters at the special phases: windows of first hits of slow
    # particles (just before the plate's top) and re-hit islands sit next to them and shrink to
    # zero width as c -> 0 or at thresholds of c
    sp = np.asarray(wf.special, float)
    geo = np.ldexp(1.0, -np.arange(7, 52, 2))
    grid = np.unique(np.mod(np.concatenate([np.linspace(0.0, 1.0, M + 1)[:-1], sp,
                                            (sp[:, None] + geo[None, :]).ravel(),
                                            (sp[:, None] - geo[None, :]).ravel()]), 1.0))
    grid = np.append(grid, 1.0)
    ng = grid.size
    sig = _trajectories(wf, np.repeat(cs, ng), np.tile(grid, nc))[3].reshape(nc, ng)
    chg = sig[:, :-1] != sig[:, 1:]
    ic, jc = np.nonzero(chg)
    lo, hi, cell_hi, right_sig = grid[jc], grid[jc + 1], grid[jc + 1], sig[ic, jc + 1]
    cc = cs[ic]
    br_c, br_t = [], []
    for _ in range(64):
        if not lo.size:
            break
        s_lo = _trajectories(wf, cc, lo)[3]
        for _ in range(56):   # grid cells are at most 1/M wide: 2^-56 / M is below one ulp
            mid = 0.5 * (lo + hi)
            same = _trajectories(wf, cc, mid)[3] == s_lo
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
        br_c.append(ic)
        br_t.append(hi)
        more = _trajectories(wf, cc, hi)[3] != right_sig   # a further change right of this one
        lo, hi, cell_hi, right_sig, cc, ic = hi[more], cell_hi[more], cell_hi[more], right_sig[more], cc[more], ic[more]
    br_c = np.concatenate(br_c) if br_c else np.zeros(0, dtype=int)
    br_t = np.concatenate(br_t) if br_t else np.zeros(0)
    sl, wl = special.roots_legendre(order)
    s01 = 0.5 * (sl + 1.0)
    tau = 0.5 * (1.0 - np.cos(np.pi * s01))
    dtau = 0.25 * np.pi * np.sin(np.pi * s01) * wl
    base = np.concatenate([[0.0, 1.0], np.asarray(wf.special, float)])
    I, J = np.zeros(nc), np.zeros(nc)
    pieces_c, pieces_a, pieces_b = [], [], []
    for k in range(nc):
        edges = np.unique(np.concatenate([base, br_t[br_c == k]]))
        pieces_c.append(np.full(edges.size - 1, k))
        pieces_a.append(edges[:-1])
        pieces_b.append(edges[1:])
    pc, pa, pb = (np.concatenate(v) for v in (pieces_c, pieces_a, pieces_b))
    nodes = pa[:, None] + (pb - pa)[:, None] * tau[None, :]
    wts = (pb - pa)[:, None] * dtau[None, :]
    _, weight, gain, sg = _trajectories(wf, np.repeat(cs[pc], order), nodes.ravel())
    weight, gain = weight.reshape(nodes.shape), gain.reshape(nodes.shape)
    np.add.at(I, pc, np.sum(wts * weight * gain, axis=1))
    np.add.at(J, pc, np.sum(wts * weight, axis=1))
    if not extra:
        return I, J
    cn = np.repeat(cs[pc], order).reshape(nodes.shape)
    mom = cn + np.sqrt(np.maximum(cn * cn + 2.0 * gain, 0.0))        # c + w_final
    nh = np.maximum(sg.reshape(nodes.shape) >> _SIG_HITS, 0)
    P, H = np.zeros(nc), np.zeros(nc)
    np.add.at(P, pc, np.sum(wts * weight * mom, axis=1))
    np.add.at(H, pc, np.sum(wts * weight * nh, axis=1))
    return I, J, P, H


def eta_ballistic(y, waveform, **kw):
    """eta(y) = I(c)/u^3 at c = y u (the integrand of psi; see the module docstring)."""
    wf = WAVEFORMS[waveform] if isinstance(waveform, str) else waveform
    y = np.atleast_1d(np.asarray(y, dtype=float))
    return plate_flux_integrals(y * wf.u, wf, **kw)[0] / wf.u**3


_PSI_FLUX_NORM = 0.5   # psi = _PSI_FLUX_NORM x^2 int eta e^{-x^2 y^2} dy; 1/2 reproduces [f3] (see docstring)


@lru_cache(maxsize=None)
def _eta_table(waveform, n_cheb=32, n_panels=40, order=10, M=128):
    """eta of the ballistic model, tabulated once per process (a few seconds for the sine).

    [0, Y1] (Y1 = 1, where eta is smooth in s = sqrt(y/Y1)): Chebyshev interpolant of eta / y in s;
    [Y1, 3U/u]: composite Gauss-Legendre nodes (panel edges include U/u and 2U/u, the kinks of the
    triangle's eta); beyond 3U/u eta = 4 y <V_b^2>/u^2 = 4y exactly (no re-hits, all hits first hits).
    eta of the sine has further kinks in (1, 3.2) that the panels do not resolve exactly: the
    composite rule's error there is O(h^2) (measured in scripts/theory_accuracy.py)."""
    wf = WAVEFORMS[waveform]
    Y1, Ytop = min(1.0, wf.U / wf.u), 3.0 * wf.U / wf.u
    k = np.arange(n_cheb)
    xc = np.cos(np.pi * (k + 0.5) / n_cheb)
    s = 0.5 * (xc + 1.0)
    edges = np.unique(np.concatenate([np.linspace(Y1, Ytop, n_panels + 1), [wf.U / wf.u, 2 * wf.U / wf.u]]))
    xl, wl = special.roots_legendre(order)
    a, b = edges[:-1], edges[1:]
    yB = (a[:, None] + 0.5 * (b - a)[:, None] * (xl[None, :] + 1.0)).ravel()
    wB = (0.5 * (b - a)[:, None] * wl[None, :]).ravel()
    yA = Y1 * s * s
    eta = eta_ballistic(np.concatenate([yA, yB]), wf, M=M)
    coefA = np.polynomial.chebyshev.chebfit(xc, eta[:n_cheb] / yA, n_cheb - 1)
    return Y1, coefA, yB, wB, eta[n_cheb:], Ytop


def psi_ballistic(gamma, waveform, **table):
    """psi(gamma) of the ballistic plate model for ``waveform`` ('sine' or 'triangle')."""
    g = np.atleast_1d(np.asarray(gamma, dtype=float))
    if np.any(~(g > 0)):
        raise ValueError("gamma must be > 0")
    Y1, coefA, yB, wB, etaB, Ytop = _eta_table(waveform, **table)
    x = 1.0 / g
    # [0, Y1] in s = sqrt(y / Y1): dy = 2 Y1 s ds; e^{-x^2 y^2} < e^{-81} beyond y = 9/x
    smax = np.sqrt(np.minimum(Y1, 9.0 / x) / Y1)
    sl, wl = special.roots_legendre(96)
    ss = 0.5 * smax[:, None] * (sl[None, :] + 1.0)
    yy = Y1 * ss * ss
    etaA = yy * np.polynomial.chebyshev.chebval(2.0 * ss - 1.0, coefA)
    partA = 0.5 * smax * np.sum(wl[None, :] * etaA * np.exp(-(x[:, None] * yy) ** 2) * 2.0 * Y1 * ss, axis=1)
    partB = np.sum(wB[None, :] * etaB[None, :] * np.exp(-(x[:, None] * yB[None, :]) ** 2), axis=1)
    out = np.exp(-(x * Ytop) ** 2) + _PSI_FLUX_NORM * x * x * (partA + partB)   # tail: eta = 4y
    return out if np.ndim(gamma) else float(out[0])


def psi_sine(gamma):
    """psi(gamma) for sinusoidal driving from the ballistic plate model (the model of [f3])."""
    return psi_ballistic(gamma, "sine")


def psi(gamma, drive, psi_model="exact"):
    """psi(gamma) of eq. (13). psi_model: 'exact' ([f3] / the same model for the sine) or 'unity'."""
    if psi_model not in PSI_MODELS:
        raise ParameterError("psi_model", f"unknown psi_model {psi_model!r}; choose one of {PSI_MODELS}")
    if drive not in DRIVES:
        raise ParameterError("drive", f"unknown drive {drive!r}; choose one of {DRIVES}")
    g = np.asarray(gamma, dtype=float)
    if psi_model == "unity":
        return np.ones_like(g) if g.ndim else 1.0
    return psi_triangle(g) if drive == "triangle" else psi_sine(g)


# =============================================================================== solvers
def theta_asymptote(e_p):
    """Eq. (11a): theta = 1 - (5/2)(1 - e_p)."""
    return 1.0 - 2.5 * (1.0 - np.asarray(e_p, dtype=float))


def _check_unit(name, x):
    x = np.asarray(x, dtype=float)
    if np.any(~np.isfinite(x)) or np.any(x < 0) or np.any(x > 1):
        raise ParameterError(name, f"restitution must lie in [0, 1], got {x.tolist()}")
    return x


def _delta11_scalar(e):
    """delta = 1 - theta at the root of delta h(1 - delta) = (1 - e_p) K(1 - delta), delta in [0, 1]."""
    eps = 1.0 - e
    if eps == 0.0:
        return 0.0

    def fdel(d):
        h, K = eq11_parts(1.0 - d)
        return float(d * h - eps * K)
    # fdel(0) = -4 eps < 0 and fdel(1) = H(0) - eps K(0) = 1 - eps/2 > 0: a proven bracket
    return optimize.brentq(fdel, 0.0, 1.0, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)


def _theta11_scalar(e):
    return 1.0 - _delta11_scalar(e)


def eq11_residual(delta, e_p):
    """Relative residual of eq. (11) divided by (1 - e_p)/(3/2), in delta = 1 - theta:
    |delta h - (1-e_p) K| / (delta h + (1-e_p) K) (0 where both terms vanish, i.e. e_p = 1)."""
    d, e = np.asarray(delta, dtype=float), np.asarray(e_p, dtype=float)
    h, K = eq11_parts(1.0 - d)
    a, b = d * h, (1.0 - e) * K
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a + b > 0, np.abs(a - b) / np.where(a + b > 0, a + b, 1.0), 0.0)


def delta_elastic(e_p):
    """1 - theta of eq. (11), computed directly (full relative accuracy as e_p -> 1)."""
    e = _check_unit("e_p", e_p)
    d = np.vectorize(_delta11_scalar, otypes=[float])(e)
    return d if d.ndim else float(d)


def theta_elastic(e_p):
    """theta = T_xy / T_z for elastic side walls, eq. (11); vectorised over e_p in [0, 1].

    Returns (theta, residual): the unique root in [0, 1) (theta = 1 exactly at e_p = 1) and the
    relative residual of eq. (11) (see :func:`eq11_residual`). Eq. (11) is solved in the divided
    form (1 - theta) h(theta) = (1 - e_p) K(theta) for delta = 1 - theta (module docstring)."""
    e = _check_unit("e_p", e_p)
    d = np.vectorize(_delta11_scalar, otypes=[float])(e)
    th, res = 1.0 - d, eq11_residual(d, e)
    return (th, res) if th.ndim else (float(th), float(res))


@dataclass
class TheoryResult:
    T_xy: float
    T_z: float
    theta: float
    gamma: float
    psi: float
    Q_in: float
    Q_pp: float
    Q_w: float
    Q_z: float
    residual: float
    converged: bool

    def as_dict(self):
        return asdict(self)


def validate(N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact"):
    """Check and convert the model's inputs; raises ParameterError naming the parameter."""
    out = {}
    for name, val in (("N", N), ("r_p", r_p), ("L", L), ("e_p", e_p), ("e_w", e_w), ("a", a), ("f", f), ("g", g)):
        out[name] = _number(name, val)
    if out["N"] < 1:
        raise ParameterError("N", f"need at least one particle, got {N}")
    for name in ("r_p", "L", "g"):
        if out[name] <= 0:
            raise ParameterError(name, f"must be > 0, got {out[name]}")
    for name in ("e_p", "e_w"):
        if not 0.0 <= out[name] <= 1.0:
            raise ParameterError(name, f"restitution must lie in [0, 1], got {out[name]}")
    if out["a"] < 0:
        raise ParameterError("a", f"amplitude must be >= 0, got {out['a']}")
    if out["f"] < 0:
        raise ParameterError("f", f"frequency must be >= 0, got {out['f']}")
    if drive not in DRIVES:
        raise ParameterError("drive", f"unknown drive {drive!r}; choose one of {DRIVES}")
    if psi_model not in PSI_MODELS:
        raise ParameterError("psi_model", f"unknown psi_model {psi_model!r}; choose one of {PSI_MODELS}")
    out["drive"], out["psi_model"] = drive, psi_model
    return out


PSI_MAX = 1.1   # upper bound of psi for both drives (checked in the tests on 1e-3 <= gamma <= 1e8)


def _gamma_from_F(Fv, Lam0_over_F, drive, psi_model):
    """gamma solving eq. (5) at given F: gamma^2 / psi(gamma) = Lam0 / F (inf if F = 0).

    gamma^2/psi is increasing (d ln psi / d ln gamma < 2, tested) from 0 to oo, so the root is
    unique; bracket: gamma_hi^2 = PSI_MAX Lam0/F, and gamma_lo is lowered by decades until the
    sign changes (psi -> 1/2 (triangle), ~ 3.9 gamma (sine) as gamma -> 0)."""
    if Fv <= 0:
        return math.inf, 1.0
    target = Lam0_over_F / Fv
    if psi_model == "unity":
        return math.sqrt(target), 1.0
    lt = math.log(target)

    def phi(lg):
        return 2.0 * lg - math.log(float(psi(math.exp(lg), drive, psi_model))) - lt
    hi = 0.5 * (lt + math.log(PSI_MAX))
    lo = hi - math.log(10.0)
    for _ in range(400):
        if phi(lo) < 0:
            break
        lo -= math.log(10.0)
    else:
        raise TheoryError("could not bracket gamma in eq. (5)")
    if phi(hi) < 0:
        raise TheoryError(f"psi exceeds PSI_MAX = {PSI_MAX} near gamma = {math.exp(hi):.3g}")
    lg = optimize.brentq(phi, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=500)
    gm = math.exp(lg)
    return gm, float(psi(gm, drive, psi_model))


def _model_args(model, qin_model, corrections):
    """(qin_model, corrections or None) for model 'paper' | 'kinetic' | 'corrected' (granular.corrections)."""
    from . import corrections as C
    if model not in C.MODELS:
        raise ParameterError("model", f"unknown model {model!r}; choose one of {C.MODELS}")
    qin_factor(qin_model)
    if model == "kinetic":
        return "kinetic", None
    if model == "paper":
        if corrections:
            raise ParameterError("corrections", "corrections need model='corrected'")
        return qin_model, None
    if qin_model != "paper":
        raise ParameterError("qin_model", "model='corrected' sets the plate flux itself (correction kinetic_flux)")
    return "paper", C.check_corrections(corrections)


def solve(N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper", model="paper",
          corrections=None):
    """Solve eqs. (4), (5) for (T_xy, T_z). model: 'paper' (eqs. as printed; qin_model may be 'kinetic'),
    'kinetic' (= qin_model 'kinetic'), 'corrected' (granular.corrections; ``corrections`` a subset of
    CORRECTIONS, default all). Returns a TheoryResult."""
    qm, cs = _model_args(model, qin_model, corrections)
    if cs is None:
        return _solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, qm)
    from . import corrections as C
    p = validate(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model)
    return C.solve(*(p[k] for k in ("N", "r_p", "L", "e_p", "e_w")), drive, p["a"], p["f"], p["g"], psi_model, cs)


def _solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper"):
    """Solve eqs. (4) Q_in = Q_pp + Q_w and (5) Q_in = Q_z for (T_xy, T_z).

    Reduction: eq. (5) gives T_z = K0 psi(gamma)/F(theta), K0 = 2 N g u^2 / (sqrt(pi)(1+e_p) C),
    C = (N r_p/L)^2 g sqrt(pi), i.e. gamma^2/psi(gamma) = 4 L^2 / (pi (1+e_p) N r_p^2 F(theta)); eq.
    (4) - (5) times F is then one equation for theta:
        Phi(theta) = W theta^{3/2} K0 psi - (2/3)(1+e_p) C [(1-theta) h - (1-e_p) K] F = 0,
    W = 4(1-e_w^2) N/(L sqrt(2 pi)). Phi(0) < 0 and Phi(theta_11) = W theta_11^{3/2} K0 psi > 0, with
    theta_11 the root of eq. (11): brentq on [0, theta_11] (e_w = 1: theta = theta_11)."""
    p = validate(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model)
    N, r_p, L, e_p, e_w, a, f, g = (p[k] for k in ("N", "r_p", "L", "e_p", "e_w", "a", "f", "g"))
    u = plate_speed(drive, a, f)
    if u == 0:
        raise TheoryError("no energy input (a = 0 or f = 0): no stationary solution with T > 0")
    C = _pp_prefactor(N, r_p, L, g)
    kq = qin_factor(qin_model)     # Q_in's prefactor enters K0 and Lam0 = 2 K0 / u^2 linearly
    K0 = kq * 2.0 * N * g * u * u / (math.sqrt(math.pi) * (1 + e_p) * C)
    Lam0 = kq * 4.0 * L * L / (math.pi * (1 + e_p) * N * r_p * r_p)
    W = 4.0 * (1 - e_w**2) * N / (L * math.sqrt(2 * math.pi))
    eps = 1.0 - e_p
    th11 = _theta11_scalar(e_p)

    def state(th):
        Fv = float(F(th, e_p))
        gm, ps = _gamma_from_F(Fv, Lam0, drive, psi_model)
        return Fv, gm, ps

    def Phi(th):
        Fv, gm, ps = state(th)
        h, K = eq11_parts(th)
        return W * th**1.5 * K0 * ps - (2.0 / 3.0) * (1 + e_p) * C * float((1 - th) * h - eps * K) * Fv

    if W == 0.0:
        th = th11
    else:
        if Phi(th11) <= 0:       # W below round-off of the eq. (11) balance: theta = theta_11
            th = th11
        else:
            th = optimize.brentq(Phi, 0.0, th11, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    Fv, gm, ps = state(th)
    if not math.isfinite(gm):
        raise TheoryError("no stationary solution: e_p = 1 and e_w = 1 dissipate no energy (T_z -> oo)")
    T_z = 0.5 * u * u * gm * gm
    T_xy = th * T_z
    q = fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, qin_model)
    q = {k: float(v) for k, v in q.items()}
    res = max(abs(q["Q_in"] - q["Q_pp"] - q["Q_w"]), abs(q["Q_in"] - q["Q_z"])) / q["Q_in"]
    ok = bool(np.isfinite(res) and res < 1e-9 and T_z > 0)
    return TheoryResult(T_xy=T_xy, T_z=T_z, theta=th, gamma=gm, psi=ps, residual=res, converged=ok, **q)


def match_frequency(e_p, N=50, r_p=1.18e-3, L=2.265e-2, e_w=1.0, drive="sine", a=1e-3,
                    ref_e_p=0.9, ref_f=72.648, g=G_DEFAULT, psi_model="exact"):
    """Frequency f at which the predicted T_z(e_p) equals T_z of the reference point (Fig. 3)."""
    T_ref = solve(N, r_p, L, ref_e_p, e_w, drive, a, ref_f, g, psi_model).T_z

    def phi(lf):
        return math.log(solve(N, r_p, L, e_p, e_w, drive, a, math.exp(lf), g, psi_model).T_z / T_ref)
    lf0 = math.log(ref_f) - 0.5 * math.log(solve(N, r_p, L, e_p, e_w, drive, a, ref_f, g, psi_model).T_z / T_ref)
    v0 = phi(lf0)
    if v0 == 0:
        return math.exp(lf0)
    step = math.log(2.0) * (-1 if v0 > 0 else 1)   # T_z increases with f
    lo, hi = lf0, lf0 + step
    for _ in range(200):
        if (phi(hi) > 0) != (v0 > 0):
            break
        lo, hi = hi, hi + step
    else:
        raise TheoryError("match_frequency: could not bracket the frequency")
    return math.exp(optimize.brentq(phi, min(lo, hi), max(lo, hi), xtol=1e-14, rtol=4 * np.finfo(float).eps))


# =============================================================================== grid output
GRID_PARAMS = GRID_AXES
_ATTRS = {   # (units, long_name); a parameter's from granular.params; every variable has units, a label "1"
    **{k: (SPECS[k].unit or "1", SPECS[k].help + (f" ({' | '.join(DRIVES)})" if k == "drive" else ""))
       for k in GRID_PARAMS},
    "T_xy": ("m2 s-2", "horizontal temperature T_xy (model, m = k = 1)"),
    "T_z": ("m2 s-2", "vertical temperature T_z (model, m = k = 1)"),
    "theta": ("1", "temperature ratio T_xy / T_z (model, eqs. 4, 5)"),
    "gamma": ("1", "gamma = sqrt(2 T_z / u^2), eq. (13)"),
    "psi": ("1", "psi(gamma) of eq. (13)"),
    "Q_in": ("W", "energy input rate at the plate, eq. (13) (m = 1 kg)"),
    "Q_pp": ("W", "particle-particle dissipation rate, eq. (10)"),
    "Q_w": ("W", "side-wall dissipation rate, eq. (12)"),
    "Q_z": ("W", "net vertical kinetic energy lost in particle collisions, eq. (8)"),
    "residual": ("1", "max relative residual of eqs. (4), (5)"),
    "converged": ("1", "1 if the solve converged (residual < 1e-9), else 0"),
    "theta_eq11": ("1", "T_xy / T_z for elastic side walls, eq. (11)"),
    "theta_asymptote": ("1", "asymptote 1 - (5/2)(1 - e_p), eq. (11a)"),
}


KINETIC_NAMES = ("T_xy", "T_z", "theta", "Q_in")   # also written with qin_model='kinetic'


VARIANT_NAMES = ("T_xy", "T_z", "theta", "Q_in", "Q_pp", "Q_w", "Q_z")   # written as <name>_variant


def theory_grid(psi_model="exact", models=("paper",), corrections=None, **lists):
    """Model predictions on the cartesian product of the given parameter lists (xarray.Dataset).

    Keyword lists: any of N, r_p, L, e_p, e_w, drive, f, a, g (scalars allowed); missing ones
    take the defaults of :class:`granular.params.Physics` when available. Every given parameter is
    a dimension. Points without a solution get NaN and converged = 0. If ``models`` holds more than
    'paper', <name>_variant variables (leading dimension ``variant``: paper, kinetic, corrected,
    paper+c1, paper+c1+c2, ... in CORRECTIONS order) are added; ``corrections`` as in solve."""
    import itertools
    import xarray as xr
    defaults = {k: SPECS[k].default for k in GRID_PARAMS}
    unknown = set(lists) - set(GRID_PARAMS)
    if unknown:
        raise ParameterError(sorted(unknown)[0], f"unknown grid parameter; choose from {GRID_PARAMS}")
    axes = {}
    for k in GRID_PARAMS:
        if k in lists:
            v = lists[k]
            v = list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v]
            if not v:
                raise ParameterError(k, "empty list")
            axes[k] = v
    dims = list(axes)
    shape = tuple(len(axes[k]) for k in dims)
    names = ("T_xy", "T_z", "theta", "gamma", "psi", "Q_in", "Q_pp", "Q_w", "Q_z", "residual")
    data = {k: np.full(shape, np.nan) for k in names + tuple(k + "_kinetic" for k in KINETIC_NAMES)}
    conv = np.zeros(shape, dtype=np.int8)
    for idx in itertools.product(*(range(n) for n in shape)):
        pt = dict(defaults)
        pt.update({k: axes[k][i] for k, i in zip(dims, idx)})
        validate(**pt, psi_model=psi_model)
        try:
            r = solve(**pt, psi_model=psi_model)
        except TheoryError:
            continue
        for k in names:
            data[k][idx] = getattr(r, k)
        conv[idx] = int(r.converged)
        rk = solve(**pt, psi_model=psi_model, qin_model="kinetic")
        for k in KINETIC_NAMES:
            data[k + "_kinetic"][idx] = getattr(rk, k)
    coords = {k: np.asarray(axes[k], dtype=object if k == "drive" else float) for k in dims}
    if "N" in coords:
        coords["N"] = coords["N"].astype(float)
    ds = xr.Dataset({k: (dims, v) for k, v in data.items()}, coords=coords)
    ds["converged"] = (dims, conv)
    if [m for m in models if m != "paper"]:
        from . import corrections as C
        for m in models:
            _model_args(m, "paper", corrections if m == "corrected" else None)
        ds = C.add_variants(ds, axes, dims, defaults, psi_model, corrections)
    ep = np.asarray(axes.get("e_p", [defaults["e_p"]]), dtype=float)
    t11, _ = theta_elastic(ep)
    edim = ["e_p"] if "e_p" in dims else []
    ds["theta_eq11"] = (edim, t11 if edim else float(t11[0]))
    ds["theta_asymptote"] = (edim, theta_asymptote(ep) if edim else float(theta_asymptote(ep)[0]))
    if "drive" in ds.coords:
        ds = ds.assign_coords(drive=np.asarray(axes["drive"], dtype=str))
    for k in list(ds.variables):
        if k in _ATTRS:
            ds[k].attrs["units"], ds[k].attrs["long_name"] = _ATTRS[k]
        elif k.endswith("_kinetic") and k[:-8] in _ATTRS:
            u, ln = _ATTRS[k[:-8]]
            ds[k].attrs["units"], ds[k].attrs["long_name"] = u, ln + " (eq. 13 times sqrt(2): kinetic plate flux)"
    ds.attrs.update({"title": "van der Meer & Reimann model: eqs. (4), (5), (8)-(13)", "psi_model": psi_model,
                     "Conventions": "CF-1.8"})
    return ds


def write_dataset(ds, path):
    """Write ``ds`` to netCDF atomically, as it is (no CF annotation added)."""
    from .io import atomic_write
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4"))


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


def ingredients(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper",
                model="paper", corrections=None):
    """Model collision rates [s-1] and means per collision at given temperatures (dict: nu_plate,
    dE_plate [J], dp_plate [kg m s-1], nu_wall, dE_wall [J], nu_pp; m = 1 kg), see granular.corrections."""
    from . import corrections as C
    qm, cs = _model_args(model, qin_model, corrections)
    return C.ingredients(float(T_xy), float(T_z), N, r_p, L, e_p, e_w, drive, a, f, g, psi_model,
                         cs if cs is not None else (), qin_model=qm)


from .corrections import CORRECTIONS, MODELS  # noqa: E402,F401  (names -> one-line descriptions)
