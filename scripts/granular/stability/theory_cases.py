"""Theory cases: F, G, psi, theta(e_p) and the solver at their limits, against their own mpmath and
Monte Carlo references. They do not import the engine."""
from __future__ import annotations

import math

import numpy as np

from .. import checks
from .common import nan_max, rel_err, short
from .record import Record

FG_TOL = 1e-13


def fg_limits_checks(m):
    """The expectation of theory_FG_limits from its measured numbers (the case's metrics)."""
    names = {"G": "G", "F": "F(theta; e_p < 1)", "F1": "F(theta; 1) (-> 0, no cancellation)",
             "h": "h of eq. (11)", "K": "K of eq. (11)"}
    return ([checks.check(f"{label}: worst |x/mpmath - 1|", m[f"worst_{k}"], FG_TOL,
                          op="<=") for k, label in names.items()]
            + [checks.check("|G(0) - 1|", m["G0_err"], 0.0, op="<="),
               checks.check("F(0; e) / ((4 - 2e)/3) - 1, worst of e = 0, 0.5, 1", m["F0_err"], 1e-15, op="<=")])


def case_theory_FG_limits(level):
    """F and G as theta -> 0 (down to the smallest subnormal) and -> 1 (to 1 ulp) against mpmath."""
    import mpmath as mp

    from .. import theory
    tiny = [5e-324, 1e-300, 1e-100, 1e-30, 1e-17]            # 0 < theta < eps/2: 1 - theta rounds to 1
    ths0 = [1e-16, 1e-12, 1e-8]
    ths1 = [float(np.nextafter(1.0, 0.0)), 1 - 2.0 ** -50, 1 - 1e-15, 1 - 1e-12, 1 - 1e-9,
            float(np.nextafter(1.0, 2.0)), 1 + 1e-15, 1 + 1e-12]

    def worst_over(ths):
        worst = {"G": 0.0, "F": 0.0, "F1": 0.0, "h": 0.0, "K": 0.0}
        for th in ths:
            # enough digits that 1 - theta is exact in the reference (theta down to 5e-324)
            dps = max(60, int(-math.log10(th)) + 40) if th > 0 else 60
            for e in (0.0, 0.5, 1.0):
                fm, gm = theory.FG_mp(th, e, dps=dps)
                worst["G"] = nan_max(worst["G"], rel_err(theory.G(th), gm))
                if fm != 0:
                    key = "F1" if e == 1.0 else "F"
                    worst[key] = nan_max(worst[key], rel_err(theory.F(th, e), fm))
            # h and K of the divided eq. (11), in mpmath from A, B (no series)
            with mp.workdps(dps):
                t = mp.mpf(th)
                a = 1 - t
                if a != 0:
                    lam = mp.atanh(mp.sqrt(a)) / mp.sqrt(a) if a > 0 else mp.atan(mp.sqrt(-a)) / mp.sqrt(-a)
                    A = (1 + t * lam) / 2
                    B = (2 - t - t * t * lam) / (8 * a)
                    hm = ((4 + 2 * t) * B - 2 * t * A) / a
                    Km = 5 * t * A + (2 - 5 * t) * B
                    with np.errstate(all="ignore"):
                        h, K = theory.eq11_parts(th)
                    worst["h"] = nan_max(worst["h"], rel_err(h, hm))
                    worst["K"] = nan_max(worst["K"], rel_err(K, Km))
        return worst
    with np.errstate(all="ignore"):
        w_main = worst_over(ths0 + ths1)
        w_tiny = worst_over(tiny)
        nan_at = [th for th in tiny if not np.isfinite(float(theory.G(th)))]
        g0_err = abs(float(theory.G(0.0)) - 1.0)
        f0_err = nan_max(*[rel_err(theory.F(0.0, e), (4 - 2 * e) / 3) for e in (0.0, 0.5, 1.0)])
    rec = Record(case="theory_FG_limits", group="theory")
    rec.metrics = {**{f"worst_{k}": nan_max(w_main[k], w_tiny[k]) for k in w_main},
                   **{f"worst_main_{k}": v for k, v in w_main.items()}, **{f"worst_tiny_{k}": v for k, v in w_tiny.items()},
                   "n_nan_tiny": len(nan_at), "G0_err": g0_err, "F0_err": f0_err}
    rec.outcome = ("theta >= 1e-16 and near 1: worst " + ", ".join(f"{k} {short(v)}" for k, v in w_main.items())
                   + "; 0 < theta < 1.1e-16: worst " + ", ".join(f"{k} {short(v)}" for k, v in w_tiny.items())
                   + (f" (G is NaN at theta = {', '.join(f'{x:g}' for x in nan_at)})" if nan_at else ""))
    rec.judge(fg_limits_checks(rec.metrics), "theta in {5e-324 .. 1e-8} and 1 +- {1 ulp .. 1e-9}, e_p in {0, 0.5, 1}, "
              "against mpmath closed forms (>= 60 digits; a non-finite value counts as an infinite error)")
    rec.guards = "n/a"
    return rec


def psi_range_checks(m):
    """The expectation of theory_psi_range from its measured numbers (the case's metrics)."""
    return [checks.check("non-finite psi values", m["n_nonfinite"], 0, op="<=", unit="count"),
            checks.check("psi values outside 0 < psi <= PSI_MAX", m["n_out_of_bounds"], 0, op="<=", unit="count"),
            checks.check("largest |d ln psi / d ln gamma| between grid points (the solver's bound: 2)",
                         m["max_dlnpsi"], 2.0,
                         op="<="),
            checks.check("psi_triangle vs mpmath [f3]: worst |x/ref - 1|", m["tri_vs_mp"], 1e-14, op="<="),
            checks.check("|psi(1e12) - 1|, worse drive", m["psi_1e12_minus_1"], 1e-15, op="<="),
            checks.check("gamma in {0, -1, NaN} without a ValueError", m["n_bad_gamma_accepted"], 0, op="<=",
                         unit="count"),
            checks.check("unknown drive raises a ParameterError naming 'drive'", m["drive_named"], 1, op=">=",
                         unit="count")]


def case_theory_psi_range(level):
    """psi for both drives on gamma in [1e-3, 1e8] (and beyond): finite, bounded, smooth; triangle vs
    mpmath on a 300-point grid; both -> 1 as gamma -> oo; bad gamma is a clear error."""
    from .. import theory
    g = np.geomspace(1e-3, 1e8, 300 if level == "full" else 40)
    ps, pt = theory.psi_sine(g), theory.psi_triangle(g)
    ref = np.array([float(theory.psi_triangle_mp(x, dps=40)) for x in g])
    e_tri = nan_max(*np.abs(pt / ref - 1))
    both = np.r_[ps, pt]
    n_fin = int(np.count_nonzero(~np.isfinite(both)))
    n_oob = int(np.count_nonzero(~((both > 0) & (both <= theory.PSI_MAX))))
    # no jumps: |d ln psi| <= 2 |d ln gamma| between grid points (the bound the solver relies on)
    dlg = np.diff(np.log(g))
    jump = nan_max(np.max(np.abs(np.diff(np.log(ps))) / dlg), np.max(np.abs(np.diff(np.log(pt))) / dlg))
    beyond = {x: (float(theory.psi(x, "sine")), float(theory.psi(x, "triangle"))) for x in (1e-6, 1e12, 1e300)}
    errs = []
    for bad in (0.0, -1.0, float("nan")):
        try:
            theory.psi(bad, "sine")
            errs.append(False)
        except ValueError:
            errs.append(True)
    try:
        theory.psi(1.0, "square")
        named = False
    except theory.ParameterError as e:
        named = "drive" in str(e)
    rec = Record(case="theory_psi_range", group="theory")
    rec.metrics = {"tri_vs_mp": e_tri, "max_dlnpsi": jump, "n_nonfinite": n_fin, "n_out_of_bounds": n_oob,
                   "psi_1e12_minus_1": nan_max(abs(beyond[1e12][0] - 1), abs(beyond[1e12][1] - 1)),
                   "n_bad_gamma_accepted": errs.count(False), "drive_named": int(named)}
    rec.outcome = (f"{g.size} points: triangle vs mpmath {short(e_tri)}; largest |d ln psi / d ln gamma| {jump:.3f}; "
                   f"psi(1e-6) = {beyond[1e-6][0]:.3g} (sine), {beyond[1e-6][1]:.6f} (triangle); psi(1e12) - 1 = "
                   f"{beyond[1e12][0] - 1:.1e}, {beyond[1e12][1] - 1:.1e}; bad gamma errors {errs}, drive named {named}")
    rec.judge(psi_range_checks(rec.metrics), f"psi(gamma) of both drives on {g.size} points, 1e-3 <= gamma <= 1e8")
    rec.guards = "n/a"
    return rec


def _stratified_uniforms(n, rng):
    """(u_t, u_c, m): 2 m^2 >= n points, two independent uniform points in each cell of an m x m
    grid on the unit square (cell k = rows 2k, 2k+1), so a pair's difference gives its cell's variance."""
    m = max(1, math.ceil(math.sqrt(n / 2)))
    i, j = np.divmod(np.repeat(np.arange(m * m), 2), m)
    return (i + rng.uniform(size=i.size)) / m, (j + rng.uniform(size=j.size)) / m, m


def _mc_plate_gain(gamma, drive, n, rng, ncheck=400):
    """Independent Monte Carlo of the ballistic plate model (no gravity over the stroke, as in
    [f3]): flux-weighted Maxwellian arrivals at a uniformly random time onto z_b(t); every hit is
    elastic in the plate frame; the particle is followed until it can no longer be caught (above
    the plate's reach while moving up). Returns psi estimate = <total gain> / (4 u^2), its
    standard error and the number of samples (>= n). Units: a = 1, w = 1 (period 2 pi).

    Arrival phase and speed are stratified (_stratified_uniforms): the gain is smooth in both
    over most of the square, so the same error needs ~10-100 x fewer samples than iid draws. The
    error is the stratified one, from the pair differences, (1/H) sqrt(sum (x1 - x2)^2 / 4)."""
    a, w = 1.0, 1.0
    if drive == "sine":
        zb = lambda t: a * np.sin(w * t)  # noqa: E731
        vb = lambda t: a * w * np.cos(w * t)  # noqa: E731
        u = a * w / math.sqrt(2.0)
    else:
        per = 2 * math.pi / w

        def zb(t):
            p = np.mod(t / per, 1.0)
            return np.where(p < 0.25, 4 * a * p, np.where(p < 0.75, a * (2 - 4 * p), a * (4 * p - 4)))

        def vb(t):
            p = np.mod(t / per, 1.0)
            return np.where((p >= 0.25) & (p < 0.75), -4 * a / per, 4 * a / per)
        u = 4 * a / per
    T_z = 0.5 * (gamma * u) ** 2
    u_t, u_c, m = _stratified_uniforms(n, rng)
    n = u_t.size
    # flux-weighted speeds: p(c) ~ c exp(-c^2 / 2T) -> c = sqrt(-2 T ln U), U in (0, 1]
    c = np.sqrt(-2 * T_z * np.log(1.0 - u_c))
    # arrival: the particle comes down along z = a + c (t_a - t) ... from above the reach; the time
    # at which it passes z = a is uniform over a period
    t = u_t * (2 * math.pi / w)
    z = np.full(n, a)
    v = -c
    gain = np.zeros(n)
    active = np.ones(n, dtype=bool)
    for _ in range(200):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        # next contact: first s > 0 with z + v s = zb(t + s), scanning ahead
        ti, zi, vi = t[idx], z[idx], v[idx]
        # horizon: particle leaves z <= a when moving up, else reaches -a
        s_max = np.where(vi > 0, (a - zi) / np.maximum(vi, 1e-300), (zi + a) / np.maximum(-vi, 1e-300))
        s_max = np.minimum(s_max, 50 * 2 * math.pi / w) + 1e-12
        ds = np.minimum(s_max / ncheck, (2 * math.pi / w) / ncheck)
        found = np.zeros(idx.size, dtype=bool)
        s_hit = np.zeros(idx.size)
        s_prev = np.zeros(idx.size) + 1e-13 * (2 * math.pi / w)
        h_prev = zi + vi * s_prev - zb(ti + s_prev)
        k = 0
        while True:
            k += 1
            s_cur = np.minimum(s_prev + ds, s_max)
            h_cur = zi + vi * s_cur - zb(ti + s_cur)
            new = (~found) & (h_cur < 0) & (h_prev >= 0)
            if new.any():
                lo, hi = s_prev[new], s_cur[new]
                tt, zz, vv = ti[new], zi[new], vi[new]
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    hm = zz + vv * mid - zb(tt + mid)
                    lo = np.where(hm >= 0, mid, lo)
                    hi = np.where(hm >= 0, hi, mid)
                s_hit[new] = hi
                found |= new
            done = found | (s_cur >= s_max)
            if done.all() or k > 100 * ncheck:
                break
            s_prev, h_prev = np.where(done, s_prev, s_cur), np.where(done, h_prev, h_cur)
        hit = idx[found]
        th = t[hit] + s_hit[found]
        vbh = vb(th)
        v_in = v[hit]
        v_out = 2 * vbh - v_in
        gain[hit] += 0.5 * (v_out ** 2 - v_in ** 2)
        t[hit] = th
        z[hit] = zb(th)
        v[hit] = v_out
        active[:] = False
        active[hit] = True
        # an upward particle faster than any plate speed can never be caught again
        vmax = a * w if drive == "sine" else 4 * a / (2 * math.pi / w)
        active[hit[v_out > vmax]] = False
    psi = gain / (4 * u * u)
    d = psi[0::2] - psi[1::2]
    return float(psi.mean()), float(math.sqrt(np.sum(d * d) / 4) / (m * m)), n


PSI_MC_TOL = 0.01     # |psi_MC/psi - 1|: psi(3) - 1 is 2-3 %, so the unity model fails at every gamma tested
PSI_MC_ERR = 0.25     # the MC is sized for a standard error of PSI_MC_TOL / 4 (a 4 sigma band)


def psi_mc_sample_size(rel_std, tol=PSI_MC_TOL, frac=PSI_MC_ERR, n_min=2000, n_max=2_000_000):
    """Samples for a relative standard error of ``frac`` x ``tol`` given the per-sample relative
    standard deviation ``rel_std`` (from a pilot run)."""
    return int(min(n_max, max(n_min, math.ceil((rel_std / (frac * tol)) ** 2))))


def psi_mc_checks(rows):
    """rows: (drive, gamma, MC mean, MC standard error, psi, n)."""
    return [checks.check(f"{d} gamma={g:g}: psi_MC / psi - 1", m / r - 1, PSI_MC_TOL, err=s / r, note=f"n = {n}")
            for d, g, m, s, r, n in rows]


def case_theory_psi_mc(level):
    """psi from an independent Monte Carlo of the plate model: triangle (checks the MC against the
    exact [f3]) and sine (the MC is the only independent reference for psi_sine)."""
    from .. import theory
    rng = np.random.default_rng(77)
    n_pilot = 4000
    gammas = (0.3, 1.0, 3.0) if level == "full" else (1.0,)
    rows = []
    for drive in ("triangle", "sine"):
        for gm in gammas:
            ref = float(theory.psi(gm, drive))
            _, s0, n0 = _mc_plate_gain(gm, drive, n_pilot, rng)
            # a stratified error falls at least as fast as 1/sqrt(n): sizing up from the pilot is
            # conservative, sizing down is not (hence n >= the pilot's size)
            n = psi_mc_sample_size(s0 * math.sqrt(n0) / ref, n_min=n0)
            m, s, n = _mc_plate_gain(gm, drive, n, rng)
            rows.append((drive, gm, m, s, ref, n))
    rec = Record(case="theory_psi_mc", group="theory")
    rec.outcome = "; ".join(f"{d} gamma={g:g}: MC {m:.4f}+-{s:.4f} vs {r:.4f} ({(m - r) / s:+.1f} sigma, n = {n})"
                            for d, g, m, s, r, n in rows)
    rec.judge(psi_mc_checks(rows), f"independent Monte Carlo of the ballistic plate model, sized for a standard error "
              f"of {PSI_MC_ERR:g} x the tolerance")
    rec.metrics = {**{f"{d}_{g:g}_dev_sigma": (m - r) / s for d, g, m, s, r, n in rows},
                   **{f"{d}_{g:g}_n": n for d, g, m, s, r, n in rows},
                   **{f"{d}_{g:g}_rel_err": s / r for d, g, m, s, r, n in rows}}
    rec.guards = "n/a"
    return rec


def _theta11_mp(e_p, dps=60):
    """Root of eq. (11) F(theta; e_p) = (1 - e_p) G(theta) at dps digits (closed forms in mpmath)."""
    import mpmath as mp

    from .. import theory
    with mp.workdps(dps):
        e = mp.mpf(e_p)
        if e == 1:
            return mp.mpf(1)

        def f(th):
            Fv, Gv = theory.FG_mp(th, e, dps=dps)
            return Fv - (1 - e) * Gv
        lo, hi = mp.mpf(0), 1 - mp.mpf(10) ** (-dps + 5)
        for _ in range(dps * 4):
            mid = (lo + hi) / 2
            if f(mid) > 0:
                lo = mid
            else:
                hi = mid
        return (lo + hi) / 2


def theta_ep_checks(m):
    """The expectation of theory_theta_ep from its measured numbers (the case's metrics)."""
    return [checks.check("theta: worst |x/mpmath root - 1|", m["worst_theta_rel"], 1e-14, op="<="),
            checks.check("1 - theta: worst |x/mpmath root - 1|", m["worst_delta_rel"], 1e-10, op="<="),
            checks.check("|theta(e_p = 1) - 1|", m["theta1_err"], 0.0, op="<=")]


def case_theory_theta_ep(level):
    from .. import theory
    rows = []
    worst_th = 0.0
    worst_d = 0.0
    for e in (0.0, 1e-12, 0.5, 1 - 1e-12, 1.0):
        th, res = theory.theta_elastic(e)
        ref = _theta11_mp(e)
        eth = rel_err(th, ref)
        d = theory.delta_elastic(e)
        dref = 1 - ref
        ed = rel_err(d, dref) if dref != 0 else abs(d)
        worst_th = nan_max(worst_th, eth)
        worst_d = nan_max(worst_d, ed)
        rows.append((e, th, eth, ed))
    rec = Record(case="theory_theta_ep", group="theory")
    rec.metrics = {"worst_theta_rel": worst_th, "worst_delta_rel": worst_d, "theta1_err": abs(float(rows[-1][1]) - 1.0)}
    rec.outcome = "; ".join(f"e_p={e:.12g}: theta={t:.15g} (err {short(a)}, 1-theta err {short(b)})" for e, t, a, b in rows)
    rec.judge(theta_ep_checks(rec.metrics), "theta(e_p) of eq. (11) at e_p in {0, 1e-12, 0.5, 1-1e-12, 1} against an "
              "mpmath root (60 digits, bisection on F - (1-e_p) G; 1 - theta ~ 2.5e-12 at e_p = 1 - 1e-12)")
    rec.guards = "n/a"
    return rec


def _solve_mp_triangle(N, r_p, L, e_p, e_w, a, f, g, start, dps=40):
    """Eqs. (4), (5) for the triangle drive solved in mpmath (FG_mp, psi_triangle_mp): returns
    (T_xy, T_z) by Newton iteration from ``start`` in log variables."""
    import mpmath as mp

    from .. import theory
    with mp.workdps(dps):
        N, r_p, L, e_p, e_w, a, f, g = (mp.mpf(x) for x in (N, r_p, L, e_p, e_w, a, f, g))
        u = 4 * a * f
        C = (N * r_p / L) ** 2 * g * mp.sqrt(mp.pi)

        def eqs(lx, lz):
            Txy, Tz = mp.exp(lx), mp.exp(lz)
            th = Txy / Tz
            Fv, Gv = theory.FG_mp(th, e_p, dps=dps)
            gam = mp.sqrt(2 * Tz) / u
            ps = theory.psi_triangle_mp(gam, dps=dps)
            qin = 2 * N * g * u * u * ps / mp.sqrt(mp.pi * Tz)
            qpp = (1 - e_p ** 2) * C * mp.sqrt(Tz) * Gv
            qw = 4 * (1 - e_w ** 2) * N * Txy ** mp.mpf(1.5) / (L * mp.sqrt(2 * mp.pi))
            qz = (1 + e_p) * C * mp.sqrt(Tz) * Fv
            return [(qin - qpp - qw) / qin, (qin - qz) / qin]
        x = mp.findroot(eqs, (mp.log(start[0]), mp.log(start[1])), tol=mp.mpf(10) ** (-dps + 8))
        return float(mp.exp(x[0])), float(mp.exp(x[1]))


def solver_checks(m):
    """The expectation of theory_solver from its measured numbers (the case's metrics)."""
    return [checks.check("solves not converged or not finite", m["n_failed"], 0, op="<=", unit="count"),
            checks.check("flux residual, worst", m["worst_residual"], 1e-12, op="<="),
            checks.check("triangle (T_xy, T_z) vs an independent mpmath Newton solve, worst |x/ref - 1|",
                         m["worst_vs_mp"],
                         1e-11, op="<="),
            checks.check("e_w = 1: solves whose theta is not eq. (11) exactly", m["n_ew1_not_eq11"], 0, op="<=",
                         unit="count"),
            checks.check("e_w = 1: T_z/u^2 strong vs weak driving, worst |x/ref - 1|", m["worst_scaling_ew1"], 1e-12,
                         op="<="),
            checks.check("e_w = 0, very weak driving: theta vs eq. (11), worst |x/ref - 1|",
                         m["worst_weak_ew0_vs_eq11"],
                         1e-9, op="<="),
            checks.check("e_w = 0, very strong driving: solves with theta >= eq. (11)", m["n_strong_ew0_not_below"], 0,
                         op="<=", unit="count")]


def case_theory_solver(level):
    """The general solver over N = 1 .. 1e6, e_w in {0, 1}, very weak and very strong driving."""
    from .. import theory
    base = dict(r_p=1.18e-3, L=4.8e-2, e_p=0.9, g=9.81)
    drives = {"weak": (1e-9, 1e-3), "strong": (1e-1, 1e3)}     # (a, f): triangle u = 4e-12 and 400 m/s
    Ns = (1, 1e3, 1e6) if level == "full" else (1, 1e6)
    th11 = theory.theta_elastic(base["e_p"])[0]
    worst = {"residual": 0.0, "vs_mp": 0.0, "scaling_ew1": 0.0, "weak_ew0_vs_eq11": 0.0}
    n_failed = n_ew1_not_eq11 = 0
    gam = []
    th_strong_ew0 = []
    for N in Ns:
        for drive in ("triangle", "sine"):
            for e_w in (0.0, 1.0):
                res = {}
                for dname, (a, f) in drives.items():
                    r = theory.solve(N, base["r_p"], base["L"], base["e_p"], e_w, drive, a, f)
                    res[dname] = r
                    n_failed += not bool(r.converged and np.isfinite([r.T_xy, r.T_z, r.theta]).all())
                    worst["residual"] = nan_max(worst["residual"], r.residual)
                    gam.append(r.gamma)
                    if drive == "triangle" and (level == "full" or dname == "strong"):
                        txy, tz = _solve_mp_triangle(N, base["r_p"], base["L"], base["e_p"], e_w, a, f, base["g"],
                                                     (r.T_xy, r.T_z))
                        worst["vs_mp"] = nan_max(worst["vs_mp"], rel_err(r.T_z, tz), rel_err(r.T_xy, txy))
                uw = theory.plate_speed(drive, *drives["weak"])
                us = theory.plate_speed(drive, *drives["strong"])
                if e_w == 1.0:
                    # no wall loss: T / u^2 depends on the geometry only, theta = eq. (11) exactly
                    worst["scaling_ew1"] = nan_max(worst["scaling_ew1"],
                                                 rel_err(res["strong"].T_z / us ** 2, res["weak"].T_z / uw ** 2))
                    n_ew1_not_eq11 += (res["weak"].theta != th11) + (res["strong"].theta != th11)
                else:
                    # Q_w / Q_pp ~ T / (g L): at T ~ u^2 ~ 1e-23 the walls are negligible -> eq. (11)
                    worst["weak_ew0_vs_eq11"] = nan_max(worst["weak_ew0_vs_eq11"], rel_err(res["weak"].theta, th11))
                    th_strong_ew0.append(res["strong"].theta)
    rec = Record(case="theory_solver", group="theory")
    rec.metrics = {**{f"worst_{k}": v for k, v in worst.items()}, "n_failed": n_failed, "n_ew1_not_eq11": n_ew1_not_eq11,
                   "n_strong_ew0_not_below": sum(not (t < th11) for t in th_strong_ew0)}
    rec.outcome = (f"{n_failed} solves not converged or not finite; worst " + ", ".join(f"{k} {short(v)}" for k, v in worst.items())
                   + f"; gamma {min(gam):.3g} .. {max(gam):.3g}; e_w = 0 strong-driving theta "
                   + ", ".join(f"{t:.3g}" for t in th_strong_ew0) + f" (eq. 11: {th11:.4f})")
    mp_where = "all" if level == "full" else "strong-driving"
    rec.judge(solver_checks(rec.metrics), f"solve() for N in {{{', '.join(f'{n:g}' for n in Ns)}}}, e_w in {{0, 1}}, "
              f"u = 4e-12 .. 400 m/s, both drives (mpmath reference: {mp_where} triangle solves)")
    rec.guards = "n/a"
    return rec
