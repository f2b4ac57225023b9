"""Derived corrections to the van der Meer & Reimann model (derivations: scripts/granular/MODEL.md).

Every correction multiplies one or more of the paper's fluxes, eqs. (8), (10), (12), (13), by a
factor computed from (T_xy, T_z) and the parameters; nothing here is fitted. ``solve`` finds the
temperatures of eqs. (4), (5) with the corrected fluxes; ``ingredients`` gives the collision rates
and the means per collision that the MD measures. Units SI with m = k = 1, as in granular.theory.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from functools import lru_cache

import numpy as np
from scipy import optimize, special

from .params import ParameterError

CORRECTIONS = OrderedDict([
    ("kinetic_flux", "plate flux n(0) sqrt(T_z/2pi), as eq. (12) uses at the walls: Q_in x sqrt(2)"),
    ("plate_momentum", "plate arrival rate from the momentum balance N g = rate x <dp> (heated upward "
                       "flux): Q_in x T_z / M(gamma)"),
    ("accessible_area", "particle centres fill (L - 2 r_p)^2 only: Q_w x L/L', Q_pp and Q_z x (L/L')^2"),
    ("contact_cut", "contact spheres cut by the side walls and the plate: pair rate x (1 - r_p/L')^2 "
                    "x (1 - plate cap)"),
    ("wall_momentum", "side walls carry P_xx = n T_xy: wall hit rate and Q_w x 2/(1 + e_w)"),
    ("enskog", "Enskog: chi(sigma) in the pair rate, contact density at the side walls, and the "
               "hydrostatic n(z) with the Enskog P_zz"),
])
DERIVED = tuple(CORRECTIONS)   # all of them are derived; none is fitted
MODELS = ("paper", "kinetic", "corrected")

from . import theory  # noqa: E402  (after CORRECTIONS: theory imports it from here)


def check_corrections(corrections):
    """Tuple of correction names in CORRECTIONS order (ParameterError for an unknown name)."""
    if corrections is None:
        return DERIVED
    if isinstance(corrections, str):
        corrections = [c for c in corrections.split(",") if c.strip()]
    names = [str(c).strip() for c in corrections]
    for c in names:
        if c not in CORRECTIONS:
            raise ParameterError("corrections", f"unknown correction {c!r}; choose from {tuple(CORRECTIONS)}")
    return tuple(c for c in CORRECTIONS if c in names)


def ablation_names(corrections):
    """The ablation steps 'paper+c1', 'paper+c1+c2', ...: the printed model with the corrections
    added in turn (in the given order)."""
    cs = list(corrections)
    return ["paper+" + "+".join(cs[:k + 1]) for k in range(len(cs))]


def variant_names(corrections=None):
    """'paper', 'kinetic', 'corrected' and the ablation steps (:func:`ablation_names`)."""
    return ["paper", "kinetic", "corrected"] + ablation_names(check_corrections(corrections))


def parse_variant(name, corrections=None):
    """(model, corrections) of a variant name from :func:`variant_names`."""
    if name in ("paper", "kinetic"):
        return name, None
    if name == "corrected":
        return "corrected", check_corrections(corrections)
    if name.startswith("paper+"):
        return "corrected", check_corrections(name[6:].split("+"))
    raise ParameterError("variant", f"unknown variant {name!r}")


# =============================================================================== plate (eq. 13)
# Per particle arriving with speed c = y u (Maxwellian downward flux at T_z), the ballistic plate
# model of granular.theory gives the mean momentum taken up, u m(y), and the mean number of plate hits
# h(y). For the triangle both are exact piecewise forms (MODEL.md); y m(y) and y h(y):
_YM_TRI = {1: (0, 2, 2), 2: (-1, 4, 1), 3: (11, -6, 3)}       # p + q y + r y^2 on [k-1, k]; 2 + 2y^2 beyond
_YH_TRI = {1: (0, 1, 0), 2: (-0.5, 1.5, 0), 3: (1.5, 0.5, 0)}  # y beyond 3


def _gauss_moment(j, lo, hi, x):
    """int_lo^hi y^j exp(-x^2 y^2) dy for j = 0, 1, 2 (hi may be inf)."""
    sp = math.sqrt(math.pi)
    ehi = 0.0 if math.isinf(hi) else math.exp(-(hi * x) ** 2)
    elo = math.exp(-(lo * x) ** 2)
    m0 = sp / (2 * x) * (special.erfc(lo * x) - (0.0 if math.isinf(hi) else special.erfc(hi * x)))
    if j == 0:
        return m0
    if j == 1:
        return (elo - ehi) / (2 * x * x)
    hie = 0.0 if math.isinf(hi) else hi * ehi
    return (lo * elo - hie) / (2 * x * x) + m0 / (2 * x * x)


def _poly_gauss(pieces, tail, x):
    tot = 0.0
    for hi, coef in pieces.items():
        tot += sum(c * _gauss_moment(j, hi - 1, hi, x) for j, c in enumerate(coef) if c)
    return tot + sum(c * _gauss_moment(j, 3.0, math.inf, x) for j, c in enumerate(tail) if c)


@lru_cache(maxsize=None)
def _sine_table(n_panels=48, order=10):
    """y m(y) and y h(y) of the sine on composite Gauss-Legendre nodes of [0, 3U/u] (ballistic model)."""
    wf = theory.WAVEFORMS["sine"]
    ytop = 3.0 * wf.U / wf.u
    edges = np.unique(np.concatenate([np.linspace(0.0, ytop, n_panels + 1), [wf.U / wf.u, 2 * wf.U / wf.u]]))
    xl, wl = special.roots_legendre(order)
    a, b = edges[:-1], edges[1:]
    y = (a[:, None] + 0.5 * (b - a)[:, None] * (xl[None, :] + 1.0)).ravel()
    w = (0.5 * (b - a)[:, None] * wl[None, :]).ravel()
    _, J, P, H = theory.plate_flux_integrals(y * wf.u, wf, M=128, extra=True)
    return y, w, y * P / J / wf.u, y * H / J, ytop


def plate_moments(gamma, drive, psi_model="exact"):
    """(M/T_z, H): flux-averaged momentum per arriving particle / (T_z / <c>-flux) and plate hits per
    arrival, for a Maxwellian downward flux at T_z = u^2 gamma^2 / 2.

    M = int_0^oo phi(c) c <dp>(c) dc (phi the 1-D Maxwellian), M/T_z = (2 x^3/sqrt(pi)) int y m e^{-x^2y^2},
    x = 1/gamma; H = 2 x^2 int y h e^{-x^2 y^2} dy. Large gamma: M/T_z = 1 + <V_b^2>/T_z, H = 1."""
    g = float(gamma)
    x = 1.0 / g
    if psi_model == "unity":
        return 1.0 + 2.0 * x * x, 1.0
    if drive == "triangle":
        im = _poly_gauss(_YM_TRI, (2.0, 0.0, 2.0), x)
        ih = _poly_gauss(_YH_TRI, (0.0, 1.0, 0.0), x)
    else:
        y, w, ym, yh, ytop = _sine_table()
        e = np.exp(-(x * y) ** 2)
        im = float(np.sum(w * ym * e)) + 2.0 * _gauss_moment(2, ytop, math.inf, x) + 2.0 * _gauss_moment(0, ytop, math.inf, x)
        ih = float(np.sum(w * yh * e)) + _gauss_moment(1, ytop, math.inf, x)
    return 2.0 * x**3 / math.sqrt(math.pi) * im, 2.0 * x * x * ih


# =============================================================================== density profile
def chi_cs(phi):
    """Carnahan-Starling contact value chi(sigma) = (1 - phi/2)/(1 - phi)^3."""
    return (1.0 - 0.5 * phi) / (1.0 - phi) ** 3


def _dchi(phi):
    return (2.5 - phi) / (1.0 - phi) ** 4


_GL = special.roots_legendre(64)


def pair_and_wall_factors(T_xy, T_z, N, r_p, L, e_p, g, active):
    """(pair, wall) factors: A_pair int n^2 chi c_plate dz / (N^2 g/(2 L^2 T_z)) and
    L_wall int n chi_w dz / (N/L), for the corrections in ``active`` (see MODEL.md)."""
    acc, cut, ens = "accessible_area" in active, "contact_cut" in active, "enskog" in active
    if not (acc or cut or ens):
        return 1.0, 1.0
    Lc = L - 2.0 * r_p if acc else L
    A = Lc * Lc
    sig = 2.0 * r_p
    axy = (1.0 - r_p / Lc) ** 2 if cut else 1.0
    paper_pp = N * N * g / (2.0 * L * L * T_z)
    if not ens:
        k = 2.0 * g / T_z
        ks = k * sig
        capf = 0.5 * (1 - math.exp(-ks) - (1 - math.exp(-ks) * (1 + ks)) / ks) if cut else 0.0
        n0 = N * g / (A * T_z)
        I = A * axy * n0 * n0 / k * (1.0 - capf)
        return I / paper_pp, Lc * (N / A) / (N / L)
    th = T_xy / T_z
    vp = 4.0 / 3.0 * math.pi * r_p**3
    Bz = 2.0 * (1 + e_p) * (3 + 2 * th) / 5.0        # P_zz = n T_z (1 + Bz phi chi)
    Bx = 2.0 * (1 + e_p) * (4 + 1 / th) / 5.0        # P_xx = n T_xy (1 + Bx phi chi)

    def p(ph):
        return ph * (1 + Bz * ph * chi_cs(ph))

    def dp(ph):
        return 1 + Bz * (2 * ph * chi_cs(ph) + ph * ph * _dchi(ph))
    target = g * vp * N / (A * T_z)                   # p(phi0): P_zz(0) = N g / A
    # p(phi) >= phi rises from 0 to oo on [0, 1): phi0 <= target (phi0 > ~0.5 is outside Enskog's range)
    phi0 = optimize.brentq(lambda ph: p(ph) - target, 0.0, min(target, 1.0 - 1e-12), xtol=1e-16, rtol=1e-15)
    xs, ws = _GL
    ph = 0.5 * phi0 * (xs + 1.0)
    w = 0.5 * phi0 * ws
    # dz = -(T_z/g) p'(phi)/phi dphi
    I2 = (T_z / g) * np.sum(w * ph * chi_cs(ph) * dp(ph)) / vp**2           # int n^2 chi dz
    I1w = (T_z / g) * np.sum(w * (1 + Bx * ph * chi_cs(ph)) * dp(ph)) / vp    # int n chi_w dz
    if cut:   # subtract int_0^sigma n^2 chi cap dz, cap = (1 - z/sigma)/2; phi(z) by RK4 from phi0
        nst = 32
        h = sig / nst
        f = lambda z_, y_: -g * y_ / (T_z * dp(y_))  # noqa: E731
        zs, ys, y_ = [0.0], [phi0], phi0
        for i in range(nst):
            z_ = i * h
            k1 = f(z_, y_); k2 = f(z_ + h / 2, y_ + h / 2 * k1); k3 = f(z_ + h / 2, y_ + h / 2 * k2)
            k4 = f(z_ + h, y_ + h * k3)
            y_ = y_ + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            zs.append(z_ + h); ys.append(y_)
        zs, ys = np.array(zs), np.array(ys)
        integ = ys * ys * chi_cs(ys) * 0.5 * (1 - zs / sig) / vp**2
        I2 -= h / 3 * (integ[0] + integ[-1] + 4 * integ[1:-1:2].sum() + 2 * integ[2:-1:2].sum())  # Simpson
    return A * axy * I2 / paper_pp, Lc * I1w / (N / L)


# =============================================================================== fluxes
def factors(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=theory.G_DEFAULT, psi_model="exact", corrections=None):
    """Multipliers of eqs. (13), (10), (12), (8) for the given corrections (dict Q_in, Q_pp, Q_w, Q_z)."""
    act = check_corrections(corrections)
    fin = theory.KINETIC_QIN_FACTOR if "kinetic_flux" in act else 1.0
    if "plate_momentum" in act:
        u = theory.plate_speed(drive, a, f)
        fin /= plate_moments(float(theory.gamma_of(T_z, u)), drive, psi_model)[0]
    fpp, fw = pair_and_wall_factors(float(T_xy), float(T_z), N, r_p, L, e_p, g, act)
    if "wall_momentum" in act:
        fw *= 2.0 / (1.0 + e_w)
    return {"Q_in": fin, "Q_pp": fpp, "Q_w": fw, "Q_z": fpp}


def fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=theory.G_DEFAULT, psi_model="exact", corrections=None):
    q = theory.fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, "paper")
    fa = factors(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, corrections)
    return {k: float(q[k]) * fa[k] for k in q}


def solve(N, r_p, L, e_p, e_w, drive, a, f, g=theory.G_DEFAULT, psi_model="exact", corrections=None):
    """Eqs. (4), (5) with corrected fluxes: root in (ln T_xy, ln T_z) started from the kinetic solution."""
    act = check_corrections(corrections)
    if not act:
        return theory._solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, "paper")
    if act == ("kinetic_flux",):
        return theory._solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, "kinetic")
    r0 = theory._solve_paper(N, r_p, L, e_p, e_w, drive, a, f, g, psi_model,
                             "kinetic" if "kinetic_flux" in act else "paper")
    args = (N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, act)

    def res(v):
        q = fluxes(math.exp(v[0]), math.exp(v[1]), *args)
        return [(q["Q_in"] - q["Q_pp"] - q["Q_w"]) / q["Q_in"], (q["Q_in"] - q["Q_z"]) / q["Q_in"]]
    try:
        sol = optimize.root(res, [math.log(r0.T_xy), math.log(r0.T_z)], method="hybr", options={"xtol": 1e-13})
        T_xy, T_z = math.exp(sol.x[0]), math.exp(sol.x[1])
        q = fluxes(T_xy, T_z, *args)
    except (ValueError, OverflowError, ZeroDivisionError) as e:
        raise theory.TheoryError(f"corrected model: no solution found ({e})") from e
    resid = max(abs(q["Q_in"] - q["Q_pp"] - q["Q_w"]), abs(q["Q_in"] - q["Q_z"])) / q["Q_in"]
    u = theory.plate_speed(drive, a, f)
    gm = float(theory.gamma_of(T_z, u))
    return theory.TheoryResult(T_xy=T_xy, T_z=T_z, theta=T_xy / T_z, gamma=gm,
                               psi=float(theory.psi(gm, drive, psi_model)),
                               residual=resid, converged=bool(np.isfinite(resid) and resid < 1e-9), **q)


# =============================================================================== ingredients
def ingredients(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g=theory.G_DEFAULT, psi_model="exact", corrections=None,
                qin_model="paper"):
    """Model collision rates [s-1] and means per collision (m = 1 kg: J, kg m s-1) at given temperatures.

    nu_plate counts every plate hit (re-hits included, as the MD does); dE_plate = Q_in/nu_plate,
    dp_plate = mean momentum per hit of the ballistic plate model; nu_wall, dE_wall = Q_w/nu_wall;
    nu_pp = pair collision rate (1/2) pi sigma^2 <|g|> int n^2 dV (times the pair factor)."""
    act = check_corrections(corrections)
    q = fluxes(T_xy, T_z, N, r_p, L, e_p, e_w, drive, a, f, g, psi_model, act)
    if qin_model == "kinetic" and "kinetic_flux" not in act:
        q["Q_in"] *= theory.KINETIC_QIN_FACTOR
    u = theory.plate_speed(drive, a, f)
    Mt, H = plate_moments(float(theory.gamma_of(T_z, u)), drive, psi_model)
    flux = math.sqrt(T_z / (2 * math.pi))                              # downward flux per unit n(0)
    # n(0) L^2 = N g / T_z (eq. 3), or N g / M from the momentum balance (plate_momentum)
    arrivals = N * g * flux / (Mt * T_z if "plate_momentum" in act else T_z)
    nu_plate = arrivals * H
    dp_plate = Mt * T_z / flux / H                                     # <dp> per hit = M / flux / H
    fpp, fw = pair_and_wall_factors(T_xy, T_z, N, r_p, L, e_p, g, act)
    if "wall_momentum" in act:
        fw *= 2.0 / (1.0 + e_w)
    nu_wall = fw * 4.0 * N * math.sqrt(T_xy / (2 * math.pi)) / L
    A, _, _ = theory._parts(T_xy / T_z)
    gbar = 4.0 * math.sqrt(T_z / math.pi) * float(A)                  # <|v1 - v2|>, eq. (6)
    nu_pp = fpp * 0.5 * math.pi * (2 * r_p) ** 2 * gbar * N * N * g / (2 * L * L * T_z)
    return {"nu_plate": nu_plate, "dE_plate": q["Q_in"] / nu_plate, "dp_plate": dp_plate,
            "nu_wall": nu_wall, "dE_wall": q["Q_w"] / nu_wall, "nu_pp": nu_pp,
            "pp_per_plate": 2.0 * nu_pp / nu_plate}   # a particle's pair collisions per plate collision


# =============================================================================== grid output
def add_variants(ds, axes, dims, defaults, psi_model, corrections):
    """Add <name>_variant (leading dimension ``variant``, :func:`variant_names`) and
    converged_variant to a theory_grid dataset (theory.theory_grid calls this)."""
    import itertools
    shape = tuple(len(axes[k]) for k in dims)
    vnames = variant_names(corrections)
    vd = {k: np.full((len(vnames),) + shape, np.nan) for k in theory.VARIANT_NAMES}
    vconv = np.zeros((len(vnames),) + shape, dtype=np.int8)
    for idx in itertools.product(*(range(n) for n in shape)):
        pt = dict(defaults)
        pt.update({k: axes[k][i] for k, i in zip(dims, idx)})
        for iv, vn in enumerate(vnames):
            mod, cs = parse_variant(vn, corrections)
            try:
                r = theory.solve(**pt, psi_model=psi_model, model=mod, corrections=cs)
            except theory.TheoryError:
                continue
            vconv[(iv,) + idx] = int(r.converged)
            if r.converged:           # a solution that did not converge is no prediction: left NaN
                for k in theory.VARIANT_NAMES:
                    vd[k][(iv,) + idx] = getattr(r, k)
    for k in theory.VARIANT_NAMES:
        u, ln = theory._ATTRS[k]
        ds[k + "_variant"] = (["variant"] + dims, vd[k], {"units": u, "long_name": ln + " (model variant)"})
    ds["converged_variant"] = (["variant"] + dims, vconv, {"units": "1", "long_name": theory._ATTRS["converged"][1]})
    ds = ds.assign_coords(variant=np.asarray(vnames, dtype=str))
    ds.attrs["corrections"] = "; ".join(f"{k}: {v}" for k, v in CORRECTIONS.items())
    return ds
