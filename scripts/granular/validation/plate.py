"""The plate scene: one elastic ball on a sine plate against the exact (mpmath) impact map.

``plate``  One elastic ball on a sine plate z_p = a sin(w t), no walls reached (vx = vy = 0).
    Period-1 orbit: flight time 1/f between impacts at the same phase, so the ball leaves and
    lands at the same height: v_out = -v_in = g/(2f), and the elastic rule v_out = 2 V_p - v_in
    gives V_p = a w cos(w t*) = 0 (for restitution e the condition is (1+e) a w cos(w t*) =
    (1-e) g/(2f) ... with e = 1, cos(w t*) = 0). Linearising the impact map about t* with
    sin(w t*) = 1 (plate at its top) gives the Jacobian [[1, 2/g], [2A, 1 + 4A/g]], A = -a w^2,
    det 1, trace 2 - 4 Gamma (Gamma = a w^2/g): elliptic (stable) for Gamma < 1, hyperbolic for
    Gamma > 1 (eigenvalue lambda = 2 Gamma - 1 + sqrt((2 Gamma - 1)^2 - 1) in magnitude). The
    engine started on the elliptic fixed point must stay on it; in unstable/chaotic cases its
    impacts are compared with the exact impact map solved to 50 digits (mpmath), and agree until
    round-off, amplified by the dynamics, grows: an exact orbit started 1e-15 (relative) away
    measures that amplification.
"""
from __future__ import annotations

import math

import numpy as np

from .. import engine
from ..params import Physics, RunControl
from .common import NO_DIAG, check, checks_dataset, engine_plate_health, plate_contact_checks


def plate_period1(f, g, Gamma):
    """The elastic period-1 orbit on a sine plate: (a, t*, v_out, trace of the impact map's
    Jacobian). Impacts at w t* = pi/2 (plate at its top, V_p = 0), v_out = g/(2f)."""
    w = 2.0 * math.pi * f
    a = Gamma * g / w ** 2
    t_star = 0.25 / f
    return a, t_star, g / (2.0 * f), 2.0 - 4.0 * Gamma


def engine_impacts(z0, v0, r_p, a, f, g, n_bounces, L=1.0, per_flight=64, max_samples=None, health=None):
    """Run the engine for one ball (vx = vy = 0, centred) and record every plate impact.

    Returns (t, v_out, n_missed): impact times and take-off velocities, read from the particle's
    clock and velocity after each impact (samples every ``1/(per_flight f)`` stop the loop; an
    interval with two impacts loses one, counted in ``n_missed``, and ends the record)."""
    from .. import run
    ph = Physics(N=1, r_p=r_p, L=L, e_p=1.0, e_w=1.0, drive="sine", f=f, a=a, g=g, boundary="box")
    dt = 1.0 / (per_flight * f)
    ctrl = RunControl(dt_sample=dt, seed=0, t_c=0.0, v_stick=0.0, progress_s=0.0)
    pos = np.array([[0.5 * L, 0.5 * L, z0]])
    vel = np.array([[0.0, 0.0, v0]])
    st = run.make_state(ph, ctrl, NO_DIAG, pos=pos, vel=vel)
    ts, vs = [], []
    missed = 0
    last = 0
    max_samples = max_samples or int(50 * per_flight * (n_bounces + 10))
    k = 0
    while len(ts) < n_bounces and k < max_samples:
        run.advance_samples(st, 1)
        k += 1
        c = int(st.C[engine.C_PLATE])
        if c == last + 1:
            ts.append(float(st.tp[0]))
            vs.append(float(st.vel[0, 2]))
        elif c > last + 1:
            missed += c - last
            break
        last = c
    if st.C[engine.C_WALL] or st.C[engine.C_GUARD_STICK] or st.C[engine.C_PLATE_FIX]:
        raise RuntimeError(f"single-ball run hit a wall or a guard: C = {st.C.tolist()}")
    if health is not None:
        health["snap_max"], health["n_cap"] = engine_plate_health(st)
        health["t_end"] = float(st.now + st.t_offset)
    return np.array(ts), np.array(vs), missed


def exact_impacts(z0, v0, r_p, a, f, g, n_bounces, dps=50, steps_per_period=4000):
    """Impacts of the exact dynamics (free flight, elastic sine plate) to ``dps`` digits.

    Each next contact is bracketed on a grid (``steps_per_period`` per plate period; F'' is
    bounded by M = g + a w^2, so a dip between grid points is shallower than M h^2/8) and refined
    by mpmath's bisection-Anderson solver. Returns (t, v_out, ambiguous): ``ambiguous[k]`` is True
    when a grid point before the bracket came within the dip bound of a contact (a possible
    grazing contact the grid could have stepped over), so later bounces are not trusted."""
    import mpmath as mp
    with mp.workdps(dps):
        w = 2 * mp.pi * mp.mpf(f)
        a_, g_, r_ = mp.mpf(a), mp.mpf(g), mp.mpf(r_p)
        t = mp.mpf(0)
        h = mp.mpf(z0) - r_                         # height of the ball's bottom
        u = mp.mpf(v0)
        ts, vs, amb = [], [], []
        hstep = 1.0 / (f * (steps_per_period + math.sqrt(2.0) - 1.0))   # incommensurate with the period
        M = g + a * (2 * math.pi * f) ** 2
        dip = M * hstep ** 2 / 8.0
        wf, af, gf = 2 * math.pi * f, a, g
        for _ in range(n_bounces):
            tf, hf, uf = float(t), float(h), float(u)

            def F(d):
                return h + u * d - g_ * d ** 2 / 2 - a_ * mp.sin(w * (t + d))

            def Fgrid(d):
                return hf + uf * d - 0.5 * gf * d * d - af * np.sin(wf * (tf + d))

            def hidden_root(d_lo, f_lo, d_hi, f_hi):
                """Could F dip below 0 between two positive grid values? Resolve on a finer grid."""
                if min(f_lo, f_hi) >= dip:
                    return False
                sub = np.linspace(d_lo, d_hi, 1001)
                fs = Fgrid(sub)
                inner = (fs[1:-1] <= fs[:-2]) & (fs[1:-1] <= fs[2:])     # interior local minima
                return bool(np.any(fs[1:-1][inner] <= M * (sub[1] - sub[0]) ** 2 / 8.0))

            # grid search in double precision for the first + -> - sign change
            d0, f0 = 0.0, hf - af * math.sin(wf * tf)
            found = None
            ambiguous = False
            chunk = 4 * steps_per_period
            while found is None:
                d = d0 + hstep * np.arange(1, chunk + 1)
                Fd = Fgrid(d)
                neg = np.nonzero(Fd <= 0.0)[0]
                j = int(neg[0]) if neg.size else d.size
                dd = np.concatenate([[d0], d[:j]])
                ff = np.concatenate([[f0], Fd[:j]])
                for i in np.nonzero(np.minimum(ff[:-1], ff[1:]) < dip)[0]:
                    if i == 0 and d0 == 0.0:
                        continue                 # the take-off contact itself (F(0) = 0)
                    ambiguous |= hidden_root(dd[i], ff[i], dd[i + 1], ff[i + 1])
                if neg.size:
                    found = (float(dd[-1]), float(d[j]))
                else:
                    d0, f0 = float(d[-1]), float(Fd[-1])
            lo, hi = found
            lo_m, hi_m = mp.mpf(lo), mp.mpf(hi)
            if lo == 0.0:
                lo_m = mp.mpf(hstep) * mp.mpf("1e-6")   # just after the last contact (F(0) = 0)
                if F(lo_m) <= 0:
                    ambiguous = True
            if F(lo_m) > 0 and F(hi_m) < 0:
                d = mp.findroot(F, (lo_m, hi_m), solver="anderson")
            else:                                # double rounding put the bracket on the root
                d = mp.findroot(F, (lo_m + hi_m) / 2)
            t = t + d
            u_in = u - g_ * d
            V = a_ * w * mp.cos(w * t)
            u = 2 * V - u_in
            h = a_ * mp.sin(w * t)
            ts.append(t)
            vs.append(u)
            amb.append(ambiguous)
        return np.array([float(x) for x in ts]), np.array([float(x) for x in vs]), np.array(amb)


def plate_fixed_point(f=10.0, g=9.81, Gamma=0.5, r_p=1e-3, n_bounces=1000, L=1.0):
    """Engine started on the period-1 orbit: its impact times/velocities minus the exact ones."""
    a, t_star, v_out, trace = plate_period1(f, g, Gamma)
    # start at the top of the orbit, half a flight before the impact at t*: z = r + a + v^2/(2g)
    t_top = t_star - 0.5 / f            # < 0; start at t = 0 instead: the ball's state then
    s = -t_top                          # time since the top of the flight, at t = 0
    z_top = r_p + a + v_out ** 2 / (2 * g)
    z0 = z_top - 0.5 * g * s * s
    v0 = -g * s
    h = {}
    t, v, missed = engine_impacts(z0, v0, r_p, a, f, g, n_bounces, L=L, health=h)
    k = np.arange(t.size)
    t_ex = t_star + k / f
    return dict(Gamma=Gamma, a=a, f=f, t=t, v=v, t_exact=t_ex, v_exact=np.full(t.size, v_out), trace=trace,
                dt=t - t_ex, dv=v / v_out - 1.0, missed=missed, snap_max=h["snap_max"], n_cap=h["n_cap"],
                z_scale=_plate_scale(z_top, a, f, h["t_end"]))


def _plate_scale(z_top, a, f, t_end):
    """Largest term of the contact height: the flight's height, or the plate's a w t (the phase
    w t is rounded relative to its size, so sin(w t) carries eps w t)."""
    return max(abs(z_top) + a, a * 2.0 * math.pi * f * t_end)


def plate_compare(z0, v0, f=10.0, g=9.81, Gamma=3.0, r_p=1e-3, n_bounces=40, L=1.0, dps=50, rel_shadow=1e-15):
    """Engine vs exact impact map from the same start, plus an exact 'shadow' orbit started
    ``rel_shadow`` (relative) higher: its divergence is what round-off of that size becomes."""
    w = 2 * math.pi * f
    a = Gamma * g / w ** 2
    h = {}
    t_e, v_e, missed = engine_impacts(z0, v0, r_p, a, f, g, n_bounces, L=L, health=h)
    t_x, v_x, amb = exact_impacts(z0, v0, r_p, a, f, g, n_bounces, dps=dps)
    t_s, v_s, amb_s = exact_impacts(z0 * (1 + rel_shadow), v0, r_p, a, f, g, n_bounces, dps=dps)
    n = min(t_e.size, t_x.size)
    return dict(Gamma=Gamma, a=a, f=f, t_engine=t_e[:n], v_engine=v_e[:n], t_exact=t_x[:n], v_exact=v_x[:n],
                ambiguous=(amb[:n] | amb_s[:n]), err_t=np.abs(t_e[:n] - t_x[:n]), err_v=np.abs(v_e[:n] - v_x[:n]),
                shadow_t=np.abs(t_s[:n] - t_x[:n]), shadow_v=np.abs(v_s[:n] - v_x[:n]), missed=missed,
                snap_max=h["snap_max"], n_cap=h["n_cap"],
                z_scale=_plate_scale(max(z0 + max(v0, 0.0) ** 2 / (2 * g),
                                         r_p + float(np.max(v_e ** 2, initial=0.0)) / (2 * g)), a, f, h["t_end"]))


def plate_compare_checks(r, label, tol_t, factor, floor_t):
    """Engine agrees with the exact map while an orbit 1e-15 away does: err_t <= factor*shadow + floor
    at every bounce before the shadow (or the engine) diverges by tol_t."""
    def first(mask):
        return int(np.argmax(mask)) if np.any(mask) else int(mask.size)

    bad = np.cumsum(r["ambiguous"]).astype(bool)
    lim = factor * r["shadow_t"] + floor_t
    horizon = first((lim > tol_t) | bad)         # bounces over which the bound is informative
    agree = first(r["err_t"] > tol_t)
    ratio = float(np.max(r["err_t"][:horizon] / lim[:horizon])) if horizon else math.nan
    return [
        check(f"plate {label}: max engine impact-time error / ({factor:g} x shadow + {floor_t:g} s)", ratio, 1.0,
              op="<=", note=f"Gamma = {r['Gamma']:g}; over the first {horizon} bounces (bound below {tol_t:g} s)"),
        check(f"plate {label}: bounces the engine agrees with the exact map to {tol_t:g} s", agree, horizon, op=">=",
              unit="count", note=f"of {r['err_t'].size}; exact orbit 1e-15 away: {first(r['shadow_t'] > tol_t)}"),
    ]


def growth_factor(err, lo=1e-14, hi=1e-8):
    """Mean factor by which ``err`` grows per bounce while lo < err < hi (exp of a log-linear fit)."""
    err = np.asarray(err, dtype=float)
    k = np.nonzero((err > lo) & (err < hi))[0]
    if k.size < 3:
        return math.nan
    return float(math.exp(np.polyfit(k, np.log(err[k]), 1)[0]))


def hyperbolic_eigenvalue(Gamma):
    """|lambda| of the elastic period-1 orbit's Jacobian (trace 2 - 4 Gamma), Gamma > 1."""
    b = 2.0 * Gamma - 1.0
    return b + math.sqrt(b * b - 1.0)


def scene_plate(cfg):
    import xarray as xr
    f, g, r_p, L = float(cfg["f"]), float(cfg["g"]), float(cfg["r_p"]), float(cfg["L"])
    fp = plate_fixed_point(f=f, g=g, Gamma=float(cfg["Gamma_stable"]), r_p=r_p,
                           n_bounces=int(cfg["n_bounces_stable"]), L=L)
    checks = [
        check("plate period-1 (elliptic): max |t_k - t*_k| [s]", float(np.max(np.abs(fp["dt"]))),
              float(cfg["tol_fixed"]), op="<=", unit="s",
              note=f"Gamma = {fp['Gamma']:g}, trace {fp['trace']:g}, {fp['t'].size} bounces"),
        check("plate period-1 (elliptic): max |v_k/v* - 1|", float(np.max(np.abs(fp["dv"]))), float(cfg["tol_fixed"]),
              op="<=", note="v* = g/(2f)"),
        check("plate period-1 (elliptic): bounces recorded", fp["t"].size, int(cfg["n_bounces_stable"]), op=">=",
              unit="count"),
    ]
    checks += plate_contact_checks("plate period-1 (elliptic)", fp["snap_max"], fp["n_cap"], fp["z_scale"])
    cmp_runs = []
    # the unstable period-1 orbit (hyperbolic) and a generic chaotic start
    Gu = float(cfg["Gamma_unstable"])
    a_u, t_star, v_out, _ = plate_period1(f, g, Gu)
    s = 0.5 / f - t_star
    z_top = r_p + a_u + v_out ** 2 / (2 * g)
    starts = [("period-1 (hyperbolic)", Gu, z_top - 0.5 * g * s * s, -g * s)]
    for Gc in cfg["Gamma_chaotic"]:
        starts.append((f"chaotic Gamma={float(Gc):g}", float(Gc), r_p + float(cfg["h0_chaotic"]), 0.0))
    for label, G, z0, v0 in starts:
        r = plate_compare(z0, v0, f=f, g=g, Gamma=G, r_p=r_p, n_bounces=int(cfg["n_bounces_compare"]), L=L,
                          dps=int(cfg["dps"]))
        r["label"] = label
        cmp_runs.append(r)
        checks += plate_compare_checks(r, label, float(cfg["tol_t"]), float(cfg["shadow_factor"]),
                                       float(cfg["floor_t"]))
        checks += plate_contact_checks(f"plate {label}", r["snap_max"], r["n_cap"], r["z_scale"])
        if label.startswith("period-1"):
            lam = hyperbolic_eigenvalue(G)
            lam_md = growth_factor(r["err_t"])
            checks.append(check(f"plate {label}: error growth per bounce / |lambda| - 1", lam_md / lam - 1,
                                float(cfg["tol_growth"]), measured=lam_md, reference=lam,
                                note="lambda = 2 Gamma - 1 + sqrt((2 Gamma - 1)^2 - 1) of the linearised map; "
                                     "fit where 1e-14 s < error < 1e-8 s"))
    nb = max(r["err_t"].size for r in cmp_runs)
    ds = xr.Dataset(coords={"bounce_stable": np.arange(fp["t"].size), "case": [r["label"] for r in cmp_runs],
                            "bounce": np.arange(nb)})
    ds["fp_dt"] = ("bounce_stable", fp["dt"])
    ds["fp_dv"] = ("bounce_stable", fp["dv"])
    ds["fp_t"] = ("bounce_stable", fp["t"])
    ds["fp_v"] = ("bounce_stable", fp["v"])

    def pad(x):
        return np.concatenate([x, np.full(nb - x.size, np.nan)])

    for k in ("t_engine", "t_exact", "v_engine", "v_exact", "err_t", "err_v", "shadow_t", "shadow_v"):
        ds[k] = (("case", "bounce"), np.stack([pad(np.asarray(r[k], dtype=float)) for r in cmp_runs]))
    ds["ambiguous"] = (("case", "bounce"), np.stack([pad(r["ambiguous"].astype(float)) for r in cmp_runs]))
    ds["Gamma"] = ("case", np.array([r["Gamma"] for r in cmp_runs]))
    units = {"fp_dt": "s", "fp_dv": "1", "fp_t": "s", "fp_v": "m s-1", "t_engine": "s", "t_exact": "s",
             "v_engine": "m s-1", "v_exact": "m s-1", "err_t": "s", "err_v": "m s-1", "shadow_t": "s",
             "shadow_v": "m s-1", "ambiguous": "1", "Gamma": "1"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    ds.attrs.update(f=f, g=g, r_p=r_p, L=L, Gamma_stable=fp["Gamma"], a_stable=fp["a"], v_star=fp["v_exact"][0])
    return xr.merge([ds, checks_dataset(checks)])
