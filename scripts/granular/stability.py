"""Numerical-stability suite (issue 7): stiff and extreme cases that must never hang, never return
a NaN and never return a plausible-looking wrong number.

Every case has an *expected behaviour* (a result checked against something independent of the code
under test, or a clear named error/diagnosis) and returns a :class:`Record`: what happened, the
conservation and overlap checks, guard counts, times, and ``passed``. :func:`run_case` runs a case
in a forked child process under a wall-clock guard, so even a kernel that never returns (Numba code
cannot be interrupted) becomes a failed row, not a hung job.

Levels: ``quick`` (seconds; the CI tests and the tiny workflow config) and ``full`` (the
``stability`` scene of config.yaml). Each case's run length is what its checks need (e.g.
``energy_drift_checks``, ``psi_mc_sample_size``, ``GAIN_REL_ERR``).

Library code: no snakemake import. Entry points: ``scripts/stability.py`` (one case, or the
summary), ``scripts/render_stability.py`` (paper_figures/STABILITY.md).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import checks as CK

LEVELS = ("quick", "full")
OVERLAP_TOL = 1e-9        # relative: pair distance >= 2 r_p (1 - tol), walls r_p (1 - tol)
PLATE_TOL = 1e-12         # [m] a particle centre may sit below r_p + z_plate by round-off only
T_C_DEFAULT = 1e-7        # RunControl.t_c default


@dataclass
class Record:
    case: str
    group: str = ""
    expected: str = ""
    outcome: str = ""
    passed: bool = False
    conservation: str = "n/a"
    overlap: str = "n/a"
    guards: str = "n/a"
    n_guard_tc: int = -1
    n_guard_stick: int = -1
    n_plate_fix: int = -1
    n_events: int = -1
    wall_s: float = math.nan
    cpu_s: float = math.nan
    level: str = ""
    metrics: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)

    def as_dict(self):
        d = dataclasses.asdict(self)
        d["metrics"] = {k: _plain(v) for k, v in self.metrics.items()}
        d["checks"] = [{k: _plain(v) for k, v in c.items()} for c in self.checks]
        return d

    def judge(self, checks, intro=""):
        """State the case's expectation once, as checks (granular.checks): ``expected`` is their
        text, ``passed`` is every judged check passing, and failed checks are named in the outcome."""
        self.checks = list(checks)
        self.expected = (intro + ": " if intro else "") + CK.expected_text(self.checks)
        self.passed = CK.all_pass(self.checks)
        bad = CK.failed_text(self.checks)
        if bad:
            self.outcome = (self.outcome + "; " if self.outcome else "") + bad


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def _err(x, ref):
    """|x/ref - 1| as a float; inf if x is not finite (so a NaN can never look like agreement)."""
    x, ref = float(x), float(ref)
    if not math.isfinite(x):
        return math.inf
    return abs(x / ref - 1)


def _nmax(*xs):
    """max() that a NaN cannot hide in (Python's max(0.0, nan) is 0.0): NaN counts as inf."""
    vals = [float(x) for x in xs]
    return math.inf if any(math.isnan(v) for v in vals) else max(vals)


def _g(x, d=3):
    """Short text of a number."""
    if x is None:
        return "-"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{d}g}"


# =============================================================================================
# engine helpers
# =============================================================================================
def _engine():
    from . import engine as E
    from . import run as R
    return E, R


def engine_contact_floor():
    """The engine's sine-plate contact criterion [m] (a gap below it is a contact), 0 if none."""
    E, _ = _engine()
    return float(getattr(E, "H_TOL", 0.0))


def engine_plate_health(st):
    """(plate_snap_max [m], n_plate_search_cap) of a run state, from granular.run.run_checks;
    (None, None) for an engine without them (plate_contact_checks then fails)."""
    _, R = _engine()
    if not hasattr(R, "run_checks"):
        return None, None
    rc = R.run_checks(st)
    return rc["plate_snap_max"], rc["n_plate_search_cap"]


def plate_contact_checks(label, snap_max, n_cap, scale):
    """granular.checks.plate_contact_checks with the engine's contact criterion as the floor (kept
    here, not in granular.checks, so that the theory cases do not depend on the engine)."""
    return CK.plate_contact_checks(label, snap_max, n_cap, scale, engine_contact_floor())


def state_check(st, ph) -> dict:
    """Overlap and containment of the state now (every particle moved to the current time).

    Returns min_pair (min distance / (2 r_p) - 1; minimum images if periodic), min_wall (min
    distance of a centre to a side wall minus r_p, relative to r_p), min_plate (min height of a
    centre above r_p + plate [m]) and finite (all positions and velocities finite)."""
    E, _ = _engine()
    E.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
    p = st.pos
    r, L = ph.r_p, ph.L
    out = {"finite": bool(np.isfinite(st.pos).all() and np.isfinite(st.vel).all())}
    if st.N > 1:
        d = p[:, None, :] - p[None, :, :]
        if ph.boundary == "periodic":
            d -= L * np.round(d / L)
        dist = np.sqrt((d ** 2).sum(axis=2))
        np.fill_diagonal(dist, np.inf)
        out["min_pair"] = float(dist.min() / (2 * r) - 1.0)
    else:
        out["min_pair"] = math.inf
    if ph.boundary == "box":
        w = np.minimum(p[:, :2] - r, L - r - p[:, :2])
        out["min_wall"] = float(w.min() / r)
        zb = E.plate_z(st.now, st.P, st.I)
        out["min_plate"] = float((p[:, 2] - r - zb).min())
    else:
        out["min_wall"] = math.inf
        out["min_plate"] = math.inf
    return out


class Worst:
    """Running worst (minimum) of the state checks over a run."""

    def __init__(self):
        self.min_pair = math.inf
        self.min_wall = math.inf
        self.min_plate = math.inf
        self.finite = True
        self.n = 0

    def add(self, c):
        self.min_pair = -_nmax(-self.min_pair, -c["min_pair"])      # NaN -> -inf (fails)
        self.min_wall = -_nmax(-self.min_wall, -c["min_wall"])
        self.min_plate = -_nmax(-self.min_plate, -c["min_plate"])
        self.finite &= c["finite"]
        self.n += 1

    def ok(self):
        return (self.finite and self.min_pair > -OVERLAP_TOL and self.min_wall > -OVERLAP_TOL
                and self.min_plate > -PLATE_TOL)

    def text(self):
        s = f"{self.n} checks: min pair gap {_g(self.min_pair)}·2r_p"
        if math.isfinite(self.min_wall):
            s += f", wall {_g(self.min_wall)}·r_p, plate {_g(self.min_plate)} m"
        s += "" if self.finite else ", NON-FINITE state"
        return s + (" — ok" if self.ok() else " — OVERLAP")

    def metrics(self):
        return {"min_pair_gap": self.min_pair, "min_wall_gap": self.min_wall, "min_plate_gap": self.min_plate,
                "state_finite": self.finite, "n_state_checks": self.n}


def _counts(st):
    E, _ = _engine()
    C = st.C
    return {"n_events": int(C[E.C_EVENTS]), "n_pp": int(C[E.C_PP]), "n_wall": int(C[E.C_WALL]),
            "n_plate": int(C[E.C_PLATE]), "n_guard_tc": int(C[E.C_GUARD_TC]),
            "n_guard_stick": int(C[E.C_GUARD_STICK]), "n_plate_fix": int(C[E.C_PLATE_FIX]),
            "plate_iter": int(C[E.C_PLATE_ITER])}


def _guards_text(tc, stick, fix, extra=""):
    return f"TC {tc}, stick {stick}, plate_fix {fix}" + (f"; {extra}" if extra else "")


def _set_guards(rec, tc, stick, fix):
    rec.n_guard_tc, rec.n_guard_stick, rec.n_plate_fix = int(tc), int(stick), int(fix)
    rec.guards = _guards_text(tc, stick, fix)


def _finite_outputs(ds, names=("theta", "theta_err", "T_xy_mean", "T_z_mean", "Q_in", "Q_pp", "Q_w", "Q_z")):
    bad = [k for k in names if k in ds and not np.isfinite(float(ds[k]))]
    return not bad, bad


def _simulate(ph, ctrl, diag):
    _, R = _engine()
    c0 = time.process_time()
    ds = R.simulate(ph, ctrl, diag)
    return ds, time.process_time() - c0


# =============================================================================================
# engine cases
# =============================================================================================
def _hcs_physics(N, e_p, phi=0.2, r=1.18e-3):
    from .params import Physics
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
    from .params import Diagnostics, RunControl
    E, R = _engine()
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
    cnt = _counts(st)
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
                    "book": _nmax(*[x["book_rel"] for x in runs]), "mom": _nmax(*[x["momentum_rel"] for x in runs]),
                    "ok": all(x["worst"].ok() for x in runs), "cpu": sum(x["cpu_s"] for x in runs),
                    "events": sum(x["counts"]["n_events"] for x in runs), "n_pp": sum(x["n_pp_phase2"] for x in runs)}
    a, b = res[T_C_DEFAULT], res[T_C_DEFAULT / 10]
    A, B, Z = reps[T_C_DEFAULT], reps[T_C_DEFAULT / 10], reps[0.0]
    dl = (B["loss"] - A["loss"]) / math.hypot(A["loss_err"], B["loss_err"])
    dz = (Z["loss"] - A["loss"]) / math.hypot(A["loss_err"], Z["loss_err"])
    onset_dev = (a["onset_ratio"] - 1) / a["onset_err"]
    book = _nmax(A["book"], B["book"], Z["book"])
    mom = _nmax(A["mom"], B["mom"], Z["mom"])          # the guard-off replicas too
    checks = [
        CK.check("elastic collision rate / Enskog-CS - 1", a["rate_ratio"] - 1, 0.03),
        CK.check("onset loss per collision / (1 - e_p^2) T - 1, in sigma", onset_dev, 4.0),
        CK.check("KE + lost - KE0 over KE0, every replica", book, 1e-12, op="<=", kind="bookkeeping"),
        CK.check("momentum / sqrt(N T0), every replica", mom, 1e-10, op="<=", kind="bookkeeping"),
        CK.check("replicas with an overlap or a non-finite state", int(not (A["ok"] and B["ok"] and Z["ok"])), 0,
                 op="<=", unit="count", kind="bookkeeping"),
        CK.check("loss per collision, t_c/10 vs t_c, in sigma", dl, 4.0),
        CK.check("loss per collision, guard off (t_c = 0) vs t_c, in sigma", dz, 0, op="info"),
        CK.check("TC guard actions (t_c = 1e-7, all replicas)", A["guards"], 0, op="info", unit="count"),
        CK.check("plate_fix", a["counts"]["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
    ]
    rec.outcome = (f"N={N}, phi=0.2: elastic collision rate / Enskog-CS = {a['rate_ratio']:.4f}; onset loss per "
                   f"collision / (1-e^2)T = {a['onset_ratio']:.4f}+-{a['onset_err']:.4f}; Haff time over 2 t0 / "
                   f"Enskog = {a['haff_ratio']:.3f} (reported); {len(seeds)} replicas x {ncpp} collisions/particle at "
                   f"fixed T: TC guard {A['guards']} x (t_c=1e-7), {B['guards']} x (t_c=1e-8); loss per collision / T "
                   f"{A['loss']:.4f}+-{A['loss_err']:.4f} vs {B['loss']:.4f}+-{B['loss_err']:.4f} ({dl:+.2f} sigma); "
                   f"guard off (t_c=0): no hang, {Z['loss']:.4f}+-{Z['loss_err']:.4f} ({dz:+.2f} sigma)")
    rec.judge(checks, "no hang")
    rec.conservation = f"KE + lost = KE0 to {_g(book)}; momentum {_g(mom)}"
    rec.overlap = ("all replicas: " + ("ok" if A["ok"] and B["ok"] and Z["ok"] else "OVERLAP") + "; first: "
                   + a["worst"].text())
    _set_guards(rec, a["counts"]["n_guard_tc"], a["counts"]["n_guard_stick"], a["counts"]["n_plate_fix"])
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
    return [CK.check("runs not ending at t_sample (stop_reason, t_c and t_c/10)", m["n_not_t_sample"], 0, op="<=",
                     unit="count"),
            CK.check("non-finite outputs (both runs)", m["n_nonfinite"], 0, op="<=", unit="count", kind="bookkeeping"),
            CK.check("budget residual (Q_in - Q_pp - Q_w - dE/dt)/Q_in, worse run", m["budget_residual_rel"], 1e-10,
                     op="<=", kind="bookkeeping"),
            CK.check("plate_fix (both runs)", m["plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
            CK.check("local solid fraction sigma_max (dense bed)", m["sigma_max"], 0.15, op=">="),
            CK.check("theta(t_c/10) - theta(t_c), in combined sigma", m["theta_change_sigma"], 4.0),
            CK.check("TC guard actions per pair collision, t_c = 1e-7", m["guard_fraction_1e-7"], 0, op="info"),
            CK.check("TC guard actions per pair collision, t_c = 1e-8", m["guard_fraction_1e-8"], 0, op="info")]


def case_collapse_bed(level, e_p):
    """Dense driven bed on the plate (local solid fraction ~0.2), theta at t_c and t_c / 10."""
    from .params import Diagnostics, Physics, RunControl
    N = 150
    ph = Physics(N=N, e_p=e_p, e_w=1.0)                 # fig1a geometry: sine 72.648 Hz, a = 1 mm
    tw, ts = (5.0, 100.0) if level == "full" else (1.0, 4.0)
    rec = Record(case=f"collapse_bed_ep{e_p}", group="engine")
    out = {}
    for tc in (T_C_DEFAULT, T_C_DEFAULT / 10):
        ctrl = RunControl(t_warmup=tw, t_sample=ts, dt_sample=2e-3, seed=3, t_c=tc, max_cpu_s=300, progress_s=0)
        ds, c = _simulate(ph, ctrl, Diagnostics(profiles=True, dz=5e-4, z_max=0.05, budget=True))
        out[tc] = (ds, c)
    (a, ca), (b, cb) = out[T_C_DEFAULT], out[T_C_DEFAULT / 10]
    ta, tb = float(a.theta), float(b.theta)
    ea, eb = float(a.theta_err), float(b.theta_err)
    dsig = (tb - ta) / math.hypot(ea, eb)
    A, B = a.attrs, b.attrs
    fr = A["n_guard_tc"] / max(A["n_collisions_pp"], 1)
    frb = B["n_guard_tc"] / max(B["n_collisions_pp"], 1)
    res = _nmax(abs(A["budget_residual_rel"]), abs(B["budget_residual_rel"]))
    rec.metrics = {"theta_1e-7": ta, "theta_err_1e-7": ea, "theta_1e-8": tb, "theta_err_1e-8": eb,
                   "theta_change_sigma": dsig, "guard_tc_1e-7": A["n_guard_tc"], "guard_tc_1e-8": B["n_guard_tc"],
                   "guard_fraction_1e-7": fr, "guard_fraction_1e-8": frb, "sigma_max": A["sigma_max"],
                   "budget_residual_rel": res, "plate_fix": A["n_plate_fix"] + B["n_plate_fix"],
                   "n_not_t_sample": int(A["stop_reason"] != "t_sample") + int(B["stop_reason"] != "t_sample"),
                   "n_nonfinite": len(_finite_outputs(a)[1]) + len(_finite_outputs(b)[1])}
    rec.outcome = (f"N={N}, sigma_max={A['sigma_max']:.3f}, {A['n_collisions_pp']} pp collisions; theta = "
                   f"{ta:.4f}+-{ea:.4f} (t_c=1e-7) vs {tb:.4f}+-{eb:.4f} (t_c=1e-8): change {tb - ta:+.4f} = "
                   f"{dsig:+.2f} sigma; guard fraction {fr:.2e} vs {frb:.2e}; stop {A['stop_reason']}/{B['stop_reason']}")
    rec.judge(collapse_bed_checks(rec.metrics), f"no hang; N = {N}, e_p = {e_p}, fig1a plate")
    rec.conservation = f"budget residual {_g(res)} (Q_in - Q_pp - Q_w - dE/dt over Q_in)"
    rec.overlap = "n/a (simulate() does not expose the state; see collapse_hcs, column_1d)"
    _set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.guards += f" (t_c=1e-8: TC {B['n_guard_tc']}, stick {B['n_guard_stick']}, plate_fix {B['n_plate_fix']})"
    rec.n_events = A["n_events"] + B["n_events"]
    rec.cpu_s = ca + cb
    return rec


def no_dissipation_checks(m):
    """The expectation of no_dissipation from its measured numbers (the case's metrics)."""
    from .run import RUNAWAY_FACTOR
    return [CK.check(f"stopped as no_steady_state before t_sample (kinetic energy up > {RUNAWAY_FACTOR:g}x, "
                     "quarters rising)", int(m["stop_reason"] == "no_steady_state" and m["sim_time_s"] < m["t_sample"]),
                     1, op=">=", unit="count"),
            CK.check("flagged steady_state", int(bool(m["steady_state"])), 0, op="<=", unit="count"),
            # a steady 20-sphere gas fluctuates by ~sqrt(2/3N) = 0.2 of its energy: 0.5 is well above that
            CK.check("energy gained over the sample / mean energy", m["energy_gain_rel"], 0.5, op=">="),
            CK.check("|Q_pp| + |Q_w| [W] (nothing dissipates)", m["Q_dissipated"], 0.0, op="<=", unit="W",
                     kind="bookkeeping"),
            CK.check("budget residual (all input goes into dE/dt)", m["budget_residual_rel"], 1e-10,
                     kind="bookkeeping"),
            CK.check("plate_fix", m["plate_fix"], 0, op="<=", unit="count", kind="bookkeeping")]


def case_no_dissipation(level):
    from .params import Diagnostics, Physics, RunControl
    ph = Physics(N=20, e_p=1.0, e_w=1.0, f=72.648)
    cpu = 60.0 if level == "full" else 20.0
    ctrl = RunControl(t_warmup=1.0, t_sample=2000.0, dt_sample=1e-2, seed=1, max_cpu_s=cpu, progress_s=0)
    ds, c = _simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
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
    rec.conservation = f"budget residual {_g(A['budget_residual_rel'])} (all input goes into dE/dt)"
    _set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.n_events = A["n_events"]
    rec.cpu_s = c
    return rec


def _weak_physics(N=200):
    from .params import Physics
    return Physics(N=N, e_p=0.5, e_w=0.5, f=10.0, a=1e-3)            # Gamma = 0.40


def case_weak_shaking(level):
    """Gamma < 1: a dense inelastic bed rests on the plate; event rate diverges; guards act."""
    from .params import Diagnostics, RunControl
    E, R = _engine()
    ph = _weak_physics()
    cpu = 20.0 if level == "full" else 3.0
    ctrl = RunControl(t_warmup=0.0, t_sample=20.0, dt_sample=2e-3, seed=1, max_cpu_s=cpu, progress_s=0)
    ds, c = _simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    fin, bad = _finite_outputs(ds)
    # overlap: a direct run of the same system, state checked every 10 ms simulated
    st = R.make_state(ph, RunControl(dt_sample=1e-3, seed=1), Diagnostics(profiles=False))
    wc = Worst()
    c2 = 0.0
    while c2 < cpu / 2:
        _, _, _, cc = R.advance_samples(st, 10)
        c2 += cc
        wc.add(state_check(st, ph))
        R.rebase(st, ph)
    cnt = _counts(st)
    batch_cpu = float(np.max(np.diff(np.r_[0.0, ds["trace_cpu_time"].values]))) if ds.sizes.get("trace", 0) else 0.0
    rec = Record(case="weak_shaking", group="engine")
    rate = A["n_events"] / max(A["sim_time_s"], 1e-300)
    rec.outcome = (f"stop {A['stop_reason']} after {A['sim_time_s']:.3g} s simulated of 20 ({A['cpu_time_s']:.2f} CPU s, "
                   f"budget {cpu:g}, largest batch {batch_cpu:.2f} s); {rate:.3g} events per simulated s; "
                   f"theta {float(ds.theta):.3g}" + ("" if fin else f"; NON-FINITE {bad}"))
    # no CPU-time threshold (machine-dependent): the budget's effect is that the run stops early with
    # stop_reason max_cpu_s; the CPU used is reported
    rec.judge([CK.check("stopped by the CPU budget before t_sample (stop_reason max_cpu_s)",
                        int(A["stop_reason"] == "max_cpu_s" and A["sim_time_s"] < ctrl.t_sample), 1, op=">=",
                        unit="count"),
               CK.check("guard actions", A["n_guard"], 1, op=">=", unit="count"),
               CK.check("outputs non-finite", len(bad), 0, op="<=", unit="count", kind="bookkeeping"),
               CK.check("direct run: overlap or non-finite states", int(not wc.ok()), 0, op="<=", unit="count",
                        kind="bookkeeping"),
               CK.check("plate_fix (run + direct run)", A["n_plate_fix"] + cnt["n_plate_fix"], 0, op="<=", unit="count",
                        kind="bookkeeping"),
               CK.check("event rate [1/s simulated]", rate, 0, op="info"),
               CK.check("sampling CPU / max_cpu_s", A["cpu_time_s"] / cpu, 0, op="info"),
               CK.check("budget residual (a small difference of large plate gains and losses)",
                        A["budget_residual_rel"], 0, op="info")],
              f"Gamma = {ph.Gamma:.2f} < 1, dense bed (N=200, e_p = e_w = 0.5), t_warmup = 0")
    rec.conservation = f"budget residual {_g(A['budget_residual_rel'])}"
    rec.overlap = "direct run: " + wc.text()
    _set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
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
    from .params import Diagnostics, RunControl
    ph = _weak_physics()
    cpu = 2.0 if level == "full" else 0.5
    ctrl = RunControl(t_warmup=2.0 if level == "full" else 0.5, t_sample=20.0, dt_sample=2e-3, seed=1, max_cpu_s=cpu, progress_s=0)
    c0 = time.process_time()
    ds, c = _simulate(ph, ctrl, Diagnostics(profiles=False, budget=False))
    total = time.process_time() - c0
    rec = Record(case="weak_shaking_warmup_budget", group="engine")
    from .run import CALL_CPU_S
    A = ds.attrs
    loop = A["cpu_time_warmup_s"] + A["cpu_time_s"]
    rec.outcome = (f"event loop {loop:.2f} CPU s for max_cpu_s = {cpu:g} (warm-up {A['cpu_time_warmup_s']:.2f} s, "
                   f"sampling {A['cpu_time_s']:.2f} s; whole process incl. start-up and output {total:.1f} s), "
                   f"stop {A['stop_reason']}, warm-up complete {bool(A['warmup_complete'])}")
    _set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    # no CPU-time threshold: a warm-up that ignored the budget would finish its 2 s (this bed needs
    # ~1e8 events per simulated second), so "not warmed up" is what shows the budget acting
    rec.judge([CK.check("stop_reason max_cpu_s", int(A["stop_reason"] == "max_cpu_s"), 1, op=">=", unit="count"),
               CK.check("warm-up cut short (warmup_complete)", A["warmup_complete"], 0, op="<=", unit="count"),
               CK.check("flagged not steady", A["steady_state"], 0, op="<=", unit="count"),
               CK.check(f"event-loop CPU / max_cpu_s (calls of ~{CALL_CPU_S:g} s)", loop / cpu, 0, op="info")],
              f"Gamma < 1 dense bed, t_warmup = {ctrl.t_warmup:g} s, max_cpu_s = {cpu:g}: the budget bounds the warm-up")
    rec.guards += f"; warm-up guards {A['n_guard_warmup']}"
    rec.n_events = A["n_events"]
    rec.cpu_s = total
    rec.metrics = {"total_cpu_s": total, "loop_cpu_s": loop, "max_cpu_s": cpu, "sampling_cpu_s": A["cpu_time_s"]}
    return rec


GAIN_REL_ERR = 0.01      # strong_shaking: standard error of the plate gain ratio at the full level


def gain_checks(ratio, rel_err, full=True):
    """The plate's energy input against 2 a^2 w^2 psi within 4 sigma, and (full level) a sigma small
    enough that a 5 % error in the input reads >= 5 sigma (quick runs: reported only)."""
    dev = (ratio - 1.0) / rel_err if rel_err > 0 else math.inf
    return [CK.check("gain per plate hit / (2 a^2 w^2 psi(gamma)) - 1, in sigma", dev, 4.0),
            CK.check("standard error of that gain ratio", rel_err, GAIN_REL_ERR, op="<=" if full else "info")]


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
    from . import theory as T
    from .params import Diagnostics, Physics, RunControl
    ph = Physics(N=20, e_p=0.9, e_w=1.0, f=f, a=1e-3)
    if level != "full":
        tw, ts, dt = 10.0, 10.0, 2e-3
    else:
        # sample lengths for a gain error of <= GAIN_REL_ERR (1 %): rel. error = gamma/(sqrt(2 psi^2 n_plate)),
        # measured: 7500 s give 0.98 % at Gamma 161, 21000 s gave 1.05 % at Gamma 1600, 26000 s 0.92 %; samples every
        # 20 / 50 ms keep the sample array below ~4e5 rows (T_z correlates over seconds here)
        tw, ts, dt = (300.0, 26000.0, 5e-2) if f > 500 else (60.0, 7500.0, 2e-2)
    ctrl = RunControl(t_warmup=tw, t_sample=ts, dt_sample=dt, seed=5, max_cpu_s=600, progress_s=0)
    ds, c = _simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    fin, bad = _finite_outputs(ds)
    u = T.plate_speed("sine", ph.a, ph.f)
    gam = math.sqrt(2 * float(ds.T_z_mean)) / u
    n_pl = A["n_collisions_plate"]
    gain = float(ds.Q_in) * A["sim_time_s"] / n_pl
    ref = 2 * ph.a ** 2 * ph.omega ** 2 * float(T.psi_sine(gam))
    # per-collision gain 2 V_b^2 + 2 V_b c (c = impact speed): the noise is that of 2 V_b c,
    # var = 4 <V_b^2> <c^2> = 4 (a^2 w^2 / 2)(2 T_z) = 4 a^2 w^2 T_z (flux-weighted <c^2> = 2 T_z)
    rel_err = math.sqrt(4 * ph.a ** 2 * ph.omega ** 2 * float(ds.T_z_mean)) / ref / math.sqrt(n_pl)
    dev = (gain / ref - 1) / rel_err
    sol = T.solve(ph.N, ph.r_p, ph.L, ph.e_p, ph.e_w, "sine", ph.a, ph.f)
    rec = Record(case=f"strong_shaking_G{ph.Gamma:.0f}", group="engine")
    it_per = A["plate_iterations"] / max(n_pl, 1)
    rec.outcome = (f"T_z = {float(ds.T_z_mean):.3g} m2/s2 (gamma {gam:.2f}), theta {float(ds.theta):.4f}+-"
                   f"{float(ds.theta_err):.4f} (model {sol.theta:.4f}); gain per plate hit / (2a^2w^2 psi) = "
                   f"{gain / ref:.4f} ({dev:+.2f} sigma); {it_per:.2f} safe steps per plate hit; stop "
                   f"{A['stop_reason']}, steady {bool(A['steady_state'])}" + ("" if fin else f"; NON-FINITE {bad}"))
    checks = [CK.check("outputs non-finite", len(bad), 0, op="<=", unit="count", kind="bookkeeping"),
              CK.check("steady (theta and T_z halves within 4 sigma)", int(bool(A["steady_state"])), 1, op=">=",
                       unit="count"),
              CK.check("budget residual", A["budget_residual_rel"], 1e-10, kind="bookkeeping"),
              CK.check("plate_fix", A["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
              CK.check("safe steps per sine-plate prediction", it_per, 30, op="<="),
              *gain_checks(gain / ref, rel_err, level == "full")]
    checks += _plate_run_checks(A, ph, z_top=_flight_height(float(ds.T_z_mean), ph))
    rec.judge(checks, f"Gamma = {ph.Gamma:.0f}")
    rec.conservation = f"budget residual {_g(A['budget_residual_rel'])}"
    rec.overlap = "n/a (dilute; simulate() does not expose the state)"
    _set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.n_events = A["n_events"]
    rec.cpu_s = c
    rec.metrics = {"Gamma": ph.Gamma, "gamma": gam, "T_z_mean": float(ds.T_z_mean), "theta": float(ds.theta),
                   "theta_err": float(ds.theta_err), "theta_model": sol.theta, "gain_ratio": gain / ref,
                   "gain_dev_sigma": dev, "gain_rel_err": rel_err, "plate_iter_per_hit": it_per, "budget_residual_rel": A["budget_residual_rel"]}
    return rec


def case_grazing_hf(level):
    """High frequency, tiny amplitude (f = 2 kHz, a = 20 um, Gamma = 320): many near-tangential
    plate contacts. Sampled 20 times per period: no centre is ever found below the plate."""
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
    ph = Physics(N=100, e_p=0.5, e_w=0.5, f=2000.0, a=2e-5)     # dissipative bed: slow plate contacts
    per = 1.0 / ph.f
    n_samples = 200_000 if level == "full" else 10_000
    st = R.make_state(ph, RunControl(dt_sample=per / 20, seed=9), Diagnostics(profiles=False, budget=True))
    R.advance_samples(st, 20 * 200)                # warm-up: 200 periods
    st.C[:] = 0
    wc = Worst()
    cpu = 0.0
    block = 200
    ke_in = 0.0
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
    cnt = _counts(st)
    it_per = cnt["plate_iter"] / max(cnt["n_plate"], 1)
    rec = Record(case="grazing_hf", group="engine")
    rec.outcome = (f"{cnt['n_plate']} plate hits, {cnt['n_pp']} pair collisions; {it_per:.2f} safe steps per plate "
                   f"hit; min plate gap {wc.min_plate:.3g} m")
    snap, n_cap = engine_plate_health(st)
    # positions: the bed is a few mm high; the clock is rebased every 200 samples (10 periods)
    scale = max(float(np.max(st.pos[:, 2])), ph.a * ph.omega * (block + 2000) / 20 * per)
    rec.judge([CK.check("min centre height above r_p + plate [m]", wc.min_plate, -PLATE_TOL, op=">=",
                        kind="bookkeeping"),
               CK.check("min pair gap / 2 r_p", wc.min_pair, -OVERLAP_TOL, op=">=", kind="bookkeeping"),
               CK.check("non-finite states", int(not wc.finite), 0, op="<=", unit="count", kind="bookkeeping"),
               CK.check("plate_fix", cnt["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
               CK.check("safe steps per plate hit", it_per, 100, op="<="),
               CK.check("plate hits", cnt["n_plate"], 101, op=">=", unit="count"),
               *plate_contact_checks("plate contacts", snap, n_cap, scale)],
              f"f = 2 kHz, a = 20 um (Gamma = {ph.Gamma:.0f}), N = 100, e_p = e_w = 0.5, sampled 20 times per period")
    rec.overlap = wc.text()
    _set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"]
    rec.cpu_s = cpu
    rec.metrics = {"Gamma": ph.Gamma, "n_plate": cnt["n_plate"], "plate_iter_per_hit": it_per, **wc.metrics()}
    return rec


def case_single_static_elastic(level):
    """N = 1, static elastic plate, elastic walls: energy conserved; bounce and wall counts analytic."""
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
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
        dev = _nmax(dev, np.abs(S[:, E.S_ETOT] / e0 - 1).max())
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
    cnt = _counts(st)
    rec = Record(case="single_static_elastic", group="engine")
    d_plate = cnt["n_plate"] - n_plate_exp
    # the counts are exact unless an event falls within round-off of the final time: +-1
    d_wall = cnt["n_wall"] - n_wall_exp
    rec.outcome = (f"{t:.0f} s simulated: {cnt['n_plate']} plate bounces (analytic {n_plate_exp}), "
                   f"{cnt['n_wall']} wall hits (analytic {n_wall_exp})")
    rec.judge([CK.check("max |E/E0 - 1|", dev, 1e-12, op="<="),
               CK.check("plate bounces - analytic", d_plate, 1, unit="count"),
               CK.check("wall hits - analytic", d_wall, 1, unit="count"),
               CK.check("states with an overlap or outside the box", int(not wc.ok()), 0, op="<=", unit="count",
                        kind="bookkeeping"),
               CK.check("guard actions (TC + stick)", cnt["n_guard_tc"] + cnt["n_guard_stick"], 0, op="<=",
                        unit="count")], "N = 1, static elastic plate and walls")
    rec.conservation = f"max |E/E0 - 1| = {_g(dev)}"
    rec.overlap = wc.text()
    _set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"]
    rec.cpu_s = cpu
    rec.metrics = {"energy_dev": dev, "n_plate": cnt["n_plate"], "n_plate_analytic": n_plate_exp,
                   "n_wall": cnt["n_wall"], "n_wall_analytic": n_wall_exp, "sim_time_s": t}
    return rec


def case_single_sine_qin(level):
    """N = 1 on a sine plate, f = 5 kHz, a = 1 um (Gamma = 100): mean energy gain of the first plate
    collision of a particle arriving at speed c = 3.5 a w at a uniformly random plate phase.
    Small-amplitude result: <gain> = 4 <V_b^2> = 2 a^2 w^2, exactly in the limit a -> 0 with a w
    fixed (the collision flux is proportional to c + V_b; <V_b> = <V_b^3> = 0). For c > 3 a w the
    particle leaves faster than the plate can move, so the first collision is also the only one
    until it falls back."""
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
    ph = Physics(N=1, e_p=1.0, e_w=1.0, f=5000.0, a=1e-6)
    aw = ph.a * ph.omega
    c_in = 3.5 * aw
    z0 = ph.r_p + 10 * ph.a
    per = 1.0 / ph.f
    t_hit_max = (z0 - ph.r_p + ph.a) / c_in * 1.01
    n = 100_000 if level == "full" else 20_000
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
    rec.judge([CK.check("trials with other than one plate hit", int(np.count_nonzero(nhits != 1)), 0, op="<=",
                        unit="count"),
               CK.check("non-finite gains", int(np.count_nonzero(~np.isfinite(gains))), 0, op="<=", unit="count"),
               CK.check("mean gain per hit / (2 a^2 w^2) - 1 (small-amplitude result), in standard errors", dev, 4.0)],
              "N = 1, sine plate f = 5 kHz, a = 1 um, arrival at 3.5 a w")
    rec.conservation = "n/a (energy input measured)"
    rec.guards = "n/a"
    rec.cpu_s = cpu
    rec.n_events = int(n * 2)
    rec.metrics = {"gain_ratio": m / ref, "gain_ratio_err": s / ref, "dev_sigma": dev, "trials": n}
    return rec


def column_1d_checks(m):
    """The expectation of column_1d from its measured numbers (the case's metrics)."""
    return [CK.check("N = 10: min pair gap / 2 r_p", m["min_pair_gap"], -OVERLAP_TOL, op=">=", kind="bookkeeping"),
            CK.check("N = 10: min wall gap / r_p (centres inside the walls)", m["min_wall_gap"], -OVERLAP_TOL, op=">=",
                     kind="bookkeeping"),
            CK.check("N = 10: min centre height above r_p + plate [m]", m["min_plate_gap"], -PLATE_TOL, op=">=",
                     unit="m", kind="bookkeeping"),
            CK.check("N = 10: non-finite states or samples", int(not m["state_finite"]), 0, op="<=", unit="count",
                     kind="bookkeeping"),
            CK.check("N = 10: plate_fix", m["plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
            CK.check("N = 10: TC guard actions (1D inelastic collapse: the guard must act)", m["guard_tc"], 1, op=">=",
                     unit="count"),
            CK.check("N = 1 elastic: max |T_xy/T_xy0 - 1|", m["kxy_dev"], 1e-12, op="<="),
            CK.check("N = 1 elastic: wall hits - analytic", m["n_wall_1"] - m["n_wall_1_analytic"], 1, unit="count"),
            CK.check("N = 1 elastic: states with an overlap or outside the walls", int(not m["ok_1"]), 0, op="<=",
                     unit="count", kind="bookkeeping")]


def case_column_1d(level):
    """L = 2 r_p (1 + 1e-3): a near-1D column. N = 10 inelastic (1D inelastic collapse prone) and
    N = 1 elastic (horizontal energy exactly conserved by the walls)."""
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
    r = 1.18e-3
    L = 2 * r * (1 + 1e-3)
    ph = Physics(N=10, r_p=r, L=L, e_p=0.5, e_w=0.5, f=72.648, a=1e-3)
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
    cnt = _counts(st)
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
    c1n = _counts(st1)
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
              f"no hang in {cpu_budget:g} CPU s; L = 2 r_p (1 + 1e-3), N = 10, e_p = e_w = 0.5, driven; N = 1 elastic")
    rec.conservation = f"N=1: max |T_xy/T_xy0 - 1| = {_g(kdev)}"
    rec.overlap = "N=10: " + wc.text() + " | N=1: " + wc1.text()
    _set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"] + c1n["n_events"]
    rec.cpu_s = cpu + c1
    return rec


def case_walls_ew0(level):
    """e_w = 0: the wall kills the normal velocity. Q_w must equal the dilute-gas eq. (12) at the
    measured T_xy only approximately (model), but the bookkeeping must close exactly."""
    from . import theory as T
    from .params import Diagnostics, Physics, RunControl
    ph = Physics(N=20, e_p=0.9, e_w=0.0)
    tw, ts = (10.0, 300.0) if level == "full" else (2.0, 10.0)
    ctrl = RunControl(t_warmup=tw, t_sample=ts, dt_sample=2e-3, seed=8, max_cpu_s=300, progress_s=0)
    ds, c = _simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))
    A = ds.attrs
    fin, bad = _finite_outputs(ds)
    qw_model = float(T.Q_w(float(ds.T_xy_mean), ph.N, ph.L, 0.0))
    qw = float(ds.Q_w)
    # horizontal energy balance (exact in a steady state): pair collisions move Q_z - Q_pp into the
    # horizontal directions, the walls remove Q_w (plate and gravity act on v_z only)
    xy = float(ds.Q_z) - float(ds.Q_pp) - qw
    xy_err = math.sqrt(float(ds.Q_z_err) ** 2 + float(ds.Q_pp_err) ** 2 + float(ds.Q_w_err) ** 2)
    xy_dev = xy / xy_err if xy_err > 0 else math.inf
    sol = T.solve(ph.N, ph.r_p, ph.L, ph.e_p, ph.e_w, "sine", ph.a, ph.f)
    rec = Record(case="walls_ew0", group="engine")
    rec.outcome = (f"theta {float(ds.theta):.4f}+-{float(ds.theta_err):.4f} (model {sol.theta:.4f}); Q_z - Q_pp - Q_w = "
                   f"{xy:+.3g} W ({xy_dev:+.2f} sigma); Q_w {qw:.3g} W = {qw / qw_model:.2f} x eq. (12) at the measured "
                   f"T_xy (a strongly non-Maxwellian v_xy); steady {bool(A['steady_state'])}, stop {A['stop_reason']}"
                   + ("" if fin else f"; NON-FINITE {bad}"))
    # Q_z - Q_pp = Q_w is an accounting identity of a steady state: bookkeeping, not a physics pass;
    # the physics (theta and Q_w against the dilute model) is reported
    rec.judge([CK.check("outputs non-finite", len(bad), 0, op="<=", unit="count", kind="bookkeeping"),
               CK.check("steady, stop_reason t_sample (no particle trapped at a wall)",
                        int(bool(A["steady_state"]) and A["stop_reason"] == "t_sample"), 1, op=">=", unit="count"),
               CK.check("budget residual", A["budget_residual_rel"], 1e-10, kind="bookkeeping"),
               CK.check("Q_w > 0 [W]", qw, 0.0, op=">=", kind="bookkeeping"),
               CK.check("horizontal balance (Q_z - Q_pp - Q_w)/sigma", xy_dev, 4.0, kind="bookkeeping"),
               CK.check("plate_fix", A["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping"),
               CK.check("theta / dilute model", float(ds.theta) / sol.theta, 1.0, op="info"),
               CK.check("Q_w / eq. (12) at the measured T_xy", qw / qw_model, 1.0, op="info")],
              "e_w = 0 (bookkeeping only; the model's accuracy here is reported)")
    rec.conservation = (f"budget residual {_g(A['budget_residual_rel'])}, Q_in vs Q_pp + Q_w "
                        f"{A['budget_imbalance_sigma']:+.2f} sigma, xy balance {xy_dev:+.2f} sigma")
    _set_guards(rec, A["n_guard_tc"], A["n_guard_stick"], A["n_plate_fix"])
    rec.n_events = A["n_events"]
    rec.cpu_s = c
    rec.metrics = {"theta": float(ds.theta), "theta_err": float(ds.theta_err), "theta_model": sol.theta,
                   "Qw_over_eq12": qw / qw_model, "xy_balance_sigma": xy_dev,
                   "budget_residual_rel": A["budget_residual_rel"]}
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
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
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
            worst_bounce = _nmax(worst_bounce, _err(tk, (2 * k + 2) * v / g))
            R.rebase(st, ph)
    cnt = _counts(st)
    rec = Record(case=f"tall_flight_{drive}", group="engine")
    snap, n_cap = engine_plate_health(st)
    checks = [CK.check("apex height / (z0 + v^2/2g) - 1", e_apex, 1e-12, op="<="),
              CK.check("first plate contact time / " + ("2v/g" if drive == "static" else "mpmath root") + " - 1",
                       e_land, 1e-12, op="<="),
              CK.check("|v_z| at t = v/g [m/s]", abs(vz_apex), 1e-12 * v, op="<="),
              CK.check("plate_fix", cnt["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping")]
    if drive == "static":
        checks.append(CK.check(f"{bounces} later bounces: worst time / (2k+2) v/g - 1", worst_bounce, 1e-12, op="<="))
    # largest term of the contact height: the flight's v t (= 2 x the apex height at landing)
    checks += plate_contact_checks("plate contacts", snap, n_cap, 2.0 * apex_exp + ph.a * ph.omega * 2 * t_apex)
    rec.outcome = (f"apex {z_apex:.12g} m (rel err {_g(e_apex)}), |v_z| at apex {_g(abs(vz_apex))} m/s; contact at "
                   f"{t_pred:.15g} s vs {t_land:.15g} s (rel err {_g(e_land)})"
                   + (f"; {bounces} more bounces, worst rel timing err {_g(worst_bounce)}" if drive == "static" else ""))
    rec.judge(checks, "launch at 100 m/s")
    rec.conservation = "n/a"
    _set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"]
    rec.metrics = {"apex_rel_err": e_apex, "land_rel_err": e_land, "vz_apex": vz_apex, "worst_bounce_rel_err": worst_bounce}
    return rec


def tall_flight_walls_run(vx, vz=150.0, f=2000.0, a=1e-3):
    """N = 1 on a sine plate, launched at vz with horizontal speed vx (many side-wall hits per
    flight). Returns the engine counters after the first plate contact."""
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
    ph = Physics(N=1, e_p=1.0, e_w=1.0, drive="sine", f=f, a=a)
    st = R.make_state(ph, RunControl(dt_sample=1.0, seed=1), Diagnostics(profiles=False),
                      pos=np.array([[ph.L / 2, ph.L / 2, ph.r_p + a + 1e-6]]), vel=np.array([[vx, 0.7 * vx, vz]]))
    while st.C[E.C_PLATE] < 3:
        R.advance_samples(st, 1)
        R.rebase(st, ph)
    return _counts(st)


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
    rec.judge([CK.check("plate_fix at 3 plate contacts, 100 m/s sideways", cnt["n_plate_fix"], 0, op="<=", unit="count"),
               CK.check("plate_fix at 3 plate contacts, control without horizontal motion", ctl["n_plate_fix"], 0,
                        op="<=", unit="count")],
              "N = 1, sine plate 2 kHz, launched at 150 m/s")
    _set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = cnt["n_events"] + ctl["n_events"]
    rec.metrics = {"plate_fix": cnt["n_plate_fix"], "plate_fix_control": ctl["n_plate_fix"], "n_wall": cnt["n_wall"]}
    return rec


LONG_ELASTIC_EVENTS = {"quick": 2e6, "full": 1e7}   # why: energy_drift_checks
ENVELOPE_ULPS = 100.0        # |E/E0 - 1| <= 100 eps sqrt(n): a round-off random walk with room to spare
DRIFT_ULPS = 0.01            # drift per event: half an ulp of one of 50 particles' energy


def energy_drift_checks(n_events, dev, dev_max):
    """Energy checks of an elastic run from ``dev`` = E/E0 - 1 sampled at the event counts
    ``n_events`` (increasing, from the first sample) and the largest |E/E0 - 1| seen.

    Round-off makes E/E0 - 1 a random walk in events, of step sigma ~ eps; a systematic error d per
    event adds d n. Drift per event: the final value over n (the maximum-likelihood drift of a
    random walk), with its standard error sigma / sqrt(n), sigma from the increments; it must be
    within DRIFT_ULPS eps. Envelope: max |E/E0 - 1| <= ENVELOPE_ULPS eps sqrt(n). A drift d
    breaks the envelope once n d > 100 eps sqrt(n), i.e. n > (100 eps / d)^2 = 1e6 at d = 0.1 eps:
    LONG_ELASTIC_EVENTS['full'] = 1e7 catches it there by a factor 3 (the 1e8 run of before, by 10)."""
    n = np.asarray(n_events, dtype=float)
    x = np.asarray(dev, dtype=float)
    eps = float(np.finfo(float).eps)
    n_tot = float(n[-1] - n[0]) if n.size > 1 else 0.0
    if n.size > 2 and n_tot > 0:
        sig = float(np.sqrt(np.mean(np.diff(x) ** 2 / np.diff(n))))
        drift, drift_err = float(x[-1] - x[0]) / n_tot, sig / math.sqrt(n_tot)
    else:
        sig, drift, drift_err = math.nan, math.nan, math.nan
    tol = ENVELOPE_ULPS * eps * math.sqrt(max(n_tot, 1.0))
    return [CK.check("energy drift per event / eps", drift / eps, DRIFT_ULPS, err=drift_err / eps),
            CK.check("max |E/E0 - 1| / (eps sqrt(n_events))", dev_max / (eps * math.sqrt(max(n_tot, 1.0))),
                     ENVELOPE_ULPS, op="<="),
            CK.check("round-off step of E/E0 per event / eps", sig / eps, 0, op="info")]


def case_long_elastic(level):
    """Elastic static box, many events: no energy drift, no overlap (run length: energy_drift_checks)."""
    from .params import Diagnostics, Physics, RunControl
    E, R = _engine()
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
        dev = _nmax(dev, float(np.abs(S[:, E.S_ETOT] / e0 - 1).max()))
        devs.append(float(S[-1, E.S_ETOT] / e0 - 1))
        evs.append(int(st.C[E.C_EVENTS]))
        wc.add(state_check(st, ph))
        R.rebase(st, ph)
    cnt = _counts(st)
    n_ev = cnt["n_events"]
    checks = energy_drift_checks(evs, devs, dev)
    checks += [CK.check("min pair gap / 2 r_p", wc.min_pair, -OVERLAP_TOL, op=">=", kind="bookkeeping"),
               CK.check("min wall gap / r_p", wc.min_wall, -OVERLAP_TOL, op=">=", kind="bookkeeping"),
               CK.check("min centre height above r_p + plate [m]", wc.min_plate, -PLATE_TOL, op=">=", unit="m",
                        kind="bookkeeping"),
               CK.check("non-finite states", int(not wc.finite), 0, op="<=", unit="count", kind="bookkeeping"),
               CK.check("guard actions (TC + stick)", cnt["n_guard_tc"] + cnt["n_guard_stick"], 0, op="<=",
                        unit="count"),
               CK.check("plate_fix", cnt["n_plate_fix"], 0, op="<=", unit="count", kind="bookkeeping")]
    rec = Record(case="long_elastic", group="engine")
    rec.outcome = f"{n_ev:.3g} events ({cnt['n_pp']:.3g} pair) in {cpu:.1f} CPU s, {st.now + st.t_offset:.0f} s simulated"
    rec.judge(checks, f"N = 50 elastic spheres in a static box, >= {target:.0e} events")
    rec.conservation = (f"max |E/E0 - 1| = {_g(dev)}; final {_g(devs[-1])}; drift per event "
                        f"{_g(checks[0]['value'])} +- {_g(checks[0]['err'])} eps")
    rec.overlap = wc.text()
    _set_guards(rec, cnt["n_guard_tc"], cnt["n_guard_stick"], cnt["n_plate_fix"])
    rec.n_events = n_ev
    rec.cpu_s = cpu
    rec.metrics = {"energy_dev": dev, "energy_final": devs[-1], "drift_per_event_eps": checks[0]["value"],
                   "drift_err_eps": checks[0]["err"], "step_eps": checks[2]["value"], **wc.metrics()}
    return rec


# =============================================================================================
# theory cases
# =============================================================================================
FG_TOL = 1e-13


def fg_limits_checks(m):
    """The expectation of theory_FG_limits from its measured numbers (the case's metrics)."""
    names = {"G": "G", "F": "F(theta; e_p < 1)", "F1": "F(theta; 1) (-> 0, no cancellation)",
             "h": "h of eq. (11)", "K": "K of eq. (11)"}
    return ([CK.check(f"{label}: worst |x/mpmath - 1|", m[f"worst_{k}"], FG_TOL,
                      op="<=") for k, label in names.items()]
            + [CK.check("|G(0) - 1|", m["G0_err"], 0.0, op="<="),
               CK.check("F(0; e) / ((4 - 2e)/3) - 1, worst of e = 0, 0.5, 1", m["F0_err"], 1e-15, op="<=")])


def case_theory_FG_limits(level):
    """F and G as theta -> 0 (down to the smallest subnormal) and -> 1 (to 1 ulp) against mpmath."""
    from . import theory as T
    import mpmath as mp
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
                fm, gm = T.FG_mp(th, e, dps=dps)
                worst["G"] = _nmax(worst["G"], _err(T.G(th), gm))
                if fm != 0:
                    key = "F1" if e == 1.0 else "F"
                    worst[key] = _nmax(worst[key], _err(T.F(th, e), fm))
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
                        h, K = T.eq11_parts(th)
                    worst["h"] = _nmax(worst["h"], _err(h, hm))
                    worst["K"] = _nmax(worst["K"], _err(K, Km))
        return worst
    with np.errstate(all="ignore"):
        w_main = worst_over(ths0 + ths1)
        w_tiny = worst_over(tiny)
        nan_at = [th for th in tiny if not np.isfinite(float(T.G(th)))]
        g0_err = abs(float(T.G(0.0)) - 1.0)
        f0_err = _nmax(*[_err(T.F(0.0, e), (4 - 2 * e) / 3) for e in (0.0, 0.5, 1.0)])
    rec = Record(case="theory_FG_limits", group="theory")
    rec.metrics = {**{f"worst_{k}": _nmax(w_main[k], w_tiny[k]) for k in w_main},
                   **{f"worst_main_{k}": v for k, v in w_main.items()}, **{f"worst_tiny_{k}": v for k, v in w_tiny.items()},
                   "n_nan_tiny": len(nan_at), "G0_err": g0_err, "F0_err": f0_err}
    rec.outcome = ("theta >= 1e-16 and near 1: worst " + ", ".join(f"{k} {_g(v)}" for k, v in w_main.items())
                   + "; 0 < theta < 1.1e-16: worst " + ", ".join(f"{k} {_g(v)}" for k, v in w_tiny.items())
                   + (f" (G is NaN at theta = {', '.join(f'{x:g}' for x in nan_at)})" if nan_at else ""))
    rec.judge(fg_limits_checks(rec.metrics), "theta in {5e-324 .. 1e-8} and 1 +- {1 ulp .. 1e-9}, e_p in {0, 0.5, 1}, "
              "against mpmath closed forms (>= 60 digits; a non-finite value counts as an infinite error)")
    rec.guards = "n/a"
    return rec


def psi_range_checks(m):
    """The expectation of theory_psi_range from its measured numbers (the case's metrics)."""
    return [CK.check("non-finite psi values", m["n_nonfinite"], 0, op="<=", unit="count"),
            CK.check("psi values outside 0 < psi <= PSI_MAX", m["n_out_of_bounds"], 0, op="<=", unit="count"),
            CK.check("largest |d ln psi / d ln gamma| between grid points (the solver's bound: 2)", m["max_dlnpsi"], 2.0,
                     op="<="),
            CK.check("psi_triangle vs mpmath [f3]: worst |x/ref - 1|", m["tri_vs_mp"], 1e-14, op="<="),
            CK.check("|psi(1e12) - 1|, worse drive", m["psi_1e12_minus_1"], 1e-15, op="<="),
            CK.check("gamma in {0, -1, NaN} without a ValueError", m["n_bad_gamma_accepted"], 0, op="<=", unit="count"),
            CK.check("unknown drive raises a ParameterError naming 'drive'", m["drive_named"], 1, op=">=", unit="count")]


def case_theory_psi_range(level):
    """psi for both drives on gamma in [1e-3, 1e8] (and beyond): finite, bounded, smooth; triangle vs
    mpmath on a 300-point grid; both -> 1 as gamma -> oo; bad gamma is a clear error."""
    from . import theory as T
    g = np.geomspace(1e-3, 1e8, 300 if level == "full" else 40)
    ps, pt = T.psi_sine(g), T.psi_triangle(g)
    ref = np.array([float(T.psi_triangle_mp(x, dps=40)) for x in g])
    e_tri = _nmax(*np.abs(pt / ref - 1))
    both = np.r_[ps, pt]
    n_fin = int(np.count_nonzero(~np.isfinite(both)))
    n_oob = int(np.count_nonzero(~((both > 0) & (both <= T.PSI_MAX))))
    # no jumps: |d ln psi| <= 2 |d ln gamma| between grid points (the bound the solver relies on)
    dlg = np.diff(np.log(g))
    jump = _nmax(np.max(np.abs(np.diff(np.log(ps))) / dlg), np.max(np.abs(np.diff(np.log(pt))) / dlg))
    beyond = {x: (float(T.psi(x, "sine")), float(T.psi(x, "triangle"))) for x in (1e-6, 1e12, 1e300)}
    errs = []
    for bad in (0.0, -1.0, float("nan")):
        try:
            T.psi(bad, "sine")
            errs.append(False)
        except ValueError:
            errs.append(True)
    try:
        T.psi(1.0, "square")
        named = False
    except T.ParameterError as e:
        named = "drive" in str(e)
    rec = Record(case="theory_psi_range", group="theory")
    rec.metrics = {"tri_vs_mp": e_tri, "max_dlnpsi": jump, "n_nonfinite": n_fin, "n_out_of_bounds": n_oob,
                   "psi_1e12_minus_1": _nmax(abs(beyond[1e12][0] - 1), abs(beyond[1e12][1] - 1)),
                   "n_bad_gamma_accepted": errs.count(False), "drive_named": int(named)}
    rec.outcome = (f"{g.size} points: triangle vs mpmath {_g(e_tri)}; largest |d ln psi / d ln gamma| {jump:.3f}; "
                   f"psi(1e-6) = {beyond[1e-6][0]:.3g} (sine), {beyond[1e-6][1]:.6f} (triangle); psi(1e12) - 1 = "
                   f"{beyond[1e12][0] - 1:.1e}, {beyond[1e12][1] - 1:.1e}; bad gamma errors {errs}, drive named {named}")
    rec.judge(psi_range_checks(rec.metrics), f"psi(gamma) of both drives on {g.size} points, 1e-3 <= gamma <= 1e8")
    rec.guards = "n/a"
    return rec


def _mc_plate_gain(gamma, drive, n, rng, ncheck=400):
    """Independent Monte Carlo of the ballistic plate model (no gravity over the stroke, as in
    [f3]): flux-weighted Maxwellian arrivals at a uniformly random time onto z_b(t); every hit is
    elastic in the plate frame; the particle is followed until it can no longer be caught (above
    the plate's reach while moving up). Returns psi estimate = <total gain> / (4 u^2) and its
    standard error. Units: a = 1, w = 1 (period 2 pi)."""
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
    # flux-weighted speeds: p(c) ~ c exp(-c^2 / 2T) -> c = sqrt(-2 T ln U)
    c = np.sqrt(-2 * T_z * np.log(rng.uniform(size=n)))
    # arrival: the particle comes down along z = a + c (t_a - t) ... from above the reach; the time
    # at which it passes z = a is uniform over a period
    t = rng.uniform(0, 2 * math.pi / w, size=n)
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
    return float(psi.mean()), float(psi.std(ddof=1) / math.sqrt(n))


PSI_MC_TOL = 0.01     # |psi_MC/psi - 1|: psi(3) - 1 is 2-3 %, so the unity model fails at every gamma tested
PSI_MC_ERR = 0.25     # the MC is sized for a standard error of PSI_MC_TOL / 4 (a 4 sigma band)


def psi_mc_sample_size(rel_std, tol=PSI_MC_TOL, frac=PSI_MC_ERR, n_min=2000, n_max=2_000_000):
    """Samples for a relative standard error of ``frac`` x ``tol`` given the per-sample relative
    standard deviation ``rel_std`` (from a pilot run)."""
    return int(min(n_max, max(n_min, math.ceil((rel_std / (frac * tol)) ** 2))))


def psi_mc_checks(rows):
    """rows: (drive, gamma, MC mean, MC standard error, psi, n)."""
    return [CK.check(f"{d} gamma={g:g}: psi_MC / psi - 1", m / r - 1, PSI_MC_TOL, err=s / r, note=f"n = {n}")
            for d, g, m, s, r, n in rows]


def case_theory_psi_mc(level):
    """psi from an independent Monte Carlo of the plate model: triangle (checks the MC against the
    exact [f3]) and sine (the MC is the only independent reference for psi_sine)."""
    from . import theory as T
    rng = np.random.default_rng(77)
    n_pilot = 10_000 if level == "full" else 4000
    gammas = (0.3, 1.0, 3.0) if level == "full" else (1.0,)
    rows = []
    for drive in ("triangle", "sine"):
        for gm in gammas:
            ref = float(T.psi(gm, drive))
            _, s0 = _mc_plate_gain(gm, drive, n_pilot, rng)
            n = psi_mc_sample_size(s0 * math.sqrt(n_pilot) / ref)
            m, s = _mc_plate_gain(gm, drive, n, rng)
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
    from . import theory as T
    with mp.workdps(dps):
        e = mp.mpf(e_p)
        if e == 1:
            return mp.mpf(1)

        def f(th):
            Fv, Gv = T.FG_mp(th, e, dps=dps)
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
    return [CK.check("theta: worst |x/mpmath root - 1|", m["worst_theta_rel"], 1e-14, op="<="),
            CK.check("1 - theta: worst |x/mpmath root - 1|", m["worst_delta_rel"], 1e-10, op="<="),
            CK.check("|theta(e_p = 1) - 1|", m["theta1_err"], 0.0, op="<=")]


def case_theory_theta_ep(level):
    from . import theory as T
    rows = []
    worst_th = 0.0
    worst_d = 0.0
    for e in (0.0, 1e-12, 0.5, 1 - 1e-12, 1.0):
        th, res = T.theta_elastic(e)
        ref = _theta11_mp(e)
        eth = _err(th, ref)
        d = T.delta_elastic(e)
        dref = 1 - ref
        ed = _err(d, dref) if dref != 0 else abs(d)
        worst_th = _nmax(worst_th, eth)
        worst_d = _nmax(worst_d, ed)
        rows.append((e, th, eth, ed))
    rec = Record(case="theory_theta_ep", group="theory")
    rec.metrics = {"worst_theta_rel": worst_th, "worst_delta_rel": worst_d, "theta1_err": abs(float(rows[-1][1]) - 1.0)}
    rec.outcome = "; ".join(f"e_p={e:.12g}: theta={t:.15g} (err {_g(a)}, 1-theta err {_g(b)})" for e, t, a, b in rows)
    rec.judge(theta_ep_checks(rec.metrics), "theta(e_p) of eq. (11) at e_p in {0, 1e-12, 0.5, 1-1e-12, 1} against an "
              "mpmath root (60 digits, bisection on F - (1-e_p) G; 1 - theta ~ 2.5e-12 at e_p = 1 - 1e-12)")
    rec.guards = "n/a"
    return rec


def _solve_mp_triangle(N, r_p, L, e_p, e_w, a, f, g, start, dps=40):
    """Eqs. (4), (5) for the triangle drive solved in mpmath (FG_mp, psi_triangle_mp): returns
    (T_xy, T_z) by Newton iteration from ``start`` in log variables."""
    import mpmath as mp
    from . import theory as T
    with mp.workdps(dps):
        N, r_p, L, e_p, e_w, a, f, g = (mp.mpf(x) for x in (N, r_p, L, e_p, e_w, a, f, g))
        u = 4 * a * f
        C = (N * r_p / L) ** 2 * g * mp.sqrt(mp.pi)

        def eqs(lx, lz):
            Txy, Tz = mp.exp(lx), mp.exp(lz)
            th = Txy / Tz
            Fv, Gv = T.FG_mp(th, e_p, dps=dps)
            gam = mp.sqrt(2 * Tz) / u
            ps = T.psi_triangle_mp(gam, dps=dps)
            qin = 2 * N * g * u * u * ps / mp.sqrt(mp.pi * Tz)
            qpp = (1 - e_p ** 2) * C * mp.sqrt(Tz) * Gv
            qw = 4 * (1 - e_w ** 2) * N * Txy ** mp.mpf(1.5) / (L * mp.sqrt(2 * mp.pi))
            qz = (1 + e_p) * C * mp.sqrt(Tz) * Fv
            return [(qin - qpp - qw) / qin, (qin - qz) / qin]
        x = mp.findroot(eqs, (mp.log(start[0]), mp.log(start[1])), tol=mp.mpf(10) ** (-dps + 8))
        return float(mp.exp(x[0])), float(mp.exp(x[1]))


def solver_checks(m):
    """The expectation of theory_solver from its measured numbers (the case's metrics)."""
    return [CK.check("solves not converged or not finite", m["n_failed"], 0, op="<=", unit="count"),
            CK.check("flux residual, worst", m["worst_residual"], 1e-12, op="<="),
            CK.check("triangle (T_xy, T_z) vs an independent mpmath Newton solve, worst |x/ref - 1|", m["worst_vs_mp"],
                     1e-11, op="<="),
            CK.check("e_w = 1: solves whose theta is not eq. (11) exactly", m["n_ew1_not_eq11"], 0, op="<=",
                     unit="count"),
            CK.check("e_w = 1: T_z/u^2 strong vs weak driving, worst |x/ref - 1|", m["worst_scaling_ew1"], 1e-12,
                     op="<="),
            CK.check("e_w = 0, very weak driving: theta vs eq. (11), worst |x/ref - 1|", m["worst_weak_ew0_vs_eq11"],
                     1e-9, op="<="),
            CK.check("e_w = 0, very strong driving: solves with theta >= eq. (11)", m["n_strong_ew0_not_below"], 0,
                     op="<=", unit="count")]


def case_theory_solver(level):
    """The general solver over N = 1 .. 1e6, e_w in {0, 1}, very weak and very strong driving."""
    from . import theory as T
    base = dict(r_p=1.18e-3, L=4.8e-2, e_p=0.9, g=9.81)
    drives = {"weak": (1e-9, 1e-3), "strong": (1e-1, 1e3)}     # (a, f): triangle u = 4e-12 and 400 m/s
    Ns = (1, 1e3, 1e6) if level == "full" else (1, 1e6)
    th11 = T.theta_elastic(base["e_p"])[0]
    worst = {"residual": 0.0, "vs_mp": 0.0, "scaling_ew1": 0.0, "weak_ew0_vs_eq11": 0.0}
    n_failed = n_ew1_not_eq11 = 0
    gam = []
    th_strong_ew0 = []
    for N in Ns:
        for drive in ("triangle", "sine"):
            for e_w in (0.0, 1.0):
                res = {}
                for dname, (a, f) in drives.items():
                    r = T.solve(N, base["r_p"], base["L"], base["e_p"], e_w, drive, a, f)
                    res[dname] = r
                    n_failed += not bool(r.converged and np.isfinite([r.T_xy, r.T_z, r.theta]).all())
                    worst["residual"] = _nmax(worst["residual"], r.residual)
                    gam.append(r.gamma)
                    if drive == "triangle" and (level == "full" or dname == "strong"):
                        txy, tz = _solve_mp_triangle(N, base["r_p"], base["L"], base["e_p"], e_w, a, f, base["g"],
                                                     (r.T_xy, r.T_z))
                        worst["vs_mp"] = _nmax(worst["vs_mp"], _err(r.T_z, tz), _err(r.T_xy, txy))
                uw = T.plate_speed(drive, *drives["weak"])
                us = T.plate_speed(drive, *drives["strong"])
                if e_w == 1.0:
                    # no wall loss: T / u^2 depends on the geometry only, theta = eq. (11) exactly
                    worst["scaling_ew1"] = _nmax(worst["scaling_ew1"],
                                                 _err(res["strong"].T_z / us ** 2, res["weak"].T_z / uw ** 2))
                    n_ew1_not_eq11 += (res["weak"].theta != th11) + (res["strong"].theta != th11)
                else:
                    # Q_w / Q_pp ~ T / (g L): at T ~ u^2 ~ 1e-23 the walls are negligible -> eq. (11)
                    worst["weak_ew0_vs_eq11"] = _nmax(worst["weak_ew0_vs_eq11"], _err(res["weak"].theta, th11))
                    th_strong_ew0.append(res["strong"].theta)
    rec = Record(case="theory_solver", group="theory")
    rec.metrics = {**{f"worst_{k}": v for k, v in worst.items()}, "n_failed": n_failed, "n_ew1_not_eq11": n_ew1_not_eq11,
                   "n_strong_ew0_not_below": sum(not (t < th11) for t in th_strong_ew0)}
    rec.outcome = (f"{n_failed} solves not converged or not finite; worst " + ", ".join(f"{k} {_g(v)}" for k, v in worst.items())
                   + f"; gamma {min(gam):.3g} .. {max(gam):.3g}; e_w = 0 strong-driving theta "
                   + ", ".join(f"{t:.3g}" for t in th_strong_ew0) + f" (eq. 11: {th11:.4f})")
    mp_where = "all" if level == "full" else "strong-driving"
    rec.judge(solver_checks(rec.metrics), f"solve() for N in {{{', '.join(f'{n:g}' for n in Ns)}}}, e_w in {{0, 1}}, "
              f"u = 4e-12 .. 400 m/s, both drives (mpmath reference: {mp_where} triangle solves)")
    rec.guards = "n/a"
    return rec


# =============================================================================================
# bad input
# =============================================================================================
SCRIPTS = Path(__file__).resolve().parents[1]
REPO = SCRIPTS.parent

# (name, CLI override, the name the error must contain)
BAD_CLI = [
    ("restitution", ["--e-p", "1.5"], "e_p"),
    ("radius_vs_box", ["--r-p", "0.02", "--L", "0.02"], "r_p"),
    ("spheres_do_not_fit", ["--boundary", "periodic", "--drive", "static", "--a", "0", "--g", "0", "--N", "100000",
                            "--L", "0.01", "--r-p", "1e-3"], "N"),
    ("negative_amplitude", ["--a", "-1e-3"], "a"),              # as typed (simulate.join_negative_values)
    ("negative_amplitude_eq", ["--a=-1e-3"], "a"),
    ("non_numeric", ["--e-w", "abc"], "e_w"),
    ("unknown_drive", ["--drive", "square"], "drive"),
]


def names_parameter(line, key):
    """True if ``line`` names the parameter ``key`` as 'key' or as its flag --key (not any substring)."""
    import re
    flag = "--" + key.replace("_", "-")
    return bool(re.search(rf"'{re.escape(key)}'|{re.escape(flag)}(?![A-Za-z0-9_-])", line))


def cli_bad_input(override, out, timeout=120):
    """Run scripts/simulate.py with a bad parameter. Returns (exit code, stderr, output exists)."""
    cmd = [sys.executable, str(SCRIPTS / "simulate.py"), "--N", "5", "--t-warmup", "0.01", "--t-sample", "0.02",
           "--progress-s", "0", *override, "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stderr, Path(out).exists()


def bad_cli_checks(code, last_line, key, output_exists, leftovers):
    """The expectation of a cli_* case from what simulate.py did."""
    return [CK.check("exit code - 2 (usage error)", code - 2, 0, unit="count"),
            CK.check(f"last stderr line names '{key}' (or its flag)", int(names_parameter(last_line, key)), 1, op=">=",
                     unit="count"),
            CK.check("output file written", int(bool(output_exists)), 0, op="<=", unit="count"),
            CK.check("files left in the output directory", len(leftovers), 0, op="<=", unit="count")]


def case_bad_cli(level, which):
    name, override, key = next(x for x in BAD_CLI if x[0] == which)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run.nc"
        code, err, exists = cli_bad_input(override, out)
        leftovers = sorted(p.name for p in Path(d).iterdir())
    last = err.strip().splitlines()[-1] if err.strip() else ""
    rec = Record(case=f"cli_{name}", group="input")
    rec.outcome = f"exit {code}; '{last[:140]}'; files written: {leftovers or 'none'}"
    rec.judge(bad_cli_checks(code, last, key, exists, leftovers), f"simulate.py {' '.join(override)}")
    rec.guards = "n/a"
    rec.metrics = {"exit_code": code}
    return rec
def _bad_configs():
    def sc(c):
        return c["scenes"]["fig4"]
    return [
        ("restitution", lambda c: sc(c)["physics"].update(e_p=1.5), "e_p"),
        ("radius_vs_box", lambda c: sc(c)["physics"].update(r_p=3.0e-2), "r_p"),
        ("spheres_do_not_fit", lambda c: (sc(c)["physics"].update(boundary="periodic", drive="static", a=0.0,
                                                                    g=0.0, L=1.0e-2, r_p=1.0e-3),
                                          sc(c).update(grid={"N": [100000]}), sc(c).pop("theory", None)), "N"),
        ("negative_amplitude", lambda c: sc(c)["physics"].update(a=-1.0e-3), "a"),
        ("non_numeric", lambda c: sc(c)["physics"].update(e_w="abc"), "e_w"),
        ("unknown_drive", lambda c: sc(c)["physics"].update(drive="square"), "drive"),
    ]


BAD_CONFIG_NAMES = [n for n, _, _ in _bad_configs()]


def minimal_repo(dst: Path) -> Path:
    """A copy of the workflow (Snakefile, rules, scripts, envs, profiles, tests) in ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "results", ".snakemake")
    for name in ("Snakefile", "config.yaml"):
        shutil.copy2(REPO / name, dst / name)
    for name in ("scripts", "envs", "profiles", "tests", "rules"):
        if (REPO / name).exists():
            shutil.copytree(REPO / name, dst / name, ignore=ignore)
    return dst


def workflow_bad_config(which, repo=None, timeout=300):
    """``snakemake -n`` on a copy of the workflow with one bad value in a one-scene config.
    Returns (exit code, message, files written under results/, job list printed)."""
    import yaml
    name, edit, key = next(x for x in _bad_configs() if x[0] == which)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        r = minimal_repo(d / "repo") if repo is None else Path(repo)
        cfg = yaml.safe_load((REPO / "tests" / "config_test.yaml").read_text())
        cfg["scenes"] = {"fig4": cfg["scenes"]["fig4"]}
        cfg.pop("stability", None)
        edit(cfg)
        (r / "bad.yaml").write_text(yaml.safe_dump(cfg))
        p = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--configfile", "bad.yaml",
                            "--replace-workflow-config"], cwd=r, capture_output=True, text=True, timeout=timeout)
        res = r / "results"
        written = sorted(str(x.relative_to(r)) for x in res.rglob("*") if x.is_file()) if res.exists() else []
        msg = p.stdout + p.stderr
        return p.returncode, msg, written, "Job stats" in msg


def bad_config_checks(code, named_line, key, jobs_listed, written):
    """The expectation of a config_* case from what ``snakemake -n`` did."""
    return [CK.check("snakemake -n succeeded (exit code 0)", int(code == 0), 0, op="<=", unit="count"),
            CK.check(f"a validation message names '{key}'", int(bool(named_line)), 1, op=">=", unit="count"),
            CK.check("job list printed (a job was planned)", int(bool(jobs_listed)), 0, op="<=", unit="count"),
            CK.check("files written under results/", len(written), 0, op="<=", unit="count")]


def case_bad_config(level, which):
    name, _, key = next(x for x in _bad_configs() if x[0] == which)
    code, msg, written, jobs = workflow_bad_config(which)
    lines = [ln.strip() for ln in msg.splitlines()]
    line = next((ln for ln in lines if ln.startswith("On instance") and f"['{key}']" in ln),
                next((ln for ln in lines if "Invalid config" in ln and f"'{key}'" in ln), ""))
    err = next((ln for ln in lines if ln.startswith("ValidationError")), "")
    named = line
    if err and line:
        line = f"{err} — {line}"
    rec = Record(case=f"config_{name}", group="input")
    rec.outcome = f"exit {code}; '{(line or msg.strip().splitlines()[-1])[:160]}'; files written: {written or 'none'}"
    rec.judge(bad_config_checks(code, named, key, jobs, written), f"snakemake -n with {name} in the config")
    rec.guards = "n/a"
    rec.metrics = {"exit_code": code}
    return rec


# =============================================================================================
# the registry, the guarded runner, the summary
# =============================================================================================
def _registry():
    reg = {}

    def add(name, fn, group, wall_quick, wall_full, *args):
        reg[name] = {"fn": fn, "args": args, "group": group, "wall": {"quick": wall_quick, "full": wall_full}}
    for e in (0.3, 0.5):
        add(f"collapse_hcs_ep{e}", case_collapse_hcs, "engine", 120, 900, e)
        add(f"collapse_bed_ep{e}", case_collapse_bed, "engine", 120, 900, e)
    add("no_dissipation", case_no_dissipation, "engine", 120, 300)
    add("weak_shaking", case_weak_shaking, "engine", 60, 300)
    add("weak_shaking_warmup_budget", case_weak_shaking_warmup_budget, "engine", 10, 60)
    add("strong_shaking_G161", case_strong_shaking, "engine", 120, 900, 200.0)
    add("strong_shaking_G1600", case_strong_shaking, "engine", 120, 900, 632.0)
    add("grazing_hf", case_grazing_hf, "engine", 120, 900)
    add("single_static_elastic", case_single_static_elastic, "engine", 60, 300)
    add("single_sine_qin", case_single_sine_qin, "engine", 60, 600)
    add("column_1d", case_column_1d, "engine", 60, 300)
    add("walls_ew0", case_walls_ew0, "engine", 120, 900)
    add("tall_flight_static", case_tall_flight, "engine", 60, 120, "static")
    add("tall_flight_sine", case_tall_flight, "engine", 60, 120, "sine")
    add("tall_flight_walls", case_tall_flight_walls, "engine", 60, 120)
    add("long_elastic", case_long_elastic, "engine", 120, 1800)
    add("theory_FG_limits", case_theory_FG_limits, "theory", 60, 120)
    add("theory_psi_range", case_theory_psi_range, "theory", 60, 300)
    add("theory_psi_mc", case_theory_psi_mc, "theory", 120, 900)
    add("theory_theta_ep", case_theory_theta_ep, "theory", 60, 120)
    add("theory_solver", case_theory_solver, "theory", 120, 600)
    for name, _, _ in BAD_CLI:
        add(f"cli_{name}", case_bad_cli, "input", 120, 120, name)
    for name in BAD_CONFIG_NAMES:
        add(f"config_{name}", case_bad_config, "input", 300, 300, name)
    return reg


CASES = _registry()


def case_names(group=None):
    return [k for k, v in CASES.items() if group is None or v["group"] == group]


def run_case_inline(name, level="quick") -> Record:
    """Run a case in this process (no wall-clock guard); exceptions propagate."""
    if level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
    spec = CASES[name]
    w0, c0 = time.time(), time.process_time()
    rec = spec["fn"](level, *spec["args"])
    rec.case, rec.group, rec.level = name, spec["group"], level
    rec.wall_s = time.time() - w0
    if not math.isfinite(rec.cpu_s):
        rec.cpu_s = time.process_time() - c0
    return rec


def _child(conn, name, level):
    try:
        rec = run_case_inline(name, level)
        conn.send(("ok", rec.as_dict()))
    except BaseException as e:  # noqa: BLE001 - reported as the case's outcome
        import traceback
        conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc()))
    finally:
        conn.close()


def run_case(name, level="quick", wall_s=None, log=None) -> Record:
    """Run a case in a forked child under a wall-clock guard. A case that does not finish in
    ``wall_s`` seconds is killed and reported as a hang; an exception is reported as an error.
    Either way the result is a Record with passed = False, never a hung caller."""
    import multiprocessing as mp
    log = log or (lambda m: None)
    spec = CASES[name]
    wall_s = float(wall_s if wall_s is not None else spec["wall"][level])
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    w0 = time.time()
    p = ctx.Process(target=_child, args=(child, name, level), daemon=True)
    p.start()
    child.close()
    msg = None
    if parent.poll(wall_s):
        try:
            msg = parent.recv()
        except EOFError:
            msg = None
    elapsed = time.time() - w0
    if p.is_alive():
        p.kill()
    p.join(5)
    base = Record(case=name, group=spec["group"], level=level, wall_s=elapsed)
    base.expected = " ".join((spec["fn"].__doc__ or "").split())
    if msg is None:
        if elapsed >= wall_s:
            base.outcome = f"HANG: killed by the wall-clock guard after {elapsed:.0f} s"
        else:
            base.outcome = f"CRASH: the case process died (exit code {p.exitcode})"
        log(base.outcome)
        return base
    if msg[0] == "error":
        base.outcome = f"ERROR: {msg[1]}"
        log(msg[2])
        return base
    d = msg[1]
    rec = Record(**{**d, "metrics": d["metrics"]})
    rec.wall_s = elapsed
    return rec


def records_to_dataset(records):
    """One row per case along dim ``case`` (strings, counts, times, metrics as JSON)."""
    import xarray as xr
    from .io import provenance
    recs = [r if isinstance(r, Record) else Record(**r) for r in records]
    cases = [r.case for r in recs]
    ds = xr.Dataset(coords={"case": ("case", cases)})
    for k in ("group", "expected", "outcome", "conservation", "overlap", "guards", "level"):
        ds[k] = ("case", np.array([getattr(r, k) for r in recs], dtype=object))
    ds["passed"] = ("case", np.array([int(r.passed) for r in recs], dtype=np.int8))
    ds["passed"].attrs.update(units="1", long_name="1 if the case showed its expected behaviour")
    for k, ln in (("n_guard_tc", "TC collapse-guard actions"), ("n_guard_stick", "sticking-guard actions"),
                  ("n_plate_fix", "particles found below the plate (must be 0)"), ("n_events", "events processed")):
        ds[k] = ("case", np.array([getattr(r, k) for r in recs], dtype=np.int64))
        ds[k].attrs.update(units="1", long_name=ln + " (-1: not applicable)")
    for k, ln in (("wall_s", "wall-clock time of the case"), ("cpu_s", "CPU time of the case's event loops")):
        ds[k] = ("case", np.array([r.wall_s if k == "wall_s" else r.cpu_s for r in recs], dtype=float))
        ds[k].attrs.update(units="s", long_name=ln)
    ds["metrics"] = ("case", np.array([json.dumps({k: _json_num(v) for k, v in r.metrics.items()}, sort_keys=True)
                                       for r in recs], dtype=object))
    ds["checks"] = ("case", np.array([json.dumps([{k: _json_num(v) for k, v in c.items()} for c in r.checks])
                                      for r in recs], dtype=object))
    ds.attrs.update(provenance())
    ds.attrs["n_cases"] = len(recs)
    ds.attrs["n_passed"] = int(sum(r.passed for r in recs))
    return ds


def _json_num(v):
    v = _plain(v)
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def dataset_to_records(ds):
    out = []
    for i in range(ds.sizes["case"]):
        row = {k: ds[k].values[i] for k in ds.data_vars}
        out.append(Record(case=str(ds["case"].values[i]), group=str(row["group"]), expected=str(row["expected"]),
                          outcome=str(row["outcome"]), passed=bool(row["passed"]), conservation=str(row["conservation"]),
                          overlap=str(row["overlap"]), guards=str(row["guards"]), n_guard_tc=int(row["n_guard_tc"]),
                          n_guard_stick=int(row["n_guard_stick"]), n_plate_fix=int(row["n_plate_fix"]),
                          n_events=int(row["n_events"]), wall_s=float(row["wall_s"]), cpu_s=float(row["cpu_s"]),
                          level=str(row["level"]), metrics=json.loads(str(row["metrics"])),
                          checks=[_check_back(c) for c in json.loads(str(row.get("checks", "[]")))]))
    return out


def _check_back(c):
    for k in ("value", "tolerance", "err", "reference", "measured"):
        c[k] = float(c[k])          # "nan"/"inf" were written as strings
    return c


def write_case(rec: Record, path):
    from .io import write_netcdf
    return write_netcdf(records_to_dataset([rec]), path)


def combine(paths, out):
    """Concatenate per-case files into the summary (in the given order)."""
    import xarray as xr
    from .io import write_netcdf
    recs = []
    for p in paths:
        with xr.open_dataset(p) as ds:
            recs.extend(dataset_to_records(ds.load()))
    return write_netcdf(records_to_dataset(recs), out)


def _md(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def render_markdown(ds) -> str:
    recs = dataset_to_records(ds)
    n_pass = sum(r.passed for r in recs)
    lines = ["# Numerical stability suite (issue 7)", "",
             f"Generated from `results/stability/summary.nc` by `scripts/render_stability.py` "
             f"(git {ds.attrs.get('git_commit', '?')}, {ds.attrs.get('created', '?')}). "
             f"**{n_pass} of {len(recs)} cases show their expected behaviour.**", "",
             "Each case runs in its own process under a wall-clock guard: a hang is killed and reported, never waited "
             "for. Guard counts: TC = collisions made elastic by the collapse guard (t_c), stick = plate collisions "
             "raised to v_stick, plate_fix = particles found below the plate (must be 0).", ""]
    for group, title in (("engine", "Engine"), ("theory", "Theory"), ("input", "Bad input")):
        rows = [r for r in recs if r.group == group]
        if not rows:
            continue
        lines += [f"## {title}", "",
                  "| case | level | expected behaviour | what happened | result | conservation | overlap | guards | "
                  "time [s] (wall / CPU) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append("| " + " | ".join(_md(x) for x in (
                f"`{r.case}`", r.level, r.expected, r.outcome, "**pass**" if r.passed else "**FAIL**",
                r.conservation, r.overlap, r.guards, f"{r.wall_s:.1f} / {r.cpu_s:.1f}")) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"
