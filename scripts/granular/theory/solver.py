"""Stationary temperatures of the model: eq. (11) (elastic side walls), eqs. (4) + (5) in general
(:func:`solve`, any model), input checks, and the frequency matching of Fig. 3."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from functools import lru_cache

import numpy as np
from scipy import optimize

from ..params import (
    ParameterError,  # the project's common input-error type (names the parameter)
    _number,  # number conversion with the same named errors as the engine
)
from .common import DRIVES, G_DEFAULT, PSI_MODELS, TheoryError, _model_args, qin_factor
from .energy_fluxes import _pp_prefactor, fluxes
from .integrals import F, eq11_parts
from .plate import plate_speed, psi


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
    form (1 - theta) h(theta) = (1 - e_p) K(theta) for delta = 1 - theta (MODEL.md)."""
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


def solve(N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper", model="paper",
          corrections=None):
    """Solve eqs. (4), (5) for (T_xy, T_z). model: 'paper' (eqs. as printed; qin_model may be 'kinetic'),
    'kinetic' (= qin_model 'kinetic'), 'corrected' (granular.corrections; ``corrections`` a subset of
    CORRECTIONS, default all). Returns a TheoryResult."""
    qm, cs = _model_args(model, qin_model, corrections)
    if cs is None:
        return _solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, qm)
    from .. import corrections as corrected_model
    p = validate(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model)
    return corrected_model.solve(*(p[k] for k in ("N", "r_p", "L", "e_p", "e_w")), drive, p["a"], p["f"], p["g"],
                                 psi_model, cs)


def _solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g=G_DEFAULT, psi_model="exact", qin_model="paper"):
    """Solve eqs. (4) Q_in = Q_pp + Q_w and (5) Q_in = Q_z for (T_xy, T_z).

    Reduction: eq. (5) gives T_z = K0 psi(gamma)/F(theta), K0 = 2 N g u^2 / (sqrt(pi)(1+e_p) C),
    C = (N r_p/L)^2 g sqrt(pi), i.e. gamma^2/psi(gamma) = 4 L^2 / (pi (1+e_p) N r_p^2 F(theta)); eq.
    (4) - (5) times F is then one equation for theta:
        Phi(theta) = W theta^{3/2} K0 psi - (2/3)(1+e_p) C [(1-theta) h - (1-e_p) K] F = 0,
    W = 4(1-e_w^2) N/(L sqrt(2 pi)). Phi(0) < 0 and Phi(theta_11) = W theta_11^{3/2} K0 psi > 0, with
    theta_11 the root of eq. (11): brentq on [0, theta_11] (e_w = 1: theta = theta_11)."""
    p = validate(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model)
    qin_factor(qin_model)
    # a copy: the cached result is shared by every caller with the same inputs
    return replace(_solve_paper_cached(*(p[k] for k in ("N", "r_p", "L", "e_p", "e_w")), drive,
                                       p["a"], p["f"], p["g"], psi_model, qin_model))


@lru_cache(maxsize=4096)
def _solve_paper_cached(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, qin_model):
    """:func:`_solve_paper` on validated inputs, once per process: theory_grid and every variant of
    granular.corrections (each corrected solve starts from it) solve the same points again."""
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
