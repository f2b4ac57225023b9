"""Dense and dissipative engine cases: inelastic collapse in a periodic cube and in a driven bed,
a bed below Gamma = 1 (guards and CPU budgets), and a near-1D column."""
from __future__ import annotations

import math
import time

import numpy as np

from .. import checks as checking
from .common import nan_max, short
from .probes import (
    OVERLAP_TOL,
    PLATE_TOL,
    T_C_DEFAULT,
    Worst,
    engine_counts,
    engine_modules,
    finite_outputs,
    set_guards,
    state_check,
    timed_simulate,
)
from .record import Record


def _hcs_physics(N, e_p, phi=0.2, r=1.18e-3):
    from ..params import Physics
    L = (N * (4.0 / 3.0) * math.pi * r ** 3 / phi) ** (1.0 / 3.0)
    return Physics(N=N, r_p=r, L=L, e_p=e_p, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")


def _hcs_run(ph, t_c, n_coll_per_particle, seed, T0=1.0, n_cycles=20):
    """Periodic cube, phi = 0.2, m = 1, T0 = 1 m^2/s^2.

    Phase 0 (elastic equilibrium): the collision rate per particle against Enskog with the
    Carnahan-Starling contact value, omega = 4 n sigma^2 chi sqrt(pi T) (exact up to chi's ~1 %).
    Phase 1 (onset of cooling, n_cycles times): from the elastic equilibrium (Maxwellian, no
    precollisional correlations) switch to e_p for 0.1 Haff times; the energy lost per collision
    over T must be 1 - e_p^2 (flux-weighted <v_n^2> = 4 T), then re-equilibrate elastically.
    Phase 2 (collapse-prone): cool at e_p with the velocities rescaled to T0 every ~0.5 collisions
    per particle (exact for hard spheres without gravity: only the time unit changes; it keeps
    t_c / (collision time) fixed, so the guard is tested at least as hard as in free cooling), to
    n_coll_per_particle collisions per particle: guard counts, loss per collision over T (per
    chunk, with its standard error), Haff time of the first 2 t0 (reported), conservation."""
    from ..params import Diagnostics, RunControl
    E, R = engine_modules()
    N, r = ph.N, ph.r_p
    phi = ph.solid_fraction
    chi = (1 - phi / 2) / (1 - phi) ** 3
    n = N / ph.L ** 3
    sig = 2 * r
    omega = 4 * n * sig ** 2 * chi * math.sqrt(math.pi * T0)
    t0 = 1.0 / ((2.0 / 3.0) * (1 - ph.e_p ** 2) * n * sig ** 2 * chi * math.sqrt(math.pi * T0))
    dt = t0 / 40.0
    ctrl = RunControl(dt_sample=dt, seed=seed, t_c=t_c)
    st = R.make_state(ph, ctrl, Diagnostics(profiles=False, budget=True), T0=T0)
    wc = Worst()
    cpu = 0.0

    def rescale(T_target=T0):
        E.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
        st.vel -= st.vel.mean(axis=0)
        st.vel *= math.sqrt(3 * N * T_target / (st.vel ** 2).sum())
        E.predict_all(st.now, *st.predict_args())

    def elastic(n_coll_pp):
        nonlocal cpu
        st.P[E.P_EP] = 1.0
        S, _, _, c = R.advance_samples(st, max(1, int(math.ceil(n_coll_pp / omega / dt))))
        cpu += c
        st.P[E.P_EP] = ph.e_p
        return S
    # -- phase 0 --
    elastic(5.0)
    S = elastic(60.0)
    T_eq = float(S[:, E.S_TX:E.S_TZ + 1].mean()) / 1.0
    rate = 2 * float(S[:, E.S_NPP].sum()) / N / (S.shape[0] * dt)
    rate_ratio = rate / (4 * n * sig ** 2 * chi * math.sqrt(math.pi * T_eq))
    # -- phase 1 --
    n_on = 4                                                    # 4 samples = 0.1 t0
    loss_c, npp_c = [], []
    for _ in range(n_cycles):
        rescale()
        S, _, _, c = R.advance_samples(st, n_on)
        cpu += c
        T_mid = np.r_[T0, S[:, E.S_TX:E.S_TZ + 1].sum(axis=1) / 3]
        T_bar = 0.5 * (T_mid[:-1] + T_mid[1:])                  # T over each interval
        loss_c.append(float((S[:, E.S_EPP] / T_bar).sum()))
        npp_c.append(float(S[:, E.S_NPP].sum()))
        elastic(10.0)
    loss_c, npp_c = np.array(loss_c), np.array(npp_c)
    onset = loss_c.sum() / npp_c.sum() / (1 - ph.e_p ** 2)
    per = loss_c / np.maximum(npp_c, 1) / (1 - ph.e_p ** 2)
    onset_err = float(per.std(ddof=1) / math.sqrt(len(per))) if len(per) > 1 else math.nan
    # -- Haff over 2 t0 from the elastic equilibrium (reported only: late times carry physics beyond
    #    Enskog, e.g. precollisional correlations and the Sonine correction) --
    rescale()
    st.C[:] = 0
    ke0 = 1.5 * N * T0
    S, _, _, c = R.advance_samples(st, 80)
    cpu += c
    ke = 0.5 * S[:, E.S_TX:E.S_TZ + 1].sum(axis=1) * N
    book1 = float(np.max(np.abs(ke + np.cumsum(S[:, E.S_EPP]) - ke0)) / ke0)
    ts = dt * np.arange(1, 81)
    slope = float(np.polyfit(ts, 1.0 / np.sqrt(ke / ke0), 1)[0])
    haff_ratio = (1.0 / slope) / t0
    wc.add(state_check(st, ph))
    # -- phase 2 --
    rescale()
    chunk = max(1, int(round(0.5 / omega / dt)))
    pp0 = int(st.C[E.C_PP])
    g0 = int(st.C[E.C_GUARD_TC])
    per_chunk = []
    while int(st.C[E.C_PP]) - pp0 < n_coll_per_particle * N / 2 and cpu < 150:
        S, _, _, c = R.advance_samples(st, chunk)
        cpu += c
        Ts = S[:, E.S_TX:E.S_TZ + 1].sum(axis=1) / 3
        Tb = 0.5 * (np.r_[T0, Ts[:-1]] + Ts)
        m = S[:, E.S_NPP].sum()
        if m > 0:
            per_chunk.append((float((S[:, E.S_EPP] / Tb).sum()), float(m)))
        rescale()
    pc = np.array(per_chunk)
    loss = pc[:, 0].sum() / pc[:, 1].sum()
    # standard error of the ratio estimator from the chunk scatter (chunks ~ independent)
    resid = pc[:, 0] - loss * pc[:, 1]
    loss_err = float(math.sqrt((resid ** 2).sum()) / pc[:, 1].sum())
    wc.add(state_check(st, ph))
    mom = float(np.abs(st.vel.sum(axis=0)).max() / math.sqrt(N * T0))
    cnt = engine_counts(st)
    return {"t0_haff": t0, "haff_ratio": haff_ratio, "book_rel": book1, "rate_ratio": rate_ratio,
            "onset_ratio": onset, "onset_err": onset_err, "guard_tc_phase2": int(st.C[E.C_GUARD_TC]) - g0,
            "n_pp_phase2": int(st.C[E.C_PP]) - pp0, "loss": loss, "loss_err": loss_err, "momentum_rel": mom,
            "cpu_s": cpu, "worst": wc, "counts": cnt}


def case_collapse_hcs(level, e_p):
    """Dense periodic cube (phi = 0.2), strong dissipation; TC guard at t_c and t_c / 10."""
    N = 500 if level == "full" else 250
    ncpp = 400 if level == "full" else 40
    ph = _hcs_physics(N, e_p)
    rec = Record(case=f"collapse_hcs_ep{e_p}", group="engine")
    # replicas: the clustering state wanders slowly, so chunks of one run are correlated and only
    # independent runs give an honest error of the loss per collision
    seeds = (11, 12, 13, 14, 15, 16) if level == "full" else (11, 12, 13)
    res, reps = {}, {}
    for tc in (T_C_DEFAULT, T_C_DEFAULT / 10, 0.0):
        runs = [_hcs_run(ph, tc, ncpp, seed=sd, n_cycles=(40 if level == "full" else 15) if k == 0 else 2)
                for k, sd in enumerate(seeds)]
        res[tc] = runs[0]
        L = np.array([x["loss"] for x in runs])
        reps[tc] = {"loss": float(L.mean()), "loss_err": float(L.std(ddof=1) / math.sqrt(L.size)),
                    "guards": int(sum(x["guard_tc_phase2"] for x in runs)),
                    "book": nan_max(*[x["book_rel"] for x in runs]), "mom": nan_max(*[x["momentum_rel"] for x in runs]),
                    "ok": all(x["worst"].ok() for x in runs), "cpu": sum(x["cpu_s"] for x in runs),
                    "events": sum(x["counts"]["n_events"] for x in runs), "n_pp": sum(x["n_pp_phase2"] for x in runs)}
    a = res[T_C_DEFAULT]
    A, B, Z = reps[T_C_DEFAULT], reps[T_C_DEFAULT / 10], reps[0.0]
    dl = (B["loss"] - A["loss"]) / math.hypot(A["loss_err"], B["loss_err"])
    dz = (Z["loss"] - A["loss"]) / math.hypot(A["loss_err"], Z["loss_err"])
    onset_dev = (a["onset_ratio"] - 1) / a["onset_err"]
    book = nan_max(A["book"], B["book"], Z["book"])
    mom = nan_max(A["mom"], B["mom"], Z["mom"])          # the guard-off replicas too
    checks = [
        checking.check("elastic collision rate / Enskog-CS - 1", a["rate_ratio"] - 1, 0.03),
        checking.check("onset loss per collision / (1 - e_p^2) T - 1, in sigma", onset_dev, 4.0),
        checking.check("KE + lost - KE0 over KE0, every replica", book, 1e-12, op="<=", kind="bookkeeping"),
        checking.check("momentum / sqrt(N T0), every replica", mom, 1e-10, op="<=", kind="bookkeeping"),
        checking.check("replicas with an overlap or a non-finite state", int(not (A["ok"] and B["ok"] and Z["ok"])), 0,
                       op="<=", unit="count", kind="bookkeeping"),
        checking.check("loss per collision, t_c/10 vs t_c, in sigma", dl, 4.0),
        checking.check("loss per collision, guard off (t_c = 0) vs t_c, in sigma", dz, 0, op="info"),
        checking.check("TC guard actions (t_c = 1e-7, all replicas)", A["guards"], 0, op="info", unit="count"),
        checking.check("plate_fix", a["counts"]["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
    ]
    rec.outcome = (f"N={N}, phi=0.2: elastic collision rate / Enskog-CS = {a['rate_ratio']:.4f}; onset loss per "
                   f"collision / (1-e^2)T = {a['onset_ratio']:.4f}+-{a['onset_err']:.4f}; Haff time over 2 t0 / "
                   f"Enskog = {a['haff_ratio']:.3f} (reported); {len(seeds)} replicas x {ncpp} collisions/particle at "
                   f"fixed T: TC guard {A['guards']} x (t_c=1e-7), {B['guards']} x (t_c=1e-8); loss per collision / T "
                   f"{A['loss']:.4f}+-{A['loss_err']:.4f} vs {B['loss']:.4f}+-{B['loss_err']:.4f} ({dl:+.2f} sigma); "
                   f"guard off (t_c=0): no hang, {Z['loss']:.4f}+-{Z['loss_err']:.4f} ({dz:+.2f} sigma)")
    rec.judge(checks, "no hang")
    rec.conservation = f"KE + lost = KE0 to {short(book)}; momentum {short(mom)}"
    rec.overlap = ("all replicas: " + ("ok" if A["ok"] and B["ok"] and Z["ok"] else "OVERLAP") + "; first: "
                   + a["worst"].text())
    set_guards(rec, a["counts"]["n_guard_tc"], a["counts"]["n_guard_stick"], a["counts"]["n_plate_fix"])
    rec.guards += f" (first replica; all replicas t_c=1e-7: {A['guards']}, t_c=1e-8: {B['guards']})"
    rec.n_events = A["events"] + B["events"] + Z["events"]
    rec.cpu_s = A["cpu"] + B["cpu"] + Z["cpu"]
    rec.metrics = {"rate_ratio": a["rate_ratio"], "onset_ratio": a["onset_ratio"], "onset_err": a["onset_err"],
                   "haff_ratio": a["haff_ratio"], "book_rel": book, "momentum_rel": mom, "guard_tc_1e-7": A["guards"], "guard_tc_1e-8": B["guards"],
                   "loss_1e-7": A["loss"], "loss_err_1e-7": A["loss_err"], "loss_1e-8": B["loss"],
                   "loss_err_1e-8": B["loss_err"], "loss_change_sigma": dl, "loss_guard_off": Z["loss"],
                   "loss_guard_off_sigma": dz, **a["worst"].metrics()}
    return rec


def collapse_bed_checks(m):
    """The expectation of collapse_bed from its measured numbers (``m``: the case's metrics)."""
    return [checking.check("runs not ending at t_sample (stop_reason, t_c and t_c/10)", m["n_not_t_sample"], 0, op="<=",
                           unit="count"),
            checking.check("non-finite outputs (both runs)", m["n_nonfinite"], 0, op="<=", unit="count",
                           kind="bookkeeping"),
            checking.check("budget residual (Q_in - Q_pp - Q_w - dE/dt)/Q_in, worse run", m["budget_residual_rel"],
                           1e-10,
                           op="<=", kind="bookkeeping"),
            checking.check("plate_fix (both runs)", m["plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
            checking.check("local solid fraction sigma_max (dense bed)", m["sigma_max"], 0.15, op=">="),
            checking.check("theta(t_c/10) - theta(t_c), in combined sigma", m["theta_change_sigma"], 4.0),
            checking.check("TC guard actions per pair collision, t_c = 1e-7", m["guard_fraction_1e-7"], 0, op="info"),
            checking.check("TC guard actions per pair collision, t_c = 1e-8", m["guard_fraction_1e-8"], 0, op="info")]


def case_collapse_bed(level, e_p):
    """Dense driven bed on the plate (local solid fraction ~0.2), theta at t_c and t_c / 10."""
    from ..params import Diagnostics, Physics, RunControl
    N = 150
    ph = Physics(N=N, e_p=e_p, e_w=1.0)                 # fig1a geometry: sine 72.648 Hz, a = 1 mm
    tw, ts = (5.0, 100.0) if level == "full" else (1.0, 4.0)
    rec = Record(case=f"collapse_bed_ep{e_p}", group="engine")
    out = {}
    for tc in (T_C_DEFAULT, T_C_DEFAULT / 10):
        ctrl = RunControl(t_warmup=tw, t_sample=ts, dt_sample=2e-3, seed=3, t_c=tc, max_cpu_s=300, progress_s=0)
        ds, c = timed_simulate(ph, ctrl, Diagnostics(profiles=True, dz=5e-4, z_max=0.05, budget=True))
        out[tc] = (ds, c)
    (a, ca), (b, cb) = out[T_C_DEFAULT], out[T_C_DEFAULT / 10]
    ta, tb = float(a.theta), float(b.theta)
    ea, eb = float(a.theta_err), float(b.theta_err)
    dsig = (tb - ta) / math.hypot(ea, eb)
    A, B = a.attrs, b.attrs
    fr = A["n_guard_tc"] / max(A["n_collisions_pp"], 1)
    frb = B["n_guard_tc"] / max(B["n_collisions_pp"], 1)
    res = nan_max(abs(A["budget_residual_rel"]), abs(B["budget_residual_rel"]))
    rec.metrics = {"theta_1e-7": ta, "theta_err_1e-7": ea, "theta_1e-8": tb, "theta_err_1e-8": eb,
                   "theta_change_sigma": dsig, "guard_tc_1e-7": A["n_guard_tc"], "guard_tc_1e-8": B["n_guard_tc"],
                   "guard_fraction_1e-7": fr, "guard_fraction_1e-8": frb, "sigma_max": A["sigma_max"],
                   "budget_residual_rel": res, "plate_fix": A["n_plate_fix"] + B["n_plate_fix"],
                   "n_not_t_sample": int(A["stop_reason"] != "t_sample") + int(B["stop_reason"] != "t_sample"),
                   "n_nonfinite": len(finite_outputs(a)[1]) + len(finite_outputs(b)[1])}
    rec.outcome = (f"N={N}, sigma_max={A['sigma_max']:.3f}, {A['n_collisions_pp']} pp collisions; theta = "
                   f"{ta:.4f}+-{ea:.4f} (t_c=1e-7) vs {tb:.4f}+-{eb:.4f} (t_c=1e-8): change {tb - ta:+.4f} = "
                   f"{dsig:+.2f} sigma; guard fraction {fr:.2e} vs {frb:.2e}; stop {A['stop_reason']}/{B['stop_reason']}")
    rec.judge(collapse_bed_checks(rec.metrics), f"no hang; N = {N}, e_p = {e_p}, fig1a plate")
    rec.conservation = f"budget residual {short(res)} (Q_in - Q_pp - Q_w - dE/dt over Q_in)"
    rec.overlap = "n/a (simulate() does not expose the state; see collapse_hcs, column_1d)"
    set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.guards += f" (t_c=1e-8: TC {B['n_guard_tc']}, stick {B['n_guard_stick']}, plate_fix {B['n_plate_fix']})"
    rec.n_events = A["n_events"] + B["n_events"]
    rec.cpu_s = ca + cb
    return rec


def _weak_physics(N=200):
    from ..params import Physics
    return Physics(N=N, e_p=0.5, e_w=0.5, f=10.0, a=1e-3)            # Gamma = 0.40


def case_weak_shaking(level):
    """Gamma < 1: a dense inelastic bed rests on the plate; event rate diverges; guards act."""
    from ..params import Diagnostics, RunControl
    E, R = engine_modules()
    ph = _weak_physics()
    # the bed has formed (event rate ~1e8 per simulated s) after ~0.07 s simulated, ~1.3 CPU s;
    # t_sample = 20 s would take ~2000 CPU s: 6 s (direct run 3 s, ~9 state checks) show both
    cpu = 6.0 if level == "full" else 3.0
    ctrl = RunControl(t_warmup=0.0, t_sample=20.0, dt_sample=2e-3, seed=1, max_cpu_s=cpu, progress_s=0)
    ds, c = timed_simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    fin, bad = finite_outputs(ds)
    # overlap: a direct run of the same system, state checked every 10 ms simulated
    st = R.make_state(ph, RunControl(dt_sample=1e-3, seed=1), Diagnostics(profiles=False))
    wc = Worst()
    c2 = 0.0
    while c2 < cpu / 2:
        _, _, _, cc = R.advance_samples(st, 10)
        c2 += cc
        wc.add(state_check(st, ph))
        R.rebase(st, ph)
    cnt = engine_counts(st)
    batch_cpu = float(np.max(np.diff(np.r_[0.0, ds["trace_cpu_time"].values]))) if ds.sizes.get("trace", 0) else 0.0
    rec = Record(case="weak_shaking", group="engine")
    rate = A["n_events"] / max(A["sim_time_s"], 1e-300)
    rec.outcome = (f"stop {A['stop_reason']} after {A['sim_time_s']:.3g} s simulated of 20 ({A['cpu_time_s']:.2f} CPU s, "
                   f"budget {cpu:g}, largest batch {batch_cpu:.2f} s); {rate:.3g} events per simulated s; "
                   f"theta {float(ds.theta):.3g}" + ("" if fin else f"; NON-FINITE {bad}"))
    # no CPU-time threshold (machine-dependent): the budget's effect is that the run stops early with
    # stop_reason max_cpu_s; the CPU used is reported
    rec.judge([checking.check("stopped by the CPU budget before t_sample (stop_reason max_cpu_s)",
                              int(A["stop_reason"] == "max_cpu_s" and A["sim_time_s"] < ctrl.t_sample), 1, op=">=",
                              unit="count"),
               checking.check("guard actions", A["n_guard"], 1, op=">=", unit="count"),
               checking.check("outputs non-finite", len(bad), 0, op="<=", unit="count", kind="bookkeeping"),
               checking.check("direct run: overlap or non-finite states", int(not wc.ok()), 0, op="<=", unit="count",
                              kind="bookkeeping"),
               checking.check("plate_fix (run + direct run)", A["n_plate_fix"] + cnt["n_plate_fix"], 0, op="<=",
                              unit="count",
                              kind="bookkeeping"),
               checking.check("event rate [1/s simulated]", rate, 0, op="info"),
               checking.check("sampling CPU / max_cpu_s", A["cpu_time_s"] / cpu, 0, op="info"),
               checking.check("budget residual (a small difference of large plate gains and losses)",
                              A["budget_residual_rel"], 0, op="info")],
              f"Gamma = {ph.Gamma:.2f} < 1, dense bed (N=200, e_p = e_w = 0.5), t_warmup = 0")
    rec.conservation = f"budget residual {short(A['budget_residual_rel'])}"
    rec.overlap = "direct run: " + wc.text()
    set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.guards += f"; direct run TC {cnt['n_guard_tc']}, stick {cnt['n_guard_stick']}, plate_fix {cnt['n_plate_fix']}"
    rec.n_events = A["n_events"]
    rec.cpu_s = c + c2
    rec.metrics = {"stop_reason": A["stop_reason"], "n_guard": A["n_guard"], "outputs_finite": fin,
                   "plate_fix_direct": cnt["n_plate_fix"], "guards_direct": cnt["n_guard_tc"] + cnt["n_guard_stick"],
                   "Gamma": ph.Gamma, "sim_time_s": A["sim_time_s"], "cpu_time_s": A["cpu_time_s"], "max_cpu_s": cpu,
                   "events_per_sim_s": rate, "largest_batch_cpu_s": batch_cpu,
                   "budget_residual_rel": A["budget_residual_rel"], **wc.metrics()}
    return rec


def case_weak_shaking_warmup_budget(level):
    """The CPU budget must also bound the warm-up (RunControl.max_cpu_s)."""
    from ..params import Diagnostics, RunControl
    ph = _weak_physics()
    cpu = 2.0 if level == "full" else 0.5
    ctrl = RunControl(t_warmup=2.0 if level == "full" else 0.5, t_sample=20.0, dt_sample=2e-3, seed=1, max_cpu_s=cpu, progress_s=0)
    c0 = time.process_time()
    ds, c = timed_simulate(ph, ctrl, Diagnostics(profiles=False, budget=False))
    total = time.process_time() - c0
    rec = Record(case="weak_shaking_warmup_budget", group="engine")
    from ..run import CALL_CPU_S
    A = ds.attrs
    loop = A["cpu_time_warmup_s"] + A["cpu_time_s"]
    rec.outcome = (f"event loop {loop:.2f} CPU s for max_cpu_s = {cpu:g} (warm-up {A['cpu_time_warmup_s']:.2f} s, "
                   f"sampling {A['cpu_time_s']:.2f} s; whole process incl. start-up and output {total:.1f} s), "
                   f"stop {A['stop_reason']}, warm-up complete {bool(A['warmup_complete'])}")
    set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    # no CPU-time threshold: a warm-up that ignored the budget would finish its 2 s (this bed needs
    # ~1e8 events per simulated second), so "not warmed up" is what shows the budget acting
    rec.judge([checking.check("stop_reason max_cpu_s", int(A["stop_reason"] == "max_cpu_s"), 1, op=">=", unit="count"),
               checking.check("warm-up cut short (warmup_complete)", A["warmup_complete"], 0, op="<=", unit="count"),
               checking.check("flagged not steady", A["steady_state"], 0, op="<=", unit="count"),
               checking.check(f"event-loop CPU / max_cpu_s (calls of ~{CALL_CPU_S:g} s)", loop / cpu, 0, op="info")],
              f"Gamma < 1 dense bed, t_warmup = {ctrl.t_warmup:g} s, max_cpu_s = {cpu:g}: the budget bounds the warm-up")
    rec.guards += f"; warm-up guards {A['n_guard_warmup']}"
    rec.n_events = A["n_events"]
    rec.cpu_s = total
    rec.metrics = {"total_cpu_s": total, "loop_cpu_s": loop, "max_cpu_s": cpu, "sampling_cpu_s": A["cpu_time_s"]}
    return rec


def column_1d_checks(m):
    """The expectation of column_1d from its measured numbers (the case's metrics)."""
    return [checking.check("N = 10: min pair gap / 2 r_p", m["min_pair_gap"], -OVERLAP_TOL, op=">=",
                           kind="bookkeeping"),
            checking.check("N = 10: min wall gap / r_p (centres inside the walls)", m["min_wall_gap"], -OVERLAP_TOL,
                           op=">=", kind="bookkeeping"),
            checking.check("N = 10: min centre height above r_p + plate [m]", m["min_plate_gap"], -PLATE_TOL, op=">=",
                           unit="m", kind="bookkeeping"),
            checking.check("N = 10: non-finite states or samples", int(not m["state_finite"]), 0, op="<=", unit="count",
                           kind="bookkeeping"),
            checking.check("N = 10: plate_fix", m["plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
            checking.check("N = 10: TC guard actions (1D inelastic collapse: the guard must act)", m["guard_tc"], 1,
                           op=">=",
                           unit="count"),
            checking.check("N = 1 elastic: max |T_xy/T_xy0 - 1|", m["kxy_dev"], 1e-12, op="<="),
            checking.check("N = 1 elastic: wall hits - analytic", m["n_wall_1"] - m["n_wall_1_analytic"], 1,
                           unit="count"),
            checking.check("N = 1 elastic: states with an overlap or outside the walls", int(not m["ok_1"]), 0, op="<=",
                           unit="count", kind="bookkeeping")]


def case_column_1d(level):
    """L = 2 r_p (1 + 1e-3): a near-1D column. N = 10 inelastic (1D inelastic collapse prone) and
    N = 1 elastic (horizontal energy exactly conserved by the walls)."""
    from ..params import Diagnostics, Physics, RunControl
    E, R = engine_modules()
    r = 1.18e-3
    L = 2 * r * (1 + 1e-3)
    ph = Physics(N=10, r_p=r, L=L, e_p=0.5, e_w=0.5, f=72.648, a=1e-3)
    # full: the budget is checked between 0.1 s chunks, and the run's cost is one collapse episode
    # (~3e7 guarded pair collisions in one chunk near 5.6 s simulated, seed 4): the run the full
    # level exists for (a 6 s budget gives this same run: cutting it saves nothing)
    cpu_budget = 20.0 if level == "full" else 2.0
    st = R.make_state(ph, RunControl(dt_sample=1e-3, seed=4), Diagnostics(profiles=False, budget=True))
    wc = Worst()
    cpu = 0.0
    sim = 0.0
    while cpu < cpu_budget:
        S, _, _, c = R.advance_samples(st, 100)
        cpu += c
        sim += 0.1
        fin = np.isfinite(S).all()
        wc.add(state_check(st, ph))
        wc.finite &= bool(fin)
        R.rebase(st, ph)
    cnt = engine_counts(st)
    # N = 1, elastic walls: horizontal kinetic energy is invariant
    ph1 = Physics(N=1, r_p=r, L=L, e_p=1.0, e_w=1.0, f=72.648, a=1e-3)
    v0 = np.array([[3e-3, -2e-3, 0.1]])
    st1 = R.make_state(ph1, RunControl(dt_sample=1e-3, seed=4), Diagnostics(profiles=False),
                       pos=np.array([[L / 2, L / 2, 0.01]]), vel=v0)
    wc1 = Worst()
    S1, _, _, c1 = R.advance_samples(st1, 2000 if level == "full" else 500)
    wc1.add(state_check(st1, ph1))
    kxy = S1[:, E.S_TX] + S1[:, E.S_TY]
    kdev = float(np.abs(kxy / (v0[0, 0] ** 2 + v0[0, 1] ** 2) - 1).max())
    c1n = engine_counts(st1)
    t1 = st1.now
    gap = L - 2 * r
    # from the centre, the first hit comes after gap/2 and then one every gap/|v|, per direction
    n_wall_exp = sum(int(math.floor(t1 * abs(v) / gap + 0.5)) for v in v0[0, :2])
    rec = Record(case="column_1d", group="engine")
    rec.metrics = {"sim_time_s": sim, "n_pp": cnt["n_pp"], "kxy_dev": kdev, "n_wall_1": c1n["n_wall"],
                   "n_wall_1_analytic": n_wall_exp, "guard_tc": cnt["n_guard_tc"], "plate_fix": cnt["n_plate_fix"],
                   "ok_1": bool(wc1.ok()), **wc.metrics()}
    rec.outcome = (f"N=10: {sim:.1f} s simulated in {cpu:.1f} CPU s, {cnt['n_pp']} pair, {cnt['n_wall']} wall, "
                   f"{cnt['n_plate']} plate collisions, TC guard {cnt['n_guard_tc']}; N=1: {c1n['n_wall']} wall hits "
                   f"in {t1:.2f} s (analytic {n_wall_exp})")
    rec.judge(column_1d_checks(rec.metrics),
              f"no hang with a {cpu_budget:g} CPU s budget (checked between 0.1 s chunks); L = 2 r_p (1 + 1e-3), "
              "N = 10, e_p = e_w = 0.5, driven; N = 1 elastic")
    rec.conservation = f"N=1: max |T_xy/T_xy0 - 1| = {short(kdev)}"
    rec.overlap = "N=10: " + wc.text() + " | N=1: " + wc1.text()
    set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"] + c1n["n_events"]
    rec.cpu_s = cpu + c1
    return rec
