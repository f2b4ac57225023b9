"""Driven-gas engine cases checked against exact balances or the plate model: no dissipation
(runaway), strong shaking (plate gain), grazing high-frequency contacts, and e_w = 0 walls."""
from __future__ import annotations

import math

import numpy as np

from .. import checks as checking
from .common import short
from .probes import (
    OVERLAP_TOL,
    PLATE_TOL,
    Worst,
    engine_counts,
    engine_modules,
    engine_plate_health,
    finite_outputs,
    plate_contact_checks,
    set_guards,
    state_check,
    timed_simulate,
)
from .record import Record


def no_dissipation_checks(m):
    """The expectation of no_dissipation from its measured numbers (the case's metrics)."""
    from ..run import RUNAWAY_FACTOR
    return [checking.check(f"stopped as no_steady_state before t_sample (kinetic energy up > {RUNAWAY_FACTOR:g}x, "
                           "quarters rising)",
                           int(m["stop_reason"] == "no_steady_state" and m["sim_time_s"] < m["t_sample"]),
                           1, op=">=", unit="count"),
            checking.check("flagged steady_state", int(bool(m["steady_state"])), 0, op="<=", unit="count"),
            # a steady 20-sphere gas fluctuates by ~sqrt(2/3N) = 0.2 of its energy: 0.5 is well above that
            checking.check("energy gained over the sample / mean energy", m["energy_gain_rel"], 0.5, op=">="),
            checking.check("|Q_pp| + |Q_w| [W] (nothing dissipates)", m["Q_dissipated"], 0.0, op="<=", unit="W",
                           kind="bookkeeping"),
            checking.check("budget residual (all input goes into dE/dt)", m["budget_residual_rel"], 1e-10,
                           kind="bookkeeping"),
            checking.check("plate_fix", m["plate_fix"], 0, op="<=", unit="count", kind="bookkeeping")]


def case_no_dissipation(level):
    from ..params import Diagnostics, Physics, RunControl
    ph = Physics(N=20, e_p=1.0, e_w=1.0, f=72.648)
    cpu = 60.0 if level == "full" else 20.0
    ctrl = RunControl(t_warmup=1.0, t_sample=2000.0, dt_sample=1e-2, seed=1, max_cpu_s=cpu, progress_s=0)
    ds, c = timed_simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    rec = Record(case="no_dissipation", group="engine")
    tr = ds["trace_theta"].values
    # mean energy per unit mass: kinetic N (T_xy + T_z/2) plus potential N T_z (barometric <g z> = T_z)
    e_mean = ph.N * (float(ds.T_xy_mean) + 1.5 * float(ds.T_z_mean))
    rec.metrics = {"sim_time_s": A["sim_time_s"], "t_sample": ctrl.t_sample, "stop_reason": A["stop_reason"],
                   "steady_state": int(bool(A["steady_state"])), "T_z_mean": float(ds.T_z_mean), "dEdt": float(ds.dEdt),
                   "Q_in": float(ds.Q_in), "budget_residual_rel": A["budget_residual_rel"],
                   "energy_gain_rel": float(ds.dEdt) * A["sim_time_s"] / e_mean,
                   "Q_dissipated": abs(float(ds.Q_pp)) + abs(float(ds.Q_w)), "plate_fix": A["n_plate_fix"],
                   "theta_trace_last": float(tr[-1]) if tr.size else math.nan}
    rec.outcome = (f"stop {A['stop_reason']} after {A['sim_time_s']:.0f} s simulated, steady_state "
                   f"{bool(A['steady_state'])}; energy gained {rec.metrics['energy_gain_rel']:.3g} x its mean; T_z mean "
                   f"{float(ds.T_z_mean):.3g} m2/s2; Q_in {float(ds.Q_in):.3g} W, Q_pp = Q_w = {float(ds.Q_pp):.3g}")
    rec.judge(no_dissipation_checks(rec.metrics), "e_p = e_w = 1 on a driven plate: the energy grows")
    rec.conservation = f"budget residual {short(A['budget_residual_rel'])} (all input goes into dE/dt)"
    set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.n_events = A["n_events"]
    rec.cpu_s = c
    return rec


GAIN_REL_ERR = 0.01      # strong_shaking: standard error of the plate gain ratio at the full level


def gain_checks(ratio, rel_err, full=True):
    """The plate's energy input against 2 a^2 w^2 psi within 4 sigma, and (full level) a sigma small
    enough that a 5 % error in the input reads >= 5 sigma (quick runs: reported only)."""
    dev = (ratio - 1.0) / rel_err if rel_err > 0 else math.inf
    return [checking.check("gain per plate hit / (2 a^2 w^2 psi(gamma)) - 1, in sigma", dev, 4.0),
            checking.check("standard error of that gain ratio", rel_err, GAIN_REL_ERR, op="<=" if full else "info")]


def _flight_height(T_z, ph):
    """A generous height scale of a hot gas on the plate: 20 T_z/g (the density is e^-20 there)."""
    return ph.r_p + ph.a + 20.0 * T_z / ph.g


def _plate_run_checks(A, ph, z_top):
    """plate_snap_max and n_plate_search_cap of a simulate() run (granular.run.run_checks' attrs),
    against round-off of the largest term of the contact height: the flight height, or the plate's
    a w t (simulate rebases the clocks every simulated second; a particle's clock lags by a flight)."""
    t_clock = 1.0 + 2.0 * math.sqrt(2.0 * z_top / ph.g)
    scale = max(z_top, ph.a * ph.omega * t_clock) if ph.drive == "sine" else z_top
    return plate_contact_checks("plate contacts", A.get("plate_snap_max"), A.get("n_plate_search_cap"), scale)


def case_strong_shaking(level, f):
    """Gamma >> 1 (sine, a = 1 mm): dilute, very hot gas. The mean energy gain per plate collision
    is 4 <V_b^2> psi-corrected: 2 a^2 w^2 psi_sine(gamma) with gamma from the measured T_z.

    Run length: at f = 632 Hz (Gamma 1607) the 20 spheres fly ~20 m high; each has a pair
    collision every 1.9 s and a plate hit every 3.8 s, so T_z relaxes slowly: batch means of a
    1e4 s run give an integrated autocorrelation time of ~10-16 s (converged only for blocks
    >= 200 s), and the start takes ~200 s to settle. With the earlier 300 s sample the blocking
    error of a 150 s half was 2.7 times too small (8.5 against a spread of 23 m2/s2 between half
    means), so the halves test failed for want of statistics: hence a 300 s warm-up. The sample
    length is set by the gain check (see below)."""
    from .. import theory
    from ..params import Diagnostics, Physics, RunControl
    ph = Physics(N=20, e_p=0.9, e_w=1.0, f=f, a=1e-3)
    if level != "full":
        tw, ts, dt = 10.0, 10.0, 2e-3
    else:
        # sample lengths for a gain error of <= GAIN_REL_ERR (1 %): rel. error = gamma/(sqrt(2 psi^2 n_plate)),
        # measured: 7500 s give 0.98 % at Gamma 161, 21000 s gave 1.05 % at Gamma 1600, 26000 s 0.92 %; samples every
        # 20 / 50 ms keep the sample array below ~4e5 rows (T_z correlates over seconds here)
        tw, ts, dt = (300.0, 26000.0, 5e-2) if f > 500 else (60.0, 7500.0, 2e-2)
    ctrl = RunControl(t_warmup=tw, t_sample=ts, dt_sample=dt, seed=5, max_cpu_s=600, progress_s=0)
    ds, c = timed_simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    fin, bad = finite_outputs(ds)
    u = theory.plate_speed("sine", ph.a, ph.f)
    gam = math.sqrt(2 * float(ds.T_z_mean)) / u
    n_pl = A["n_collisions_plate"]
    gain = float(ds.Q_in) * A["sim_time_s"] / n_pl
    ref = 2 * ph.a ** 2 * ph.omega ** 2 * float(theory.psi_sine(gam))
    # per-collision gain 2 V_b^2 + 2 V_b c (c = impact speed): the noise is that of 2 V_b c,
    # var = 4 <V_b^2> <c^2> = 4 (a^2 w^2 / 2)(2 T_z) = 4 a^2 w^2 T_z (flux-weighted <c^2> = 2 T_z)
    rel_err = math.sqrt(4 * ph.a ** 2 * ph.omega ** 2 * float(ds.T_z_mean)) / ref / math.sqrt(n_pl)
    dev = (gain / ref - 1) / rel_err
    sol = theory.solve(ph.N, ph.r_p, ph.L, ph.e_p, ph.e_w, "sine", ph.a, ph.f)
    rec = Record(case=f"strong_shaking_G{ph.Gamma:.0f}", group="engine")
    it_per = A["plate_iterations"] / max(n_pl, 1)
    rec.outcome = (f"T_z = {float(ds.T_z_mean):.3g} m2/s2 (gamma {gam:.2f}), theta {float(ds.theta):.4f}+-"
                   f"{float(ds.theta_err):.4f} (model {sol.theta:.4f}); gain per plate hit / (2a^2w^2 psi) = "
                   f"{gain / ref:.4f} ({dev:+.2f} sigma); {it_per:.2f} safe steps per plate hit; stop "
                   f"{A['stop_reason']}, steady {bool(A['steady_state'])}" + ("" if fin else f"; NON-FINITE {bad}"))
    checks = [checking.check("outputs non-finite", len(bad), 0, op="<=", unit="count", kind="bookkeeping"),
              checking.check("steady (theta and T_z halves within 4 sigma)", int(bool(A["steady_state"])), 1, op=">=",
                             unit="count"),
              checking.check("budget residual", A["budget_residual_rel"], 1e-10, kind="bookkeeping"),
              checking.check("plate_fix", A["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
              checking.check("safe steps per sine-plate prediction", it_per, 30, op="<="),
              *gain_checks(gain / ref, rel_err, level == "full")]
    checks += _plate_run_checks(A, ph, z_top=_flight_height(float(ds.T_z_mean), ph))
    rec.judge(checks, f"Gamma = {ph.Gamma:.0f}")
    rec.conservation = f"budget residual {short(A['budget_residual_rel'])}"
    rec.overlap = "n/a (dilute; simulate() does not expose the state)"
    set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.n_events = A["n_events"]
    rec.cpu_s = c
    rec.metrics = {"Gamma": ph.Gamma, "gamma": gam, "T_z_mean": float(ds.T_z_mean), "theta": float(ds.theta),
                   "theta_err": float(ds.theta_err), "theta_model": sol.theta, "gain_ratio": gain / ref,
                   "gain_dev_sigma": dev, "gain_rel_err": rel_err, "plate_iter_per_hit": it_per, "budget_residual_rel": A["budget_residual_rel"]}
    return rec


def case_grazing_hf(level):
    """High frequency, tiny amplitude (f = 2 kHz, a = 20 um, Gamma = 320): many near-tangential
    plate contacts. Sampled 20 times per period: no centre is ever found below the plate."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    ph = Physics(N=100, e_p=0.5, e_w=0.5, f=2000.0, a=2e-5)     # dissipative bed: slow plate contacts
    per = 1.0 / ph.f
    n_samples = 200_000 if level == "full" else 10_000
    st = R.make_state(ph, RunControl(dt_sample=per / 20, seed=9), Diagnostics(profiles=False, budget=True))
    R.advance_samples(st, 20 * 200)                # warm-up: 200 periods
    st.C[:] = 0
    wc = Worst()
    cpu = 0.0
    block = 200
    for k in range(n_samples // block):
        S, _, _, c = R.advance_samples(st, block)
        cpu += c
        wc.add(state_check(st, ph))
        R.rebase(st, ph)
    # finer: every single sample for a stretch
    for k in range(min(2000, n_samples // 5)):
        _, _, _, c = R.advance_samples(st, 1)
        cpu += c
        wc.add(state_check(st, ph))
    cnt = engine_counts(st)
    it_per = cnt["plate_iter"] / max(cnt["n_plate"], 1)
    rec = Record(case="grazing_hf", group="engine")
    rec.outcome = (f"{cnt['n_plate']} plate hits, {cnt['n_pp']} pair collisions; {it_per:.2f} safe steps per plate "
                   f"hit; min plate gap {wc.min_plate:.3g} m")
    snap, n_cap = engine_plate_health(st)
    # positions: the bed is a few mm high; the clock is rebased every 200 samples (10 periods)
    scale = max(float(np.max(st.pos[:, 2])), ph.a * ph.omega * (block + 2000) / 20 * per)
    rec.judge([checking.check("min centre height above r_p + plate [m]", wc.min_plate, -PLATE_TOL, op=">=",
                              kind="bookkeeping"),
               checking.check("min pair gap / 2 r_p", wc.min_pair, -OVERLAP_TOL, op=">=", kind="bookkeeping"),
               checking.check("non-finite states", int(not wc.finite), 0, op="<=", unit="count", kind="bookkeeping"),
               checking.check("plate_fix", cnt["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
               checking.check("safe steps per plate hit", it_per, 100, op="<="),
               checking.check("plate hits", cnt["n_plate"], 101, op=">=", unit="count"),
               *plate_contact_checks("plate contacts", snap, n_cap, scale)],
              f"f = 2 kHz, a = 20 um (Gamma = {ph.Gamma:.0f}), N = 100, e_p = e_w = 0.5, sampled 20 times per period")
    rec.overlap = wc.text()
    set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"]
    rec.cpu_s = cpu
    rec.metrics = {"Gamma": ph.Gamma, "n_plate": cnt["n_plate"], "plate_iter_per_hit": it_per, **wc.metrics()}
    return rec


def case_walls_ew0(level):
    """e_w = 0: the wall kills the normal velocity. Q_w must equal the dilute-gas eq. (12) at the
    measured T_xy only approximately (model), but the bookkeeping must close exactly."""
    from .. import theory
    from ..params import Diagnostics, Physics, RunControl
    ph = Physics(N=20, e_p=0.9, e_w=0.0)
    tw, ts = (10.0, 300.0) if level == "full" else (2.0, 10.0)
    ctrl = RunControl(t_warmup=tw, t_sample=ts, dt_sample=2e-3, seed=8, max_cpu_s=300, progress_s=0)
    ds, c = timed_simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    fin, bad = finite_outputs(ds)
    qw_model = float(theory.Q_w(float(ds.T_xy_mean), ph.N, ph.L, 0.0))
    qw = float(ds.Q_w)
    # horizontal energy balance (exact in a steady state): pair collisions move Q_z - Q_pp into the
    # horizontal directions, the walls remove Q_w (plate and gravity act on v_z only)
    xy = float(ds.Q_z) - float(ds.Q_pp) - qw
    xy_err = math.sqrt(float(ds.Q_z_err) ** 2 + float(ds.Q_pp_err) ** 2 + float(ds.Q_w_err) ** 2)
    xy_dev = xy / xy_err if xy_err > 0 else math.inf
    sol = theory.solve(ph.N, ph.r_p, ph.L, ph.e_p, ph.e_w, "sine", ph.a, ph.f)
    rec = Record(case="walls_ew0", group="engine")
    rec.outcome = (f"theta {float(ds.theta):.4f}+-{float(ds.theta_err):.4f} (model {sol.theta:.4f}); Q_z - Q_pp - Q_w = "
                   f"{xy:+.3g} W ({xy_dev:+.2f} sigma); Q_w {qw:.3g} W = {qw / qw_model:.2f} x eq. (12) at the measured "
                   f"T_xy (a strongly non-Maxwellian v_xy); steady {bool(A['steady_state'])}, stop {A['stop_reason']}"
                   + ("" if fin else f"; NON-FINITE {bad}"))
    # Q_z - Q_pp = Q_w is an accounting identity of a steady state: bookkeeping, not a physics pass;
    # the physics (theta and Q_w against the dilute model) is reported
    rec.judge([checking.check("outputs non-finite", len(bad), 0, op="<=", unit="count", kind="bookkeeping"),
               checking.check("steady, stop_reason t_sample (no particle trapped at a wall)",
                              int(bool(A["steady_state"]) and A["stop_reason"] == "t_sample"), 1, op=">=",
                              unit="count"),
               checking.check("budget residual", A["budget_residual_rel"], 1e-10, kind="bookkeeping"),
               checking.check("Q_w > 0 [W]", qw, 0.0, op=">=", kind="bookkeeping"),
               checking.check("horizontal balance (Q_z - Q_pp - Q_w)/sigma", xy_dev, 4.0, kind="bookkeeping"),
               checking.check("plate_fix", A["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
               checking.check("theta / dilute model", float(ds.theta) / sol.theta, 1.0, op="info"),
               checking.check("Q_w / eq. (12) at the measured T_xy", qw / qw_model, 1.0, op="info")],
              "e_w = 0 (bookkeeping only; the model's accuracy here is reported)")
    rec.conservation = (f"budget residual {short(A['budget_residual_rel'])}, Q_in vs Q_pp + Q_w "
                        f"{A['budget_imbalance_sigma']:+.2f} sigma, xy balance {xy_dev:+.2f} sigma")
    set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.n_events = A["n_events"]
    rec.cpu_s = c
    rec.metrics = {"theta": float(ds.theta), "theta_err": float(ds.theta_err), "theta_model": sol.theta,
                   "Qw_over_eq12": qw / qw_model, "xy_balance_sigma": xy_dev,
                   "budget_residual_rel": A["budget_residual_rel"]}
    return rec
