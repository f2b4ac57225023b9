"""Engine cases with an exact answer: one particle on a static or sine plate, tall flights against
the parabola (and an mpmath root), and a long elastic run without energy drift."""
from __future__ import annotations

import math
import time

import numpy as np

from .. import checks as checking
from .common import nan_max, rel_err, short
from .probes import (
    OVERLAP_TOL,
    PLATE_TOL,
    Worst,
    engine_counts,
    engine_modules,
    engine_plate_health,
    plate_contact_checks,
    set_guards,
    state_check,
)
from .record import Record


def case_single_static_elastic(level):
    """N = 1, static elastic plate, elastic walls: energy conserved; bounce and wall counts analytic."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    ph = Physics(N=1, e_p=1.0, e_w=1.0, drive="static", a=0.0)
    r, L, g = ph.r_p, ph.L, ph.g
    x0, y0, z0 = 0.3 * L, 0.6 * L, 0.05
    vx, vy, vz = 0.31, -0.17, 0.0
    st = R.make_state(ph, RunControl(dt_sample=0.5, seed=1), Diagnostics(profiles=False, budget=True),
                      pos=np.array([[x0, y0, z0]]), vel=np.array([[vx, vy, vz]]))
    n_chunks = 20000 if level == "full" else 2000      # 0.5 s each
    e0 = 0.5 * (vx * vx + vy * vy + vz * vz) + g * z0
    dev = 0.0
    cpu = 0.0
    wc = Worst()
    for k in range(n_chunks // 100):
        S, _, _, c = R.advance_samples(st, 100)
        cpu += c
        dev = nan_max(dev, np.abs(S[:, E.S_ETOT] / e0 - 1).max())
        wc.add(state_check(st, ph))
        R.rebase(st, ph)
    t = st.now + st.t_offset
    h = z0 - r
    t_fall = math.sqrt(2 * h / g)
    n_plate_exp = int(math.floor((t - t_fall) / (2 * t_fall))) + 1

    def n_wall(x, v):
        t1 = ((L - r - x) / v) if v > 0 else ((x - r) / -v)
        return int(math.floor((t - t1) / ((L - 2 * r) / abs(v)))) + 1
    n_wall_exp = n_wall(x0, vx) + n_wall(y0, vy)
    cnt = engine_counts(st)
    rec = Record(case="single_static_elastic", group="engine")
    d_plate = cnt["n_plate"] - n_plate_exp
    # the counts are exact unless an event falls within round-off of the final time: +-1
    d_wall = cnt["n_wall"] - n_wall_exp
    rec.outcome = (f"{t:.0f} s simulated: {cnt['n_plate']} plate bounces (analytic {n_plate_exp}), "
                   f"{cnt['n_wall']} wall hits (analytic {n_wall_exp})")
    rec.judge([checking.check("max |E/E0 - 1|", dev, 1e-12, op="<="),
               checking.check("plate bounces - analytic", d_plate, 1, unit="count"),
               checking.check("wall hits - analytic", d_wall, 1, unit="count"),
               checking.check("states with an overlap or outside the box", int(not wc.ok()), 0, op="<=", unit="count",
                              kind="bookkeeping"),
               checking.check("guard actions (TC + stick)", cnt["n_guard_tc"] + cnt["n_guard_stick"], 0, op="<=",
                              unit="count")], "N = 1, static elastic plate and walls")
    rec.conservation = f"max |E/E0 - 1| = {short(dev)}"
    rec.overlap = wc.text()
    set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"]
    rec.cpu_s = cpu
    rec.metrics = {"energy_dev": dev, "n_plate": cnt["n_plate"], "n_plate_analytic": n_plate_exp,
                   "n_wall": cnt["n_wall"], "n_wall_analytic": n_wall_exp, "sim_time_s": t}
    return rec


QIN_REL_ERR = 0.01    # single_sine_qin (full): standard error of <gain> / (2 a^2 w^2), as strong_shaking's


def qin_trials(c_over_aw, rel_err=QIN_REL_ERR):
    """Trials for a standard error ``rel_err`` of the mean gain over 2 a^2 w^2, so that a 5 % error
    reads 5 sigma. One hit gains 2 V_b^2 + 2 V_b c; its noise is 2 V_b c, of variance 4 <V_b^2> c^2
    = 2 a^2 w^2 c^2, i.e. a relative standard deviation c / (sqrt 2 a w) per trial (2.47 at 3.5 a w,
    2.5 measured)."""
    return math.ceil((c_over_aw / math.sqrt(2.0) / rel_err) ** 2)


def case_single_sine_qin(level):
    """N = 1 on a sine plate, f = 5 kHz, a = 1 um (Gamma = 100): mean energy gain of the first plate
    collision of a particle arriving at speed c = 3.5 a w at a uniformly random plate phase.
    Small-amplitude result: <gain> = 4 <V_b^2> = 2 a^2 w^2, exactly in the limit a -> 0 with a w
    fixed (the collision flux is proportional to c + V_b; <V_b> = <V_b^3> = 0). For c > 3 a w the
    particle leaves faster than the plate can move, so the first collision is also the only one
    until it falls back."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    ph = Physics(N=1, e_p=1.0, e_w=1.0, f=5000.0, a=1e-6)
    aw = ph.a * ph.omega
    c_in = 3.5 * aw
    z0 = ph.r_p + 10 * ph.a
    per = 1.0 / ph.f
    t_hit_max = (z0 - ph.r_p + ph.a) / c_in * 1.01
    n = qin_trials(c_in / aw) if level == "full" else 20_000
    rng = np.random.default_rng(2024)
    ctrl = RunControl(dt_sample=t_hit_max + 0.2 * per, seed=1)
    diag = Diagnostics(profiles=False, budget=True)
    gains = np.empty(n)
    nhits = np.empty(n, dtype=np.int64)
    c0 = time.process_time()
    x = 0.5 * ph.L
    for k in range(n):
        st = R.make_state(ph, ctrl, diag, pos=np.array([[x, x, z0]]), vel=np.array([[0.0, 0.0, -c_in]]))
        shift = -rng.uniform(0.0, per)
        E.rebase(shift, st.tp, st.tlast, st.ev_t, st.coll_t, st.cross_t, st.plate_t, st.tree_t, st.P)
        st.plate_n[:] = -1                       # not a whole period: the cached plate time is stale
        E.predict_all(-shift, *st.predict_args())
        S, _, _, _ = R.advance_samples(st, 1)
        gains[k] = S[0, E.S_EIN]
        nhits[k] = st.C[E.C_PLATE]
    cpu = time.process_time() - c0
    ref = 2 * aw * aw
    m, s = float(gains.mean()), float(gains.std(ddof=1) / math.sqrt(n))
    dev = (m - ref) / s
    rec = Record(case="single_sine_qin", group="engine")
    rec.outcome = (f"{n} trials (random plate phase), hits per trial {nhits.min()}..{nhits.max()}; "
                   f"<gain> / (2 a^2 w^2) = {m / ref:.4f} +- {s / ref:.4f} ({dev:+.2f} sigma)")
    rec.judge([checking.check("trials with other than one plate hit", int(np.count_nonzero(nhits != 1)), 0, op="<=",
                              unit="count"),
               checking.check("non-finite gains", int(np.count_nonzero(~np.isfinite(gains))), 0, op="<=", unit="count"),
               checking.check("mean gain per hit / (2 a^2 w^2) - 1 (small-amplitude result), in standard errors", dev,
                              4.0)],
              "N = 1, sine plate f = 5 kHz, a = 1 um, arrival at 3.5 a w")
    rec.conservation = "n/a (energy input measured)"
    rec.guards = "n/a"
    rec.cpu_s = cpu
    rec.n_events = int(n * 2)
    rec.metrics = {"gain_ratio": m / ref, "gain_ratio_err": s / ref, "dev_sigma": dev, "trials": n}
    return rec


def _mp_sine_contact(z0, v0, t_start, r, a, w, g, dps=50):
    """First t > t_start with z0 + v0 s - g s^2/2 = r + a sin(w t) (s = t - t_start), in mpmath:
    from the time the parabola descends through r + a, scan in steps much shorter than the crossing
    of the plate's stroke, then bisect."""
    import mpmath as mp
    with mp.workdps(dps):
        z0, v0, t0, r, a, w, g = (mp.mpf(x) for x in (z0, v0, t_start, r, a, w, g))

        def h(t):
            s = t - t0
            return z0 + v0 * s - g * s * s / 2 - r - a * mp.sin(w * t)
        # descending crossing of r + a
        disc = v0 * v0 + 2 * g * (z0 - r - a)
        t1 = t0 + (v0 + mp.sqrt(disc)) / g
        vz1 = v0 - g * (t1 - t0)
        step = min(2 * mp.pi / w / 2000, a / abs(vz1) / 50)
        t = t1
        while h(t) > 0:
            t += step
        lo, hi = t - step, t
        for _ in range(200):
            mid = (lo + hi) / 2
            if h(mid) > 0:
                lo = mid
            else:
                hi = mid
        return hi


def case_tall_flight(level, drive):
    """A particle launched at 100 m/s: apex and flight time against the parabola (1e-12 relative);
    for the sine plate the contact time against an mpmath root."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    if drive == "static":
        ph = Physics(N=1, e_p=1.0, e_w=1.0, drive="static", a=0.0)
    else:
        ph = Physics(N=1, e_p=1.0, e_w=1.0, drive="sine", f=72.648, a=1e-3)
    v = 100.0
    g, r = ph.g, ph.r_p
    z0 = r + ph.a + 1e-6 if drive != "static" else r
    t_apex = v / g
    st = R.make_state(ph, RunControl(dt_sample=t_apex, seed=1), Diagnostics(profiles=False, budget=True),
                      pos=np.array([[ph.L / 2, ph.L / 2, z0]]), vel=np.array([[0.0, 0.0, v]]))
    if drive == "static":
        t_land = 2 * v / g
    else:
        t_land = float(_mp_sine_contact(z0, v, 0.0, r, ph.a, ph.omega, g))
    t_pred = float(st.plate_t[0])
    S, _, _, _ = R.advance_samples(st, 1)               # the sample at t = v/g
    vz_sample = math.sqrt(float(S[0, E.S_TZ]))
    E.synchronise(t_apex, st.pos, st.vel, st.tp, st.N, st.P)
    z_apex = float(st.pos[0, 2])
    vz_apex = max(abs(float(st.vel[0, 2])), vz_sample)
    apex_exp = z0 + v * v / (2 * g)
    e_apex = abs(z_apex / apex_exp - 1)
    e_land = abs(t_pred / t_land - 1)
    bounces = 10 if level == "full" else 3
    # later bounces (static: exactly periodic, every 2 v / g)
    worst_bounce = 0.0
    if drive == "static":
        for k in range(1, bounces + 1):
            R.advance_samples(st, 2)
            tk = float(st.plate_t[0]) + st.t_offset
            worst_bounce = nan_max(worst_bounce, rel_err(tk, (2 * k + 2) * v / g))
            R.rebase(st, ph)
    cnt = engine_counts(st)
    rec = Record(case=f"tall_flight_{drive}", group="engine")
    snap, n_cap = engine_plate_health(st)
    checks = [checking.check("apex height / (z0 + v^2/2g) - 1", e_apex, 1e-12, op="<="),
              checking.check("first plate contact time / " + ("2v/g" if drive == "static" else "mpmath root") + " - 1",
                             e_land, 1e-12, op="<="),
              checking.check("|v_z| at t = v/g [m/s]", abs(vz_apex), 1e-12 * v, op="<="),
              checking.check("plate_fix", cnt["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping")]
    if drive == "static":
        checks.append(checking.check(f"{bounces} later bounces: worst time / (2k+2) v/g - 1", worst_bounce, 1e-12,
                                     op="<="))
    # largest term of the contact height: the flight's v t (= 2 x the apex height at landing)
    checks += plate_contact_checks("plate contacts", snap, n_cap, 2.0 * apex_exp + ph.a * ph.omega * 2 * t_apex)
    rec.outcome = (f"apex {z_apex:.12g} m (rel err {short(e_apex)}), |v_z| at apex {short(abs(vz_apex))} m/s; contact at "
                   f"{t_pred:.15g} s vs {t_land:.15g} s (rel err {short(e_land)})"
                   + (f"; {bounces} more bounces, worst rel timing err {short(worst_bounce)}" if drive == "static" else ""))
    rec.judge(checks, "launch at 100 m/s")
    rec.conservation = "n/a"
    set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"]
    rec.metrics = {"apex_rel_err": e_apex, "land_rel_err": e_land, "vz_apex": vz_apex, "worst_bounce_rel_err": worst_bounce}
    return rec


def tall_flight_walls_run(vx, vz=150.0, f=2000.0, a=1e-3):
    """N = 1 on a sine plate, launched at vz with horizontal speed vx (many side-wall hits per
    flight). Returns the engine counters after the first plate contact."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    ph = Physics(N=1, e_p=1.0, e_w=1.0, drive="sine", f=f, a=a)
    st = R.make_state(ph, RunControl(dt_sample=1.0, seed=1), Diagnostics(profiles=False),
                      pos=np.array([[ph.L / 2, ph.L / 2, ph.r_p + a + 1e-6]]), vel=np.array([[vx, 0.7 * vx, vz]]))
    while st.C[E.C_PLATE] < 3:
        R.advance_samples(st, 1)
        R.rebase(st, ph)
    return engine_counts(st)


def case_tall_flight_walls(level):
    """Tall flights with many side-wall hits on the way (N = 1, 150 m/s up, 100 m/s sideways,
    ~2e5 wall hits per flight): every plate contact must find the particle on the plate
    (C_PLATE_FIX = 0). The same flights without horizontal motion are the control."""
    ctl = tall_flight_walls_run(0.0)
    cnt = tall_flight_walls_run(100.0)
    rec = Record(case="tall_flight_walls", group="engine")
    rec.outcome = (f"{cnt['n_wall']} wall hits in {cnt['n_plate']} flights: plate_fix = {cnt['n_plate_fix']} (control "
                   f"without walls: {ctl['n_plate_fix']}); the wall events advance z step by step, the cached plate "
                   "time comes from the launch parabola, and the round-off of many short advances separates them")
    rec.judge([checking.check("plate_fix at 3 plate contacts, 100 m/s sideways", cnt["n_plate_fix"], 0, op="<=",
                              unit="count"),
               checking.check("plate_fix at 3 plate contacts, control without horizontal motion", ctl["n_plate_fix"], 0,
                              op="<=", unit="count")],
              "N = 1, sine plate 2 kHz, launched at 150 m/s")
    set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"] + ctl["n_events"]
    rec.metrics = {"plate_fix": cnt["n_plate_fix"], "plate_fix_control": ctl["n_plate_fix"], "n_wall": cnt["n_wall"]}
    return rec


LONG_ELASTIC_EVENTS = {"quick": 2e6, "full": 2e6}   # why: energy_drift_checks
ENVELOPE_ULPS = 100.0        # |E/E0 - 1| <= 100 eps sqrt(n): a round-off random walk with room to spare
DRIFT_ULPS = 0.01            # drift per event: half an ulp of one of 50 particles' energy


def drift_events_needed(step_eps, tol=DRIFT_ULPS, n_sigma=4.0):
    """Events for the drift check's standard error step / sqrt(n) to be tol / n_sigma."""
    return math.ceil((n_sigma * step_eps / tol) ** 2)


def energy_drift_checks(n_events, dev, dev_max):
    """Energy checks of an elastic run from ``dev`` = E/E0 - 1 sampled at the event counts
    ``n_events`` (increasing, from the first sample) and the largest |E/E0 - 1| seen.

    Round-off makes E/E0 - 1 a random walk in events, of step sigma ~ eps; a systematic error d per
    event adds d n. Drift per event: the final value over n (the maximum-likelihood drift of a
    random walk), with its standard error sigma / sqrt(n), sigma from the increments; it must be
    within DRIFT_ULPS eps. Envelope: max |E/E0 - 1| <= ENVELOPE_ULPS eps sqrt(n). The drift check
    bounds d itself, so the run needs only drift_events_needed(sigma) events (measured sigma
    0.046 eps: ~340 for a 4 sigma band) and enough blocks for sigma: LONG_ELASTIC_EVENTS (2e6,
    ~240 blocks) resolves d to ~1/300 of the tolerance; the 1e7 and 1e8 runs of before add nothing."""
    n = np.asarray(n_events, dtype=float)
    x = np.asarray(dev, dtype=float)
    eps = float(np.finfo(float).eps)
    n_tot = float(n[-1] - n[0]) if n.size > 1 else 0.0
    if n.size > 2 and n_tot > 0:
        sig = float(np.sqrt(np.mean(np.diff(x) ** 2 / np.diff(n))))
        drift, drift_err = float(x[-1] - x[0]) / n_tot, sig / math.sqrt(n_tot)
    else:
        sig, drift, drift_err = math.nan, math.nan, math.nan
    return [checking.check("energy drift per event / eps", drift / eps, DRIFT_ULPS, err=drift_err / eps),
            checking.check("max |E/E0 - 1| / (eps sqrt(n_events))", dev_max / (eps * math.sqrt(max(n_tot, 1.0))),
                           ENVELOPE_ULPS, op="<="),
            checking.check("round-off step of E/E0 per event / eps", sig / eps, 0, op="info")]


def case_long_elastic(level):
    """Elastic static box, many events: no energy drift, no overlap (run length: energy_drift_checks)."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    ph = Physics(N=50, r_p=1e-3, L=1.5e-2, e_p=1.0, e_w=1.0, drive="static", a=0.0)
    target = LONG_ELASTIC_EVENTS[level]
    st = R.make_state(ph, RunControl(dt_sample=1e-2, seed=11), Diagnostics(profiles=False, budget=False), T0=0.05)
    e0 = None
    dev = 0.0
    wc = Worst()
    cpu = 0.0
    devs, evs = [], []
    while st.C[E.C_EVENTS] < target:
        S, _, _, c = R.advance_samples(st, 100)
        cpu += c
        if e0 is None:
            e0 = float(S[0, E.S_ETOT])
        dev = nan_max(dev, float(np.abs(S[:, E.S_ETOT] / e0 - 1).max()))
        devs.append(float(S[-1, E.S_ETOT] / e0 - 1))
        evs.append(int(st.C[E.C_EVENTS]))
        wc.add(state_check(st, ph))
        R.rebase(st, ph)
    cnt = engine_counts(st)
    n_ev = cnt["n_events"]
    checks = energy_drift_checks(evs, devs, dev)
    checks += [checking.check("min pair gap / 2 r_p", wc.min_pair, -OVERLAP_TOL, op=">=", kind="bookkeeping"),
               checking.check("min wall gap / r_p", wc.min_wall, -OVERLAP_TOL, op=">=", kind="bookkeeping"),
               checking.check("min centre height above r_p + plate [m]", wc.min_plate, -PLATE_TOL, op=">=", unit="m",
                              kind="bookkeeping"),
               checking.check("non-finite states", int(not wc.finite), 0, op="<=", unit="count", kind="bookkeeping"),
               checking.check("guard actions (TC + stick)", cnt["n_guard_tc"] + cnt["n_guard_stick"], 0, op="<=",
                              unit="count"),
               checking.check("plate_fix", cnt["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping")]
    rec = Record(case="long_elastic", group="engine")
    rec.outcome = f"{n_ev:.3g} events ({cnt['n_pp']:.3g} pair) in {cpu:.1f} CPU s, {st.now + st.t_offset:.0f} s simulated"
    rec.judge(checks, f"N = 50 elastic spheres in a static box, >= {target:.0e} events")
    rec.conservation = (f"max |E/E0 - 1| = {short(dev)}; final {short(devs[-1])}; drift per event "
                        f"{short(checks[0]['value'])} +- {short(checks[0]['err'])} eps")
    rec.overlap = wc.text()
    set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = n_ev
    rec.cpu_s = cpu
    rec.metrics = {"energy_dev": dev, "energy_final": devs[-1], "drift_per_event_eps": checks[0]["value"],
                   "drift_err_eps": checks[0]["err"], "step_eps": checks[2]["value"], **wc.metrics()}
    return rec
