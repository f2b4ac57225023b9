"""Per-flux MD measurements (plate, wall and pair collision rates and per-collision means) and the
engine's correctness counters plate_snap_max and n_plate_search_cap."""
import math

import numpy as np
import pytest

from granular import engine
from granular import io
from granular import run
from granular.params import Diagnostics, Physics, RunControl

pytestmark = pytest.mark.unit

EPS = np.finfo(float).eps
FLUX_NAMES = ("nu_plate", "dE_plate", "dp_plate", "nu_wall", "dE_wall", "nu_pp")


# ---------------------------------------------------------------- bookkeeping, exactly
@pytest.mark.parametrize("drive,f,L", [("sine", 72.648, 2.265e-2), ("triangle", 30.0, 4.8e-2)])
def test_flux_columns_count_every_collision_and_all_momentum(drive, f, L):
    """The per-interval columns add up to the run's collision counters, and the plate's momentum
    input balances gravity and the change of total momentum to round-off (pairs conserve it, side
    walls do not touch v_z): sum dp_plate - N g t = P_z(t) - P_z(0)."""
    ph = Physics(N=50, drive=drive, f=f, L=L, e_p=0.9, e_w=0.9)
    st = run.make_state(ph, RunControl(dt_sample=2e-3, seed=8), Diagnostics(budget=True))
    pz0 = float(st.vel[:, 2].sum())                  # every clock is at 0
    n = 3000
    S, _, _, _ = run.advance_samples(st, n)
    t = n * 2e-3                                     # the last sample; no event after it has run
    assert st.tp.max() <= t
    engine.synchronise(t, st.pos, st.vel, st.tp, st.N, st.P)
    assert S[:, engine.S_NPL].sum() == st.C[engine.C_PLATE] > 1000
    assert S[:, engine.S_NW].sum() == st.C[engine.C_WALL] > 1000
    assert S[:, engine.S_NPP].sum() == st.C[engine.C_PP] > 500
    dp = S[:, engine.S_DPPL].sum()
    assert dp - ph.N * ph.g * t == pytest.approx(float(st.vel[:, 2].sum()) - pz0, abs=1e-11 * ph.N * ph.g * t)
    # without the budget the columns stay empty
    st = run.make_state(ph, RunControl(dt_sample=2e-3, seed=8), Diagnostics(budget=False))
    S, _, _, _ = run.advance_samples(st, 100)
    assert not S[:, [engine.S_NPL, engine.S_DPPL, engine.S_NW]].any() and st.C[engine.C_PLATE] > 0


def test_single_particle_rates_closed_form():
    """One particle on a static elastic plate between two side walls: it bounces with period
    2 v/g, giving m 2 v per bounce (v the impact speed), and crosses the box in (L - 2 r)/|v_x|
    with the wall restitution e_w: after k wall hits it has lost v_x0^2 (1 - e_w^(2k)) / 2."""
    L, r, g, ew = 2e-2, 1e-3, 9.81, 0.9
    ph = Physics(N=1, L=L, r_p=r, g=g, e_p=1.0, e_w=ew, drive="static", a=0.0)
    h, vx0 = 5e-3, 0.05                              # drop height above contact, v_x
    pos = np.array([[L / 2, L / 2, r + h]])
    vel = np.array([[vx0, 0.0, 0.0]])
    st = run.make_state(ph, RunControl(dt_sample=1e-2, seed=1), Diagnostics(budget=True), pos=pos, vel=vel)
    n = 1000
    S, _, _, _ = run.advance_samples(st, n)
    t = n * 1e-2
    v = math.sqrt(2 * g * h)
    n_pl = S[:, engine.S_NPL].sum()
    assert n_pl == math.floor((t - v / g) / (2 * v / g)) + 1          # first bounce after the fall
    assert S[:, engine.S_DPPL].sum() / n_pl == pytest.approx(2 * v, rel=1e-9)
    assert S[:, engine.S_EIN].sum() == pytest.approx(0.0, abs=1e-12)       # static plate: no gain
    # wall hits: the first after (L/2 - r)/vx0, then one per (L - 2r)/v_x with v_x = vx0 ew^k
    tk, k, vx = (L / 2 - r) / vx0, 0, vx0
    while tk <= t:
        k += 1
        vx *= ew
        tk += (L - 2 * r) / vx
    n_w = S[:, engine.S_NW].sum()
    assert n_w == k > 3
    assert S[:, engine.S_EW].sum() == pytest.approx(0.5 * vx0 ** 2 * (1 - ew ** (2 * k)), rel=1e-9)


# ---------------------------------------------------------------- the run file
@pytest.fixture(scope="module")
def sine_run():
    ph = Physics(N=50, e_p=0.9, e_w=0.9)
    ctrl = RunControl(t_warmup=10, t_sample=60, dt_sample=2e-3, seed=5)
    return ph, run.simulate(ph, ctrl, Diagnostics(profiles=False, budget=True))


@pytest.mark.parametrize("drive,f,L", [("sine", 72.648, 2.265e-2), ("triangle", 30.0, 4.8e-2)])
def test_plate_carries_the_weight_in_steady_state(drive, f, L):
    """Steady state: the plate's mean momentum input per unit time, nu_plate dp_plate, is the
    weight N g (m = 1). Its error is the blocking error of the per-interval momentum input (the
    errors of nu_plate and dp_plate are strongly anti-correlated: combined in quadrature they
    would allow a 4 % error); a 2 % error in dp_plate must fail."""
    from granular import stats
    ph = Physics(N=50, drive=drive, f=f, L=L, e_p=0.9, e_w=0.9)
    dt = 2e-3
    st = run.make_state(ph, RunControl(dt_sample=dt, seed=5), Diagnostics(profiles=False, budget=True))
    run.advance_samples(st, 5000)                       # 10 s warm-up
    run.rebase(st, ph)
    S = np.zeros((20000, engine.NS))
    for b in range(4):
        run.advance_samples(st, 5000, S=S[b * 5000:(b + 1) * 5000])
        run.rebase(st, ph)
    fl = run._fluxes(S, dt)                             # what the run file gets
    w = ph.N * ph.g
    ratio = fl["nu_plate"] * fl["dp_plate"] / w
    err = stats.blocking_error(S[:, engine.S_DPPL] / dt / w)[0]
    assert 0 < err < 5e-3
    assert abs(ratio - 1) < 4 * err, (ratio, err)
    assert abs(1.02 * ratio - 1) > 4 * err            # the check can tell a 2 % error
    # the per-collision means are the budget's sums per collision
    bud = run._budget(S, dt)
    assert fl["dE_plate"] * fl["nu_plate"] == pytest.approx(bud["Q_in"], rel=1e-12)
    assert fl["dE_wall"] * fl["nu_wall"] == pytest.approx(bud["Q_w"], rel=1e-12)
    assert fl["dE_plate"] > 0 and fl["dE_wall"] > 0 and fl["nu_pp"] > 0
    for name in FLUX_NAMES:
        assert fl[name + "_err"] > 0, name


def test_run_file_has_flux_variables_units_and_checks(sine_run, tmp_path):
    import xarray as xr
    ph, ds = sine_run
    path = io.write_netcdf(ds.copy(), tmp_path / "run.nc")
    with xr.open_dataset(path) as back:
        for name in FLUX_NAMES:
            assert back[name].attrs["units"] == io.VARIABLES[name][0]
            assert back[name + "_err"].attrs["units"] == io.VARIABLES[name][0]
            assert back[name].shape == ()
        assert back.attrs["n_plate_search_cap"] == 0
        assert abs(back.attrs["plate_snap_max"]) < 1e-13
    assert io.VARIABLES["plate_snap_max"][0] == "m" and io.VARIABLES["dp_plate"][0] == "kg m s-1"
    t = ds.attrs["sim_time_s"]
    assert float(ds.nu_pp) == pytest.approx(ds.attrs["n_collisions_pp"] / t, rel=1e-12)
    assert float(ds.nu_wall) == pytest.approx(ds.attrs["n_collisions_wall"] / t, rel=1e-12)
    assert float(ds.nu_plate) == pytest.approx(ds.attrs["n_collisions_plate"] / t, rel=1e-12)
    # without the budget: no flux variables, but the checks are there
    ds2 = run.simulate(ph, RunControl(t_warmup=0.1, t_sample=0.2, dt_sample=2e-3, seed=5),
                       Diagnostics(profiles=False, budget=False))
    assert not any(name in ds2 for name in FLUX_NAMES)
    assert "plate_snap_max" in ds2.attrs and ds2.attrs["n_plate_search_cap"] == 0


# ---------------------------------------------------------------- plate snap (either sign)
def _snap_bound(st, t_end, v_max):
    """Round-off bound on a plate gap at a contact: the sine search's stop H_TOL, plus the time
    resolution spacing(t) times the approach speed |v_z - V_b| <= v_max + a w, plus the phase's
    rounding a spacing(w t) and the parabola's spacing(z); factor 4 for the several roundings."""
    a, w = st.P[engine.P_A], st.P[engine.P_OMEGA]
    z = float(st.pos[:, 2].max())
    return engine.H_TOL + 4.0 * ((v_max + a * w) * np.spacing(t_end) + a * np.spacing(w * t_end) + np.spacing(z))


@pytest.mark.parametrize("drive,f,L", [("sine", 72.648, 2.265e-2), ("triangle", 30.0, 4.8e-2)])
def test_plate_snap_is_round_off(drive, f, L):
    ph = Physics(N=50, drive=drive, f=f, L=L, e_p=0.9, e_w=0.9)
    st = run.make_state(ph, RunControl(dt_sample=2e-3, seed=5), Diagnostics(budget=False))
    S, _, _, _ = run.advance_samples(st, 3000)
    t_end = st.now
    v_max = 5.0 * math.sqrt(S[:, engine.S_TZ].max())       # 5 sigma of the vertical velocities
    chk = run.run_checks(st)
    assert st.C[engine.C_PLATE] > 1000 and chk["n_plate_search_cap"] == 0
    bound = _snap_bound(st, t_end, v_max)
    assert bound < 1e-13
    assert 0 < abs(chk["plate_snap_max"]) < bound, (chk, bound)


@pytest.mark.parametrize("gap", [1e-6, -1e-6, 3e-9])
def test_plate_snap_records_a_wrong_contact_of_either_sign(gap):
    """A particle met `gap` above (or below) the plate at its 'contact': the snap records the
    signed gap; C_PLATE_FIX sees only the negative one."""
    P = np.zeros(engine.NP)
    I = np.zeros(engine.NI, dtype=np.int64)
    P[engine.P_R], P[engine.P_A], P[engine.P_OMEGA] = 1e-3, 1e-3, 2 * math.pi * 72.648
    I[engine.I_DRIVE] = engine.DRIVE_SINE
    C = np.zeros(engine.NC, dtype=np.int64)
    acc = np.zeros(engine.NA)
    acc[engine.A_SNAP] = 1e-15 * (1 if gap < 0 else -1)    # an earlier, smaller snap of the other sign
    t = 0.0123
    zb = P[engine.P_A] * math.sin(P[engine.P_OMEGA] * t)
    pos = np.array([[0.0, 0.0, zb + P[engine.P_R] + gap]])
    engine.plate_snap(0, t, pos, P, I, C, acc)
    assert acc[engine.A_SNAP] == pytest.approx(gap, rel=1e-6)
    assert pos[0, 2] == zb + P[engine.P_R]
    assert C[engine.C_PLATE_FIX] == (1 if gap < -1e-12 else 0)
    engine.plate_snap(0, t, pos, P, I, C, acc)               # now at contact: the record stays
    assert acc[engine.A_SNAP] == pytest.approx(gap, rel=1e-6)


# ---------------------------------------------------------------- sine-search cap
def test_plate_search_cap_flagged_in_a_direct_call():
    P = np.zeros(engine.NP)
    P[engine.P_R], P[engine.P_G], P[engine.P_A], P[engine.P_OMEGA] = 1e-3, 9.81, 1e-3, 2 * math.pi * 72.648
    z, vz, t0 = 1e-3 + 5e-3, 0.3, 0.01
    tp, it, capped = engine.plate_time_sine(z, vz, t0, P, engine.MAX_PLATE_ITER)
    assert not capped and 1 < it < 100
    for cap in (1, it - 1):
        tq, itq, cq = engine.plate_time_sine(z, vz, t0, P, cap)
        assert cq and itq == cap and tq <= tp      # stopped before confirming the contact
    assert engine.plate_time_sine(z, vz, t0, P, 1)[0] < tp
    assert engine.plate_time_sine(z, vz, t0, P, it) == (tp, it, False)     # exactly enough


def test_plate_search_cap_counted_in_a_run_and_caught_by_the_snap():
    """A run whose sine search is capped too low counts every capped search, and the contacts it
    then gets wrong (the particle is still above the plate) show in plate_snap_max, while
    n_plate_fix, which sees only particles below the plate, stays 0."""
    ph = Physics(N=20, drive="sine", e_p=0.9, e_w=0.9)
    st = run.make_state(ph, RunControl(dt_sample=1e-3, seed=3), Diagnostics(profiles=False, budget=False))
    run.advance_samples(st, 200)
    assert run.run_checks(st)["n_plate_search_cap"] == 0
    st.I[engine.I_PLATE_CAP] = 2                          # the cached plate times stand until re-predicted
    n = 200
    S = np.zeros((n, engine.NS))
    prof = np.zeros((int(st.I[engine.I_NZB]), engine.NPR))
    hist = np.zeros((3, int(st.I[engine.I_NHB]) + 2))
    run.advance_events(st, n, 200_000, S, prof, hist)    # event-bounded: wrong contacts can cascade
    chk = run.run_checks(st)
    assert chk["n_plate_search_cap"] > 0
    assert chk["plate_snap_max"] > 1e-9 and st.C[engine.C_PLATE_FIX] == 0


@pytest.mark.unit
def test_a_frame_writes_the_file_xarray_would(tmp_path):
    """run.simulate(frame=True), written by netCDF4 alone (what the simulate job does), reads back
    identical to the same results written by xarray: values, dtypes, dimensions, attributes."""
    import xarray as xr
    fr = run.simulate(Physics(N=20), RunControl(t_warmup=2, t_sample=5, seed=3, progress_s=0),
                      Diagnostics(hist=True, budget=True), frame=True)
    assert isinstance(fr, io.Frame)
    ds = fr.to_xarray()
    io.write_netcdf(fr, tmp_path / "frame.nc")
    io.write_netcdf(ds.copy(), tmp_path / "xarray.nc")
    with xr.open_dataset(tmp_path / "frame.nc") as a, xr.open_dataset(tmp_path / "xarray.nc") as b:
        a, b = a.load(), b.load()
    for d in (a, b):
        d.attrs.pop("created")                        # (written a moment apart)
    xr.testing.assert_identical(a, b)
    assert {"z", "v", "trace"} <= set(a.sizes) and a["trace_theta_plateau"].dtype == np.int8
    with pytest.raises(ValueError, match="dimension z"):
        fr["bad"] = ("z", np.zeros(3))                # a dimension keeps its size
    with pytest.raises(ValueError, match="dimension"):
        fr["bad"] = ((), np.zeros(3))
