"""Engine: collision rules, event prediction against brute force, conservation, invariants."""
import math
import os
from dataclasses import replace

import numpy as np
import pytest

from granular import engine
from granular import run
from granular.params import Diagnostics, ParameterError, Physics, RunControl, build

rng = np.random.default_rng(12345)


# ---------------------------------------------------------------- collision rules
@pytest.mark.unit
@pytest.mark.parametrize("e", [0.0, 0.3, 0.9, 1.0])
def test_pair_rule_momentum_and_energy(e):
    for _ in range(200):
        pos = np.zeros((2, 3))
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        pos[0] = n * 0.5            # contact at distance 1 (r = 0.5)
        vel = rng.normal(size=(2, 3))
        v0 = vel.copy()
        vn = (v0[0] - v0[1]) @ n
        dE, qz, vir = engine.collide_pair(0, 1, e, pos, vel, 1.0, False)
        assert vir == pytest.approx(-0.5 * 0.5 * (1 + e) * vn)      # |r_ij| = 0.5 here
        assert np.allclose(vel.sum(0), v0.sum(0), rtol=0, atol=1e-14)
        ke0 = 0.5 * (v0 ** 2).sum()
        ke1 = 0.5 * (vel ** 2).sum()
        assert ke0 - ke1 == pytest.approx(0.25 * (1 - e * e) * vn * vn, abs=1e-13)
        assert dE == pytest.approx(0.25 * (1 - e * e) * vn * vn, rel=1e-13, abs=1e-15)
        assert qz == pytest.approx(0.5 * ((v0[:, 2] ** 2).sum() - (vel[:, 2] ** 2).sum()), abs=1e-14)
        # normal relative velocity reversed and scaled by e; tangential part unchanged
        vn1 = (vel[0] - vel[1]) @ n
        assert vn1 == pytest.approx(-e * vn, abs=1e-13)
        t0 = (v0[0] - v0[1]) - vn * n
        t1 = (vel[0] - vel[1]) - vn1 * n
        assert np.allclose(t0, t1, atol=1e-13)


@pytest.mark.unit
def test_pair_rule_periodic_image():
    pos = np.array([[0.02, 0.5, 0.5], [0.98, 0.5, 0.5]])   # touching through the x face (r=0.02)
    vel = np.array([[-1.0, 0, 0], [1.0, 0, 0]])
    engine.collide_pair(0, 1, 1.0, pos, vel, 1.0, True)
    assert vel[0, 0] == pytest.approx(1.0) and vel[1, 0] == pytest.approx(-1.0)


@pytest.mark.unit
def test_wall_and_plate_rules():
    assert engine.collide_wall(-2.0, 0.5) == 1.0
    assert engine.collide_wall(3.0, 0.0) == 0.0
    # plate frame: the relative velocity reverses
    for vz, vb in [(-1.0, 0.3), (-0.2, -0.1), (0.5, 0.7)]:
        v1 = engine.collide_plate(vz, vb, 0.0)
        assert v1 - vb == pytest.approx(-(vz - vb))
    # sticking guard: a separation slower than v_stick is raised to it
    assert engine.collide_plate(0.3 - 1e-9, 0.3, 1e-6) == pytest.approx(0.3 + 1e-6)


# ---------------------------------------------------------------- event prediction
def _P(drive, a=1e-3, f=72.648, r=1.18e-3, g=9.81):
    P = np.zeros(engine.NP)
    I = np.zeros(engine.NI, dtype=np.int64)
    P[engine.P_R], P[engine.P_G], P[engine.P_A], P[engine.P_OMEGA] = r, g, a, 2 * math.pi * f
    I[engine.I_DRIVE] = engine.DRIVE_CODES[drive]
    return P, I


def _plate_z(t, P, I):
    """Independent (vectorised) plate position: a sin(wt), or the symmetric triangle."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    a, w = P[engine.P_A], P[engine.P_OMEGA]
    if I[engine.I_DRIVE] == engine.DRIVE_SINE:
        return a * np.sin(w * t)
    if I[engine.I_DRIVE] == engine.DRIVE_TRIANGLE:
        # triangle wave with z(0) = 0 rising, period 2 pi / w, peak a at a quarter period
        return a * (2.0 / math.pi) * np.arcsin(np.sin(w * t))
    return np.zeros_like(t)


def _h(t, z, vz, t0, P, I):
    s = np.atleast_1d(t) - t0
    zt = z + vz * s - 0.5 * P[engine.P_G] * s * s
    return zt - P[engine.P_R] - _plate_z(t, P, I)


def _brute_first_contact(z, vz, t0, P, I, t_hi, n=400001):
    """First time h < 0 on a fine grid, then bisection: the reference for the plate root."""
    t = np.linspace(t0, t_hi, n)
    h = _h(t, z, vz, t0, P, I)
    k = np.argmax(h[1:] < 0) + 1
    if h[k] >= 0:
        return math.inf
    lo, hi = t[k - 1], t[k]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _h(mid, z, vz, t0, P, I)[0] < 0:
            hi = mid
        else:
            lo = mid
    return hi


@pytest.mark.unit
@pytest.mark.parametrize("drive,f", [("sine", 72.648), ("sine", 30.0), ("sine", 2000.0),
                                     ("triangle", 30.0), ("triangle", 500.0), ("static", 1.0)])
def test_plate_time_against_brute_force(drive, f):
    a = 1e-3 if drive != "static" else 0.0
    P, I = _P(drive, a=a, f=f)
    r = P[engine.P_R]
    for _ in range(40):
        t0 = rng.uniform(0, 1)
        z = r + rng.uniform(1.2 * a, 2e-2)
        vz = rng.uniform(-1, 1)
        if drive == "sine":
            tp, _, _ = engine.plate_time_sine(z, vz, t0, P, engine.MAX_PLATE_ITER)
        else:
            tp = engine.plate_time_lin(z, vz, t0, P, I)
        s_fall = (vz + math.sqrt(vz * vz + 2 * P[engine.P_G] * (z - r + a))) / P[engine.P_G]
        ref = _brute_first_contact(z, vz, t0, P, I, t0 + s_fall + 1e-6)
        assert tp == pytest.approx(ref, abs=1e-9), (z, vz, t0)


def _grazing_state(P, I, t_touch, gap, s):
    """A particle whose parabola touches the sine plate tangentially at t_touch, missing it by
    ``gap`` there (gap < 0: dips below by |gap|). Returns (z, vz, t0) at t0 = t_touch - s."""
    w = P[engine.P_OMEGA]
    a = P[engine.P_A]
    g = P[engine.P_G]
    zb = a * math.sin(w * t_touch)
    vb = a * w * math.cos(w * t_touch)
    z = P[engine.P_R] + zb + gap - vb * s - 0.5 * g * s * s   # run the parabola back by s
    vz = vb + g * s
    return z, vz, t_touch - s


@pytest.mark.unit
@pytest.mark.parametrize("f", [72.648, 500.0, 5000.0])
def test_sine_plate_never_misses_grazing_contacts(f):
    P, I = _P("sine", f=f)
    w = P[engine.P_OMEGA]
    a = P[engine.P_A]
    g = P[engine.P_G]
    per = 2 * math.pi / w
    n_checked = 0
    for _ in range(400):
        # a tangency is a local minimum of the gap only where the plate falls away faster than
        # g: a w^2 sin(w t) > g
        t_touch = rng.uniform(1, 2)
        if a * w * w * math.sin(w * t_touch) <= g * 1.05:
            continue
        s = rng.uniform(0.05, 0.5) * per
        for gap in (-1e-9, -1e-12, 1e-12, 1e-9):
            z, vz, t0 = _grazing_state(P, I, t_touch, gap, s)
            tt = np.linspace(t0, t_touch + 0.5 * per, 40001)
            hh = _h(tt, z, vz, t0, P, I)
            if hh[0] <= 0 or (hh[tt < t_touch - 0.02 * per] <= 1e-8).any():
                continue            # not a clean grazing approach from above
            n_checked += 1
            tp, _, _ = engine.plate_time_sine(z, vz, t0, P, engine.MAX_PLATE_ITER)
            # 1) what it returns is a contact: h ~ 0 there
            assert abs(_h(tp, z, vz, t0, P, I)[0]) < 1e-12
            # 2) no earlier contact: h > 0 on a fine grid before tp
            before = tt[(tt > t0) & (tt < tp)]
            if before.size:
                assert _h(before, z, vz, t0, P, I).min() > -1e-12, (f, gap)
            # 3) a dip below the plate is found near the tangency, never stepped over
            if gap < 0:
                assert tp <= t_touch + 1e-3 * per
    assert n_checked > 20


@pytest.mark.unit
def test_sine_plate_no_redetection_after_bounce():
    P, I = _P("sine", f=2000.0)
    for _ in range(200):
        t = rng.uniform(0, 1)
        zb = engine.plate_z(t, P, I)
        vb = engine.plate_v(t, P, I)
        v_in = vb - rng.uniform(1e-6, 1.0)            # approaching in the plate frame
        v_out = engine.collide_plate(v_in, vb, 1e-6)
        z = zb + P[engine.P_R]
        tp, _, _ = engine.plate_time_sine(z, v_out, t, P, engine.MAX_PLATE_ITER)
        assert tp > t
        assert abs(_h(tp, z, v_out, t, P, I)[0]) < 1e-12
        tt = np.linspace(t, tp, 5001)[1:-1]
        assert _h(tt, z, v_out, t, P, I).min() > -1e-12


@pytest.mark.unit
@pytest.mark.parametrize("t_abs", [10.0, 1e3, 1e5])
def test_sine_plate_root_at_large_times_converges(t_abs):
    """Far from t = 0 a time step can drop below the resolution of t: the search must stop
    there (it once spun to its iteration cap), and still return the contact."""
    P, I = _P("sine")
    for _ in range(50):
        t0 = t_abs + rng.uniform(0, 1)
        z = P[engine.P_R] + rng.uniform(1.5e-3, 2e-2)
        vz = rng.uniform(-1, 1)
        tp, it, capped = engine.plate_time_sine(z, vz, t0, P, engine.MAX_PLATE_ITER)
        assert it < 500 and not capped
        tol = _contact_tol(tp, z, vz, t0, P)
        assert abs(_h(tp, z, vz, t0, P, I)[0]) < tol
        # the tolerance is round-off: a contact time off by 1e-9 m of gap would fail it
        s = tp - t0
        hp = vz - P[engine.P_G] * s - P[engine.P_A] * P[engine.P_OMEGA] * math.cos(P[engine.P_OMEGA] * tp)
        assert abs(_h(tp - 1e-9 / abs(hp), z, vz, t0, P, I)[0]) > tol


def _contact_tol(tp, z, vz, t0, P):
    """Round-off bound on the gap h at a returned sine-plate contact time tp: the search stops at
    h < H_TOL; tp is known to spacing(tp), which moves h by |h'| spacing(tp) with |h'| <= |v_z| +
    a w; the phase w tp is rounded to spacing(w tp), moving the plate by a times that; and the
    parabola is summed to spacing of its largest term. Factor 2 for rounding in both the engine's
    and this test's evaluation of h."""
    a, w, g = P[engine.P_A], P[engine.P_OMEGA], P[engine.P_G]
    s = tp - t0
    return engine.H_TOL + 2.0 * ((abs(vz - g * s) + a * w) * np.spacing(tp) + a * np.spacing(w * tp)
                                 + np.spacing(abs(z) + abs(vz) * s + g * s * s))


@pytest.mark.slow
def test_triangle_plate_turning_points():
    P, I = _P("triangle", f=30.0)
    per = 1 / 30.0
    for k in range(20):
        for ph in (0.25, 0.75):                    # top and bottom turning points
            t_turn = (k + ph) * per
            # a particle released just above the plate just before the turning point
            for vz in (-1e-4, 0.0, 1e-4, -0.5):
                t0 = t_turn - 1e-6
                z = engine.plate_z(t0, P, I) + P[engine.P_R] + 1e-7
                tp = engine.plate_time_lin(z, vz, t0, P, I)
                ref = _brute_first_contact(z, vz, t0, P, I, t0 + 0.2, n=400001)
                assert tp == pytest.approx(ref, abs=2e-9)


@pytest.mark.unit
def test_contact_time_exact_cases():
    """The pair test predict runs for every neighbour (engine.contact_time), on closed forms."""
    ct = engine.contact_time
    assert ct(1.0, 3.0, 0.0, 0.0, -2.0, 0.0, 0.0, 1.0) == 2.0           # head-on: gap 2 at speed 2
    # oblique: |r + u s| = 1 with r = (2, 0.6, 0), u = (-1, 0, 0): s = 2 - sqrt(1 - 0.36) = 1.2
    assert ct(0.0, 2.0, 0.6, 0.0, -1.0, 0.0, 0.0, 1.0) == pytest.approx(1.2, rel=1e-15, abs=0)
    assert ct(0.0, 2.0, 1.0, 0.0, -1.0, 0.0, 0.0, 1.0) == pytest.approx(2.0, rel=1e-15, abs=0)  # tangent
    assert ct(0.0, 2.0, 1.0 + 1e-9, 0.0, -1.0, 0.0, 0.0, 1.0) == math.inf             # misses
    assert ct(0.0, 3.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0) == math.inf                     # separating
    assert ct(0.0, 3.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0) == math.inf                     # r.u = 0
    assert ct(5.0, 1.0 - 1e-12, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0) == 5.0   # overlap by round-off, approaching
    assert ct(5.0, 1.0 - 1e-12, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0) == math.inf   # ... separating
    # a small gap, against the root in 50 digits (mpmath): the smaller root is taken as
    # c / (-b + sqrt(disc)); the cancelling form -b - sqrt(disc) would be off by ~1e-7 here
    # (cc = 1 - sig2 is exact, so nothing else rounds badly)
    mp = pytest.importorskip("mpmath")
    sig2 = 1.0 - 7.654321e-10
    with mp.workdps(50):
        cc = mp.mpf(1) - mp.mpf(sig2)
        ref = cc / (1 + mp.sqrt(1 - cc))
    assert ct(0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, sig2) == pytest.approx(float(ref), rel=1e-12, abs=0)
    assert (1.0 - math.sqrt(1.0 - (1.0 - sig2))) != pytest.approx(float(ref), rel=1e-12, abs=0)    # the test can tell


@pytest.mark.slow
def test_pair_time_against_time_stepping():
    P = np.zeros(engine.NP)
    P[engine.P_R], P[engine.P_G] = 0.5e-3, 9.81
    hits = 0
    for _ in range(300):
        pos = rng.uniform(0, 5e-3, size=(2, 3))
        if np.linalg.norm(pos[0] - pos[1]) <= 1e-3:
            continue
        vel = rng.normal(0, 0.1, size=(2, 3))
        tp = np.array([0.0, rng.uniform(-1e-3, 0)])        # different particle clocks
        t = 0.0
        tc = engine.pair_time(0, 1, t, 0.0, 0.0, 0.0, pos, vel, tp, P)
        ts = np.linspace(0, 0.2, 200001)

        def traj(i, s):
            d = s - tp[i]
            x = pos[i][:, None] + vel[i][:, None] * d
            x[2] -= 0.5 * P[engine.P_G] * d * d
            return x
        dist = np.linalg.norm(traj(0, ts) - traj(1, ts), axis=0)
        k = np.argmax(dist < 1e-3)
        if dist[k] < 1e-3:
            hits += 1
            assert tc == pytest.approx(ts[k], abs=2e-6)
        else:
            assert tc == math.inf or tc > 0.2
    assert hits > 10


# ---------------------------------------------------------------- whole runs
def _state_check(st, ph):
    """Invariants at a sampling time: no overlap beyond round-off, nobody outside the box."""
    engine.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
    p = st.pos
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() > 2 * ph.r_p * (1 - 1e-9)
    assert p[:, 0].min() >= ph.r_p * (1 - 1e-9) and p[:, 0].max() <= ph.L - ph.r_p * (1 - 1e-9)
    assert p[:, 1].min() >= ph.r_p * (1 - 1e-9) and p[:, 1].max() <= ph.L - ph.r_p * (1 - 1e-9)
    zb = np.array([engine.plate_z(st.now, st.P, st.I)])
    assert (p[:, 2] - ph.r_p - zb).min() > -1e-12


@pytest.mark.unit
@pytest.mark.parametrize("drive,e_w", [("sine", 1.0), ("triangle", 0.9)])
def test_invariants_driven(drive, e_w):
    ph = Physics(N=60, drive=drive, e_p=0.8, e_w=e_w, f=50.0)
    st = run.make_state(ph, RunControl(dt_sample=2e-3, seed=3), Diagnostics())
    for _ in range(40):
        run.advance_samples(st, 25)
        _state_check(st, ph)
        run.rebase(st, ph)
    assert st.C[engine.C_PP] > 1000 and st.C[engine.C_PLATE_FIX] == 0


@pytest.mark.slow
def test_elastic_static_energy_conservation_and_isotropy():
    # dilute: scale height T/g ~ 3 cm, solid fraction ~ 0.005 at the bottom
    ph = Physics(N=60, r_p=1e-3, L=3e-2, e_p=1.0, e_w=1.0, drive="static", a=0.0)
    ctrl = RunControl(t_warmup=0.5, t_sample=60.0, dt_sample=2e-3, seed=7, T0=0.3)
    ds = run.simulate(ph, ctrl, Diagnostics(profiles=True, dz=5e-3, z_max=0.15, hist=True, hist_z_lo=0.0,
                                            hist_z_hi=0.05, hist_v_max=3.0, hist_bins=120))
    assert ds.attrs["n_collisions"] > 1e5
    assert ds.attrs["n_guard"] == 0
    e_tot = 60 * 0.3 * 2.5                         # 3/2 T kinetic + T potential per particle
    assert abs(float(ds.dEdt)) * 60.0 / e_tot < 1e-10       # relative drift
    T = [float(ds[k]) for k in ("T_x_mean", "T_y_mean", "T_z_mean")]
    Te = [float(ds[k + "_err"]) for k in ("T_x_mean", "T_y_mean", "T_z_mean")]
    Tm = np.mean(T)
    for x, e in zip(T, Te):
        assert abs(x - Tm) < 4 * e + 1e-12
    # profile flat in T; density barometric n ~ exp(-g z / T) where the gas is dilute
    z = ds.z.values
    ok = (ds.counts.values > 2000) & (z > 5e-3)
    assert ok.sum() > 5
    Tz = ds.T_z.values[ok]
    assert np.all(np.abs(Tz - Tm) < 5 * ds.T_z_err.values[ok] + 0.02 * Tm)
    slope = np.polyfit(z[ok], np.log(ds.n.values[ok]), 1, w=1 / (ds.n_err.values[ok] / ds.n.values[ok]))[0]
    assert slope == pytest.approx(-ph.g / Tm, rel=0.05)
    # the layer's velocity histograms are normalised Maxwellians of variance T (m = 1)
    v = ds.v.values
    dv = v[1] - v[0]
    assert ds.attrs["hist_outside"] == 0
    for name in ("hist_v_x", "hist_v_y", "hist_v_z"):
        p = ds[name].values
        assert p.sum() * dv == pytest.approx(1.0, abs=1e-12)
        m2 = (p * v ** 2).sum() * dv
        m4 = (p * v ** 4).sum() * dv
        assert m2 == pytest.approx(Tm, rel=0.03)
        assert m4 / m2 ** 2 == pytest.approx(3.0, abs=0.15)       # Gaussian kurtosis


@pytest.mark.unit
def test_elastic_energy_drift_series():
    ph = Physics(N=50, r_p=1e-3, L=1.5e-2, e_p=1.0, e_w=1.0, drive="static", a=0.0)
    st = run.make_state(ph, RunControl(dt_sample=1e-2, seed=11, T0=0.05), Diagnostics(profiles=False))
    S, _, _, _ = run.advance_samples(st, 2000)
    etot = S[:, engine.S_ETOT]
    assert st.C[engine.C_PP] + st.C[engine.C_WALL] + st.C[engine.C_PLATE] > 1e5
    assert np.abs(etot / etot[0] - 1).max() < 1e-10


@pytest.mark.slow
def test_budget_closes_in_driven_steady_state():
    ph = Physics(N=50, e_p=0.9, e_w=0.9)
    ctrl = RunControl(t_warmup=10, t_sample=60, dt_sample=2e-3, seed=5)
    ds = run.simulate(ph, ctrl, Diagnostics(profiles=False))
    # exact bookkeeping: gains - losses = change of total energy, to round-off
    assert abs(ds.attrs["budget_residual_rel"]) < 1e-10
    # steady state: Q_in = Q_pp + Q_w within errors
    assert abs(ds.attrs["budget_imbalance_sigma"]) < 4
    assert float(ds.Q_in) > 0 and float(ds.Q_w) > 0 and float(ds.Q_pp) > 0


@pytest.mark.unit
def test_determinism_same_seed_same_output():
    ph = Physics(N=30)
    ctrl = RunControl(t_warmup=1, t_sample=3, dt_sample=1e-3, seed=99)
    a = run.simulate(ph, ctrl, Diagnostics(hist=True))
    b = run.simulate(ph, ctrl, Diagnostics(hist=True))
    for k in a.data_vars:
        if not k.startswith("trace_cpu"):
            np.testing.assert_array_equal(a[k].values, b[k].values, err_msg=k)
    assert a.attrs["n_events"] == b.attrs["n_events"]
    c = run.simulate(ph, RunControl(t_warmup=1, t_sample=3, dt_sample=1e-3, seed=100), Diagnostics())
    assert float(c.theta) != float(a.theta)


@pytest.mark.unit
def test_automatic_cells_one_column_small_box_about_occupancy_per_column_large_box():
    import math
    def columns(**kw):
        ph = Physics(**kw)
        st = run.make_state(ph, RunControl(dt_sample=1e-3, seed=1), Diagnostics(profiles=False))
        return int(st.I[engine.I_NCX])
    big = dict(drive="triangle", f=30.0, L=4.8e-2, e_p=0.95, e_w=0.95)
    assert columns(N=50) == columns(N=100, **big) == 1
    for N in (140, 200, 500):
        assert columns(N=N, **big) == round(math.sqrt(N / run.COLUMN_OCCUPANCY)), N
    assert columns(N=5000, **big) == 20                  # never below one diameter (L / 2 r_p = 20.3)
    assert columns(N=1000, r_p=0.5, L=20.5, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=0.0,
                   boundary="periodic") == 20             # periodic: one diameter


@pytest.mark.unit
def test_relayout_mid_run_does_not_change_trajectories():
    """Re-layering a one-column box mid-run (run.relayout) and re-scheduling every event: the
    next 300 collisions are those without it (which particles, and when to round-off; the codes
    drift apart at 1e-11 by then, as the particle that finds a pair first changes)."""
    ph = Physics(N=80, e_p=0.9)
    seqs, crossings = [], []
    for wz in (None, ph.L / 4, ph.L / 9):
        st = run.make_state(ph, RunControl(dt_sample=1e-4, seed=4), Diagnostics(profiles=False))
        run.advance_samples(st, 10)
        if wz:
            run.relayout(st, wz)
            assert st.P[engine.P_WZ] == wz and st.cell_head.size == st.I[engine.I_NCZ] > 2
            _assert_layers_and_crossings(st)
        c0 = st.C[engine.C_CELL]
        seqs.append(_engine_event_sequence(st, 300))
        crossings.append(st.C[engine.C_CELL] - c0)
    with pytest.raises(ValueError, match="a diameter"):
        run.relayout(st, 1.9 * ph.r_p)
    assert crossings[2] > 3 * crossings[0] and sum(e[0] == "pair" for e in seqs[0]) > 100
    for seq in seqs[1:]:
        for n, (e, b) in enumerate(zip(seq, seqs[0])):
            assert e[:2] == b[:2] and e[2] == pytest.approx(b[2], rel=1e-9), f"event {n}: {e} vs {b}"


def _assert_layers_and_crossings(st):
    """Each particle of a one-column box is in the layer of its height, and its scheduled crossing
    is when its parabola first leaves that layer (brute force)."""
    t, g, wz, zb, ncz = st.now, st.P[engine.P_G], st.P[engine.P_WZ], st.P[engine.P_ZBASE], int(st.I[engine.I_NCZ])
    for i in range(st.N):
        dt = t - st.tp[i]
        z = st.pos[i, 2] + st.vel[i, 2] * dt - 0.5 * g * dt * dt
        vz = st.vel[i, 2] - g * dt
        c = int(st.cell_of[i])
        assert c == min(int((z - zb) // wz), ncz - 1), i
        lo, hi, want = zb + c * wz, zb + (c + 1) * wz, math.inf
        if c < ncz - 1 and vz > 0 and vz * vz >= 2 * g * (hi - z):
            want = (vz - math.sqrt(vz * vz - 2 * g * (hi - z))) / g
        if c > 0 and want == math.inf:
            want = (vz + math.sqrt(vz * vz + 2 * g * (z - lo))) / g
        assert st.cross_t[i] - t == pytest.approx(want, rel=1e-9, abs=1e-15), i


def _layer_snapshots(rng, N, h, n=5):
    """n snapshots (heights, v_z) of N particles in an exponential atmosphere of scale height h."""
    return [(rng.exponential(h, N), rng.normal(0.0, 0.5, N)) for _ in range(n)]


@pytest.mark.unit
def test_layer_cost_counts_the_particles_a_scan_and_a_crossing_test():
    """layer_cost's scan sizes against a brute-force count of the particles in the 3 layers
    around each particle (and in the 2 next to it), with the top layer holding all above."""
    rng = np.random.default_rng(3)
    snaps = _layer_snapshots(rng, 60, 0.01, 3)
    wz, ncz = 0.004, 6
    s3 = s1 = cross = 0.0
    for zr, vr in snaps:
        c = np.minimum((zr // wz).astype(int), ncz - 1)
        d = np.abs(c[:, None] - c[None, :])
        s3 += ((d <= 1).sum(1) - 1).mean() / 3
        s1 += 0.5 * (d == 1).sum(1).mean() / 3
        cross += np.abs(vr[c < ncz - 1]).sum() / wz / 3
    for rates, want in (((1.0, 0.0, 0.0), run.LAYER_FIXED_COST + run.LAYER_EVENT_COST),
                        ((0.0, 1.0, 0.0), s3), ((0.0, 0.0, 1.0), run.LAYER_EVENT_COST)):
        assert run.layer_cost(snaps, wz, ncz, rates) == pytest.approx(want + cross * (run.LAYER_EVENT_COST + s1), rel=1e-12)


@pytest.mark.unit
def test_layer_height_splits_only_a_crowded_column():
    """A column with few particles per layer keeps the box's width as its layer height; a
    crowded one is split (denser: not taller layers), never below a diameter, and never for a
    modelled gain below LAYER_MIN_GAIN."""
    rng = np.random.default_rng(5)
    L, d = 0.02265, 2.36e-3
    rates = lambda N: (100.0 * N, 150.0 * N, 50.0 * N)     # noqa: E731 (per unit time)
    heights = []
    for N in (10, 50, 100, 200, 400):
        wz, gain = run.layer_height(_layer_snapshots(rng, N, 0.02), L, 14, d, rates(N))
        assert wz >= d and (wz == L) == (gain == 1.0)
        assert gain == 1.0 or gain >= run.LAYER_MIN_GAIN
        heights.append(wz)
    assert heights[0] == L and heights[-1] < L / 2
    assert all(b <= a for a, b in zip(heights, heights[1:])), heights
    assert run.layer_height(_layer_snapshots(rng, 400, 0.002), L, 14, d, rates(400))[0] >= d


@pytest.mark.slow
def test_simulate_splits_the_crowded_column_of_the_fig3_inset():
    """The one-column N = 100 box of the Fig. 3 inset is re-layered after the warm-up, Fig. 1a's
    N = 50 box is not (measured, interleaved: 1.28 and 0.99 times as fast with layers of a
    quarter of the width); a cell width given by the user is kept."""
    ctrl = RunControl(t_warmup=10.0, t_sample=2.0, target_rel_err=0.0, seed=2)
    got = {}
    for N, cw in ((100, 0.0), (50, 0.0), (100, 0.02265)):
        ds = run.simulate(Physics(N=N), replace(ctrl, cell_width=cw), Diagnostics(profiles=False))
        got[N, cw] = (ds.attrs["cell_height_m"], ds.attrs["cell_layer_gain_modelled"], ds.attrs["cells"])
    assert got[100, 0.0][0] < 0.02265 / 2 and got[100, 0.0][1] >= run.LAYER_MIN_GAIN
    assert got[100, 0.0][2].startswith("1x1x")
    assert got[50, 0.0][:2] == (0.02265, 1.0)
    assert got[100, 0.02265][:2] == (0.02265, 1.0)


@pytest.mark.slow
def test_bench_layers_measures_and_models_the_recut_column(tmp_path):
    """bench_layers on the Fig. 3 inset's N = 100 box (a smoke run, not a measurement): each
    height gets a rate and a modelled speed-up (1 for the box's width, the reference), the re-cut
    layers more crossings; the first split must be the reference."""
    import json
    import bench_layers
    from granular import run
    key = "sine/N100_rp1.18e-3_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81"
    out = tmp_path / "layers.json"
    assert bench_layers.main(["--runs", key, "--splits", "1", "4", "--turns", "2", "--chunk-s", "0.5",
                              "--out", str(out)]) == 0
    r = json.loads(out.read_text())[key]
    assert r["1"]["modelled"] == 1.0 and r["1"]["speedup"] == 1.0
    assert r["4"]["height_m"] == pytest.approx(r["1"]["height_m"] / 4)
    assert r["4"]["crossings_per_collision"] > 2 * r["1"]["crossings_per_collision"]
    assert r["4"]["modelled"] > run.LAYER_MIN_GAIN
    with pytest.raises(SystemExit):
        bench_layers.main(["--runs", key, "--splits", "2", "4"])


@pytest.mark.unit
def test_cell_layout_does_not_change_trajectories():
    """Cells are bookkeeping only: over a short time, trajectories agree to round-off."""
    ph = Physics(N=80, e_p=0.9)
    out = []
    for w in (2.4e-3, 8e-3, ph.L):
        st = run.make_state(ph, RunControl(dt_sample=1e-4, seed=4, cell_width=w), Diagnostics(profiles=False))
        run.advance_samples(st, 20)
        engine.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
        out.append((st.pos.copy(), int(st.C[engine.C_PP])))
    assert out[0][1] > 20
    for p, n in out[1:]:
        assert n == out[0][1]
        np.testing.assert_allclose(p, out[0][0], atol=1e-9)


@pytest.mark.unit
@pytest.mark.parametrize("bad,name", [
    (dict(e_p=1.2), "e_p"), (dict(e_w=-0.1), "e_w"), (dict(r_p=0.02), "r_p"), (dict(a=-1e-3), "a"),
    (dict(f=0.0), "f"), (dict(N=0), "N"), (dict(drive="square"), "drive"), (dict(N="many"), "N"),
    (dict(L=0.01, r_p=0.001, N=10**6, boundary="periodic", g=0.0, drive="static", a=0.0), "N"),
])
def test_bad_input_names_the_parameter(bad, name):
    with pytest.raises(ParameterError) as exc:
        build(bad, {}, {})
    assert exc.value.name == name and name in str(exc.value)


@pytest.mark.unit
def test_unknown_key_rejected():
    with pytest.raises(ParameterError) as exc:
        build({"e_pp": 0.9}, {}, {})
    assert exc.value.name == "e_pp"


@pytest.mark.unit
def test_periodic_elastic_gas_conserves_energy_and_momentum():
    N, r, phi = 500, 0.5, 0.2
    L = (N * (4 / 3) * math.pi * r ** 3 / phi) ** (1 / 3)
    ph = Physics(N=N, r_p=r, L=L, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")
    st = run.make_state(ph, RunControl(dt_sample=0.05, seed=2, T0=1.0), Diagnostics(profiles=False))
    p0 = st.vel.sum(axis=0).copy()
    S, _, _, _ = run.advance_samples(st, 1000)
    assert st.C[engine.C_PP] > 5e4
    assert np.abs(S[:, engine.S_ETOT] / S[0, engine.S_ETOT] - 1).max() < 1e-12
    assert np.abs(st.vel.sum(axis=0) - p0).max() < 1e-10
    # no overlaps, with minimum images
    engine.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
    d = st.pos[:, None, :] - st.pos[None, :, :]
    d -= L * np.round(d / L)
    dist = np.linalg.norm(d, axis=2)
    np.fill_diagonal(dist, np.inf)
    assert dist.min() > 2 * r * (1 - 1e-9)


@pytest.mark.slow
def test_jit_cache_two_processes_at_once(tmp_path):
    """Two fresh processes compiling into one empty cache at the same time both succeed and
    agree bit for bit; a third then loads the warm cache."""
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    cmd = [sys.executable, str(root / "scripts" / "simulate.py"), "--N", "10", "--t-warmup", "0.1",
           "--t-sample", "0.3", "--seed", "1", "--progress-s", "0"]
    procs = [subprocess.Popen(cmd + ["--out", str(tmp_path / f"r{k}.nc")], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for k in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err.decode()[-2000:]
    import xarray as xr
    a = xr.open_dataset(tmp_path / "r0.nc")
    b = xr.open_dataset(tmp_path / "r1.nc")
    assert float(a.theta) == float(b.theta) and a.attrs["n_events"] == b.attrs["n_events"]
    assert any((tmp_path / "cache").rglob("*.nbi"))


@pytest.mark.unit
def test_cli_takes_negative_numbers_as_values(capsys):
    """'--a -1e-3' reaches the validation (which names a), as '--a=-1e-3' does; argparse alone
    would read -1e-3 as an unknown option."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import simulate
    assert simulate.join_negative_values(["--a", "-1e-3", "--g", "-2", "--drive", "sine", "--x=-1"]) == [
        "--a=-1e-3", "--g=-2", "--drive", "sine", "--x=-1"]
    assert simulate.join_negative_values(["--a", "1e-3", "--out", "-"]) == ["--a", "1e-3", "--out", "-"]
    for argv in (["--a", "-1e-3"], ["--a=-1e-3"]):
        assert simulate.main(argv + ["--out", "never.nc"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: invalid parameter 'a'"), err


@pytest.mark.unit
def test_tournament_tree_matches_argmin():
    """The 8-ary tree's root is always the earliest slot, ties going to the lowest slot (as the
    binary tree it replaced: the event order, and so every trajectory, is unchanged). Integer
    times make ties common; inf marks empty slots."""
    for M in (8, 64, 512, 4096):
        n = max(2, M - 5)                       # the padding slots stay inf
        ev_t = np.full(M, np.inf)
        ev_t[:n] = rng.integers(0, 20, n).astype(float)
        tree = np.zeros(engine.tree_size(M), dtype=np.int32)
        tree_t = np.zeros(engine.tree_size(M))
        engine.tree_build(ev_t, tree, tree_t, M)
        assert tree[1] == int(np.argmin(ev_t))
        for _ in range(3000):
            s = int(rng.integers(0, n))
            ev_t[s] = float(rng.integers(0, 20)) if rng.uniform() < 0.9 else np.inf
            engine.tree_update(s, ev_t, tree, tree_t, M)
            assert tree[1] == int(np.argmin(ev_t)) and tree_t[1] == ev_t.min()


@pytest.mark.unit
def test_tree_set_leaves_the_tree_a_rebuild_would():
    """tree_set (tree_lower's walk when a slot's time falls or stays, tree_update's matches when
    it rises) keeps every node as a fresh build from the same times would: the same winners, ties
    to the lowest slot, so the event order is unchanged."""
    for M in (64, 4096, 32768):
        n = M - 3
        ev_t = np.full(M, np.inf)
        ev_t[:n] = rng.integers(0, 50, n).astype(float)
        tree = np.zeros(engine.tree_size(M), dtype=np.int32)
        tree_t = np.zeros(engine.tree_size(M))
        engine.tree_build(ev_t, tree, tree_t, M)
        for k in range(4000):
            s = int(rng.integers(0, n))
            ts = float(rng.integers(0, 50)) if rng.uniform() < 0.9 else np.inf
            engine.tree_set(s, ts, ev_t, tree, tree_t, M)
            assert tree[1] == int(np.argmin(ev_t)) and tree_t[1] == ev_t.min()
        ref, ref_t = np.zeros_like(tree), np.zeros_like(tree_t)
        engine.tree_build(ev_t, ref, ref_t, M)
        assert np.array_equal(tree, ref) and np.array_equal(tree_t, ref_t)


def _crossing_reference(t, x, y, z, vx, vy, vz, cx, cy, cz, wx, wz, zbase, g, ncx, ncz, periodic):
    """crossing_time as it was written with branches (before face_time), in Python."""
    best, face = math.inf, -1
    for (p, v, c, f) in ((x, vx, cx, 0), (y, vy, cy, 2)):
        if v > 0.0 and (periodic or c < ncx - 1):
            tt = t + max(((c + 1) * wx - p) / v, 0.0)
            if tt < best:
                best, face = tt, f + 1
        elif v < 0.0 and (periodic or c > 0):
            tt = t + max((c * wx - p) / v, 0.0)
            if tt < best:
                best, face = tt, f
    zlo = zbase + cz * wz
    if periodic or cz < ncz - 1:
        tt = t + engine.rise_time(max(zlo + wz - z, 0.0), vz, g)
        if tt < best:
            best, face = tt, 5
    if periodic:
        if vz < 0.0:
            tt = t + max((zlo - z) / vz, 0.0)
            if tt < best:
                best, face = tt, 4
    elif cz > 0:
        tt = t + engine.fall_time(z - zlo, vz, g)
        if tt < best:
            best, face = tt, 4
    return best, face


@pytest.mark.unit
def test_crossing_time_bit_identical_to_branches():
    """crossing_time (selects and arithmetic) gives the very bits, and the face, of the branchy
    formulas it replaced: periodic or walled, with or without gravity, zero velocities, ties,
    particles on a face."""
    for _ in range(20000):
        periodic = bool(rng.uniform() < 0.5)
        g = 0.0 if periodic or rng.uniform() < 0.3 else 9.81
        ncx, ncz = int(rng.integers(3, 8)), int(rng.integers(3, 8))
        wx = float(rng.uniform(0.5, 2.0))
        wz = wx if periodic else float(rng.uniform(0.5, 2.0))
        zbase = 0.0 if periodic else -float(rng.uniform(0, 1e-3))
        cx, cy, cz = int(rng.integers(0, ncx)), int(rng.integers(0, ncx)), int(rng.integers(0, ncz))
        u = rng.uniform(size=3)
        u[rng.uniform(size=3) < 0.1] = 0.0                     # on the lower face
        x, y = (cx + u[0]) * wx, (cy + u[1]) * wx
        z = zbase + (cz + u[2]) * wz
        v = rng.normal(size=3)
        v[rng.uniform(size=3) < 0.15] = 0.0
        if rng.uniform() < 0.1:                                # equal times in y and z
            v[2] = v[1]
        if rng.uniform() < 0.1:                                # equal times in x and y
            cy, y, v[1] = cx, x, v[0]
        t = float(rng.uniform(0, 100))
        args = (t, x, y, z, v[0], v[1], v[2], cx, cy, cz, wx, wz, zbase, g, ncx, ncz, periodic)
        got = engine.crossing_time(*args)
        want = _crossing_reference(*args)
        assert got[1] == want[1] and np.float64(got[0]).tobytes() == np.float64(want[0]).tobytes(), args


@pytest.mark.unit
def test_run_events_refuses_fields_outside_the_records():
    """run_events indexes every per-slot field from pos's records (engine.record_view): a field
    that is not the view make_state gives (here tp of other records: the same array type, so no
    new compilation) is refused, not misread."""
    st = run.make_state(Physics(N=20), RunControl(dt_sample=1e-3, seed=1), Diagnostics())
    a = list(st.arrays())
    a[2] = run.particle_records(a[2].shape[0])["tp"]
    S, prof, hist = run._buffers(st, 1, None, None, None)
    with pytest.raises(ValueError, match="views of one RECORD array"):
        engine.run_events(1, *a, S, st.acc, prof, hist, 10)


@pytest.mark.unit
def test_argmin8_is_first_minimum():
    for _ in range(2000):
        a = rng.integers(0, 4, 16).astype(float)
        g = int(rng.integers(0, 9))
        c, m = engine.argmin8(a, g)
        assert c == int(np.argmin(a[g:g + 8])) and m == a[g:g + 8].min()


@pytest.mark.unit
def test_cell_coords_inverts_cell_index():
    """cell_coords' float divisions floor exactly: every cell of small grids, the last cells
    of large ones (where (c + 0.5) / n is closest to rounding up)."""
    for ncx, ncz in ((1, 7), (3, 3), (5, 2), (55, 55), (1414, 2), (2000, 1000)):
        I = np.zeros(engine.NI, dtype=np.int64)
        I[engine.I_NCX] = ncx
        n = ncx * ncx * ncz
        cells = range(n) if n < 50000 else list(range(50000)) + list(range(n - 50000, n))
        for c in cells:
            cx, cy, cz = engine.cell_coords(c, ncx)
            assert 0 <= cx < ncx and 0 <= cy < ncx and 0 <= cz < ncz
            assert engine.cell_index(cx, cy, cz, I) == c


@pytest.mark.unit
def test_layer_mask_picks_the_cells_beyond_the_face():
    """LAYER_MASK (predict's bit (a * 4 + b) * 4 + q for offsets (dz, dy, dx) = (a, b, q) - 1):
    all 27 cells for face -1, else the 9 with the offset +-1 along the face's axis."""
    for f in range(-1, 6):
        want = set()
        for a in range(3):
            for b in range(3):
                for q in range(3):
                    d = (q - 1, b - 1, a - 1)           # (dx, dy, dz)
                    if f < 0 or d[f // 2] == (1 if f % 2 else -1):
                        want.add((a * 4 + b) * 4 + q)
        m = int(engine.LAYER_MASK[f + 1])
        assert {k for k in range(64) if m >> k & 1} == want


@pytest.mark.unit
def test_kernels_compiled_without_reference_counting():
    """Numba's reference counting (atomic incref/decref of array arguments) once took 57 % of the
    event loop's CPU time (engine.kernel): every jitted engine function is compiled without it,
    and the work arrays the loop needs are allocated outside (predict_scratch, not jitted)."""
    from numba.core.registry import CPUDispatcher
    jitted = {name: f for name, f in vars(engine).items() if isinstance(f, CPUDispatcher)}
    assert {"run_events", "predict_all", "predict", "tree_update"} < set(jitted) and len(jitted) > 20
    for name, f in jitted.items():
        assert f.targetoptions.get("_nrt", True) is False, name
    assert "predict_scratch" not in jitted


def _check_cells(st):
    """Every particle is in the list of its cell, and only there; a cell's bit is set exactly
    when its list is non-empty; the records are 64-byte aligned views of one buffer."""
    members = {}
    for c in np.flatnonzero(st.cell_head >= 0):
        j, prev = int(st.cell_head[c]), -1
        while j >= 0:
            assert st.cell_of[j] == c and st.cell_prev[j] == prev
            members[j] = c
            prev, j = j, int(st.cell_next[j])
    assert sorted(members) == list(range(st.N))
    bits = np.unpackbits(st.cell_occ.view(np.uint8), bitorder="little")[:st.cell_head.size]
    assert np.array_equal(bits.astype(bool), st.cell_head >= 0)
    assert st.pos.ctypes.data % 64 == 0 and st.pos.base is st.vel.base is st.ncoll.base


@pytest.mark.unit
def test_cell_lists_and_occupancy_stay_consistent():
    for ph, ctrl in (
            (Physics(N=2000, r_p=0.5, L=30.0, e_p=0.95, drive="static", a=0.0, g=0.0, boundary="periodic"),
             RunControl(dt_sample=0.05, seed=3, T0=1.0)),
            (Physics(N=300, L=0.03), RunControl(dt_sample=1e-3, seed=3))):
        st = run.make_state(ph, ctrl, Diagnostics(profiles=False, budget=False))
        _check_cells(st)
        run.advance_samples(st, 20)
        assert st.C[engine.C_CELL] > 1000
        _check_cells(st)


@pytest.mark.unit
def test_undamped_driven_gas_is_reported_as_no_steady_state():
    """e_p = e_w = 1 on a vibrating plate: energy grows without bound. The run must say so."""
    ph = Physics(N=20, e_p=1.0, e_w=1.0, f=72.648)
    ds = run.simulate(ph, RunControl(t_warmup=1.0, t_sample=2000.0, dt_sample=1e-2, seed=1, max_cpu_s=60),
                      Diagnostics(profiles=False))
    assert ds.attrs["stop_reason"] == "no_steady_state"
    assert not ds.attrs["steady_state"]


@pytest.mark.unit
def test_dissipative_steady_state_is_not_flagged_as_runaway():
    ph = Physics(N=50, e_p=0.9, e_w=1.0)
    ds = run.simulate(ph, RunControl(t_warmup=10.0, t_sample=100.0, dt_sample=2e-3, seed=2),
                      Diagnostics(profiles=False))
    assert ds.attrs["stop_reason"] == "t_sample" and ds.attrs["steady_state"]


@pytest.mark.unit
def test_bench_comparison_workloads_and_table():
    """bench_engine --against: the Fig. 4 workload is config.yaml's fig4 physics at N = 200, and the
    table has a row per workload with both rates, the ratio and whether the counts matched."""
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "scripts"))
    import yaml

    import bench_engine
    w = bench_engine.compare_workloads(False, root / "config.yaml")
    fig4 = yaml.safe_load(open(root / "config.yaml"))["scenes"]["fig4"]["physics"]
    assert w["fig4 N=200"]["physics"] == {**fig4, "N": 200}
    Physics(**w["fig4 N=200"]["physics"])                     # a valid scene
    assert {x["N"] for x in w.values() if x["kind"] == "periodic"} == {32000}
    side = {"collisions_per_s": 2.0e5, "events_per_collision": 4.0}
    res = {"old": "a" * 40, "new": "b" * 40, "date": "today", "machine": "m", "repeats": 3,
           "workloads": {k: {"old": side, "new": {**side, "collisions_per_s": 3.0e5}, "ratio_new_old": 1.5,
                             "ratios": [1.4, 1.5, 1.6], "same_counts": True} for k in w}}
    md = bench_engine.markdown(res, "cmd")
    rows = [l for l in md.splitlines() if l.startswith("| ") and "workload" not in l]
    assert len(rows) == len(w) and all("| 1.500 |" in r and "| yes |" in r for r in rows)


@pytest.mark.unit
def test_one_particle_state_uses_the_kernels_compiled_for_many():
    """A (1, 3) record view counts as C-contiguous; passed as is, every kernel would be compiled a
    second time for N = 1 (~15 CPU s per fresh clone). The kernels must get the same array types
    at N = 1 as at N = 4, and the single particle must still move exactly (free flight apex)."""
    from numba import typeof
    ph4 = Physics(N=4, e_p=1.0, e_w=1.0, drive="sine", f=72.648, a=1e-3)
    ph1 = Physics(N=1, e_p=1.0, e_w=1.0, drive="static", a=0.0)
    ctrl, diag = RunControl(dt_sample=1e-3, t_sample=1.0), Diagnostics()
    st4, st1 = run.make_state(ph4, ctrl, diag), run.make_state(ph1, ctrl, diag)
    assert [typeof(a) for a in st1.arrays()] == [typeof(a) for a in st4.arrays()]
    assert [typeof(a) for a in st1.predict_args()] == [typeof(a) for a in st4.predict_args()]
    z0, vz0 = float(st1.pos[0, 2]), float(st1.vel[0, 2])
    run.advance_samples(st1, 50)
    run.rebase(st1, ph1)
    st1.synchronise()
    t = st1.now + st1.t_offset
    assert st1.pos.shape == (1, 3)
    if st1.C[engine.C_PLATE] == 0:     # still in its first flight: the parabola, to round-off
        assert st1.pos[0, 2] == pytest.approx(z0 + vz0 * t - 0.5 * ph1.g * t * t, rel=1e-12, abs=1e-15)


# ---------------------------------------------------------------- the event loop against brute force
def _engine_event_sequence(st, n, kinds=("pair", "wall", "plate")):
    """(kind, particles, time) of the engine's next n collisions of the given kinds (pair, side
    wall, plate), one event per call (at most 100 n events: ~4-10 per collision here)."""
    S = np.zeros((1, engine.NS))
    prof = np.zeros((int(st.I[engine.I_NZB]), engine.NPR))
    hist = np.zeros((3, int(st.I[engine.I_NHB]) + 2))
    out = []
    for _ in range(100 * n):
        if len(out) == n:
            break
        nc, c = st.ncoll.copy(), st.C.copy()
        run.advance_events(st, 1, 1, S, prof, hist)
        d = [int(i) for i in np.flatnonzero(st.ncoll != nc)]
        if st.C[engine.C_PP] != c[engine.C_PP]:
            ev = ("pair", tuple(d), float(st.tp[d[0]]))
        elif st.C[engine.C_WALL] != c[engine.C_WALL]:
            ev = ("wall", tuple(d), float(st.tlast[d[0]]))     # (a wall does not advance i)
        elif st.C[engine.C_PLATE] != c[engine.C_PLATE]:
            ev = ("plate", tuple(d), float(st.tp[d[0]]))
        else:
            continue
        if ev[0] in kinds:
            out.append(ev)
    return out


def _brute_wall_time(pos, vel, L, r):
    """(time, particle, axis) of the first side-wall contact from now, by brute force."""
    best = (np.inf, -1, -1)
    for ax in (0, 1):
        v = vel[:, ax]
        with np.errstate(divide="ignore", invalid="ignore"):
            tw = np.where(v > 0, (L - r - pos[:, ax]) / v, np.where(v < 0, (r - pos[:, ax]) / v, np.inf))
        m = int(np.argmin(tw))
        if tw[m] < best[0]:
            best = (float(tw[m]), m, ax)
    return best


def _brute_pair_sequence(pos, vel, t, ph, n_pairs):
    """The same from an O(N^2) event loop that recomputes every pair (27 images if periodic),
    wall and floor time after every event: no cells, no calendar, no invalidation."""
    pos, vel = pos.copy(), vel.copy()
    sig, L, r, g = 2 * ph.r_p, ph.L, ph.r_p, ph.g
    periodic = ph.boundary == "periodic"
    iu, ju = np.triu_indices(len(pos), 1)
    sh = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)], float) * L \
        if periodic else np.zeros((1, 3))
    out = []
    while len(out) < n_pairs:
        rr = (pos[iu] - pos[ju])[:, None, :] + sh[None]
        uu = np.broadcast_to((vel[iu] - vel[ju])[:, None, :], rr.shape)
        b, u2, c = (rr * uu).sum(-1), (uu * uu).sum(-1), (rr * rr).sum(-1) - sig * sig
        disc = b * b - u2 * c
        ok = (b < 0) & (disc >= 0)
        tt = np.where(ok, c / (-b + np.sqrt(np.where(ok, disc, 0.0))), np.inf)
        k = np.unravel_index(np.argmin(tt), tt.shape)
        dt, wall = tt[k], None
        if not periodic:
            tw, m, ax = _brute_wall_time(pos, vel, L, r)
            if tw < dt:
                dt, wall = tw, (m, ax)
            tf = (vel[:, 2] + np.sqrt(vel[:, 2] ** 2 + 2 * g * np.maximum(pos[:, 2] - r, 0.0))) / g
            m = int(np.argmin(tf))
            if tf[m] < dt:
                dt, wall = tf[m], (m, 2)
        pos += vel * dt
        if not periodic:
            pos[:, 2] -= 0.5 * g * dt * dt
            vel[:, 2] -= g * dt
        t += dt
        if wall is None:
            i, j = iu[k[0]], ju[k[0]]
            n = (pos[i] - pos[j] + sh[k[1]]) / sig
            du = np.dot(vel[i] - vel[j], n) * n
            vel[i] -= du
            vel[j] += du
            out.append(((int(i), int(j)), t))
        else:
            m, ax = wall
            vel[m, ax] = -vel[m, ax]
        if periodic:
            pos %= L
    return out


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["periodic", "box"])
@pytest.mark.parametrize("seed", [1, 2])
def test_event_loop_matches_brute_force_collision_sequence(scene, seed):
    """The engine's next 100 pair collisions (pairs and times) are those of a brute-force event
    loop from the same state. Beyond ~120-240 collisions both codes follow round-off apart (a
    1e-15 change of the brute force's own velocities diverges as early), so 100 is inside the
    horizon on which the sequence is exact; one missed or spurious collision breaks it (a
    crossing that scans no cells fails it after 0-15 collisions)."""
    if scene == "periodic":
        N, r, phi = 30, 0.5, 0.1
        L = (N * (4 / 3) * math.pi * r ** 3 / phi) ** (1 / 3)
        ph = Physics(N=N, r_p=r, L=L, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")
        ctrl = RunControl(dt_sample=0.05, seed=seed, T0=1.0)
    else:
        ph = Physics(N=100, L=0.03, e_p=1.0, e_w=1.0, drive="static", a=0.0)
        ctrl = RunControl(dt_sample=1e-3, seed=seed, cell_width=2.4e-3)
    st = run.make_state(ph, ctrl, Diagnostics(profiles=False))
    assert st.I[engine.I_NCX] >= 5                         # cell crossings take part
    run.advance_samples(st, 20 if scene == "periodic" else 300)     # off the lattice first
    engine.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
    n_cell = st.C[engine.C_CELL]
    ref = _brute_pair_sequence(st.pos, st.vel, st.now, ph, 100)
    got = [(p, t) for _, p, t in _engine_event_sequence(st, 100, kinds=("pair",))]
    assert st.C[engine.C_CELL] - n_cell > 100
    for n, ((pe, te), (pb, tb)) in enumerate(zip(got, ref)):
        assert pe == pb and te == pytest.approx(tb, rel=1e-9, abs=1e-12), f"collision {n}: {pe} at {te} vs {pb} at {tb}"


def _brute_event_sequence(pos, vel, t, ph, ctrl, P, n):
    """The same from an O(N^2) elastic event loop over a sine plate that recomputes every pair,
    wall and plate time after every event (the plate's from engine.plate_time_sine, which the
    tests above check against brute force): no cells, no calendar, no cached or skipped search."""
    pos, vel = pos.copy(), vel.copy()
    sig, L, r, g = 2 * ph.r_p, ph.L, ph.r_p, ph.g
    a, w = P[engine.P_A], P[engine.P_OMEGA]
    iu, ju = np.triu_indices(len(pos), 1)
    out = []
    while len(out) < n:
        rr, uu = pos[iu] - pos[ju], vel[iu] - vel[ju]
        b, u2, c = (rr * uu).sum(-1), (uu * uu).sum(-1), (rr * rr).sum(-1) - sig * sig
        disc = b * b - u2 * c
        ok = (b < 0) & (disc >= 0)
        tt = np.where(ok, c / (-b + np.sqrt(np.where(ok, disc, 0.0))), np.inf)
        k = int(np.argmin(tt))
        dt, ev = tt[k], ("pair", k)
        tw, m, ax = _brute_wall_time(pos, vel, L, r)
        if tw < dt:
            dt, ev = tw, ("wall", m, ax)
        for m in range(len(pos)):
            tpl = engine.plate_time_sine(pos[m, 2], vel[m, 2], t, P, engine.MAX_PLATE_ITER)[0] - t
            if tpl < dt:
                dt, ev = tpl, ("plate", m)
        pos += vel * dt
        pos[:, 2] -= 0.5 * g * dt * dt
        vel[:, 2] -= g * dt
        t += dt
        if ev[0] == "pair":
            i, j = iu[ev[1]], ju[ev[1]]
            nn = (pos[i] - pos[j]) / sig
            du = np.dot(vel[i] - vel[j], nn) * nn
            vel[i] -= du
            vel[j] += du
            out.append(("pair", (int(i), int(j)), t))
        elif ev[0] == "wall":
            vel[ev[1], ev[2]] *= -1.0
            out.append(("wall", (ev[1],), t))
        else:
            m = ev[1]
            vb = a * w * math.cos(w * t)
            v1 = 2.0 * vb - vel[m, 2]                     # elastic in the plate frame
            vel[m, 2] = max(v1, vb + ctrl.v_stick)
            pos[m, 2] = r + a * math.sin(w * t)
            out.append(("plate", (m,), t))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed, split", [(1, 1), (2, 1), (3, 1), (1, 4), (3, 6)])
def test_event_loop_over_a_sine_plate_matches_brute_force(seed, split):
    """Fig. 1a's box (one cell column) over its sine plate: the engine's next 150 pair, wall and
    plate collisions are those of a brute-force loop that searches every plate contact after every
    event. The engine skips the plate search while a particle cannot reach the plate before its
    walls, and keeps its z crossing over a side wall: a contact skipped wrongly, or a stale
    crossing, breaks the sequence (skipping on the fall to r_p instead of r_p + a fails it at seed
    3, event 88; keeping the crossing after pair collisions too, at seed 1). Both codes drift apart
    after 200-320 events (round-off). ``split``: re-layered (run.relayout) into layers of L /
    split, so that most events are crossings."""
    ph = Physics(N=20, e_p=1.0, e_w=1.0, drive="sine", f=72.648, a=1e-3)
    ctrl = RunControl(dt_sample=1e-3, seed=seed)
    st = run.make_state(ph, ctrl, Diagnostics(profiles=False))
    assert st.I[engine.I_NCX] == 1 and st.I[engine.I_NCZ] > 2     # one column, z faces
    run.advance_samples(st, 300)
    if split > 1:
        run.relayout(st, ph.L / split)
    engine.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
    C0 = st.C.copy()
    ref = _brute_event_sequence(st.pos, st.vel, st.now, ph, ctrl, st.P, 150)
    got = _engine_event_sequence(st, 150)
    kinds = [e[0] for e in got]
    assert min(kinds.count(k) for k in ("pair", "wall", "plate")) >= 5
    assert st.C[engine.C_CELL] - C0[engine.C_CELL] > 20
    for n, (e, b) in enumerate(zip(got, ref)):
        assert e[:2] == b[:2] and e[2] == pytest.approx(b[2], rel=1e-9, abs=1e-12), f"event {n}: {e} vs {b}"
