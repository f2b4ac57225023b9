"""Adaptive sampling and the per-run cost breakdown (granular.run)."""
import math

import numpy as np
import pytest

from granular import engine
from granular import run
from granular import stats
from granular.params import Diagnostics, ParameterError, Physics, RunControl


@pytest.mark.unit
def test_next_evaluation_is_log_spaced_and_sooner_near_the_target():
    seq, nb = [], 1
    while nb <= 256:
        seq.append(nb)
        nb = run.next_evaluation(nb, math.nan, 0.0)
    assert seq[:7] == [1, 2, 3, 4, 5, 6, 7] and run.MIN_BATCHES in seq
    assert 25 <= len(seq) <= 45                         # ~16 per decade instead of 256 evaluations
    assert run.next_evaluation(100, 0.02, 0.01) == 116    # far from the target: the log spacing
    assert run.next_evaluation(20, 0.0102, 0.01) == 21    # close to it: the next batch ...
    assert run.next_evaluation(100, 0.0102, 0.01) == 100 + 100 // run.EVAL_GAP   # ... or nb / 32 on
    assert run.next_evaluation(10, 0.5, 0.01) == 12       # log spacing (the target is far)
    assert run.next_evaluation(31, 0.5, 0.01) == run.MIN_BATCHES
    # before min_t_sample (batch 150) a run cannot stop on target: log spacing only, even below it
    assert run.next_evaluation(100, 0.0102, 0.01, nb_min=150) == 116
    assert run.next_evaluation(100, 0.008, 0.01, nb_min=150) == 116
    assert run.next_evaluation(140, 0.008, 0.01, nb_min=150) == 150
    assert run.next_evaluation(150, 0.0102, 0.01, nb_min=150) == 150 + 150 // run.EVAL_GAP
    assert run.next_evaluation(640, 0.0102, 0.01) == 640 + 640 // run.EVAL_GAP   # near it: every nb / 32


def _ar1(n, rho, rng):
    x = np.empty(n)
    x[0] = rng.standard_normal()
    e = rng.standard_normal(n) * math.sqrt(1 - rho ** 2)
    for i in range(1, n):
        x[i] = rho * x[i - 1] + e[i]
    return x


def _samples(tx, tz):
    S = np.zeros((tx.size, engine.NS))
    S[:, engine.S_TX] = S[:, engine.S_TY] = tx
    S[:, engine.S_TZ] = tz
    return S


@pytest.mark.unit
def test_sampling_stride_from_the_correlation_time():
    """AR(1) with rho = exp(-dt/tau): the measured tau is the series' own, and the stride is
    tau_fraction x tau / dt, capped by t_sample / 4096; with profiles, the ticks within a row are
    at most tau_fraction x the collision time apart."""
    rng = np.random.default_rng(3)
    dt, tau = 1e-3, 0.05
    x = _ar1(200_000, math.exp(-dt / tau), rng)
    S = _samples(1.0 + 0.01 * x, np.full(x.size, 2.0))
    ctrl = RunControl(dt_sample=dt, t_sample=1e4, tau_fraction=0.25)
    m, k, t_meas, t_coll, ok = run.sampling_stride(S, dt, ctrl, Diagnostics(profiles=False), 10, 1e5, 200.0)
    assert ok and t_meas == pytest.approx(tau, rel=0.15) and t_coll == pytest.approx(0.02)
    assert m == int(0.25 * t_meas // dt) and m > 5 and k == 1
    # with profiles a particle's collision interval (10 particles, 1e5 collisions in 200 s: 0.02 s)
    # sets the ticks: theta's rows stay m dt apart, the ticks m dt / k <= 0.25 x 0.02 s, as few as that allows
    for diag in (Diagnostics(profiles=True), Diagnostics(hist=True)):
        m2, k2, *_ = run.sampling_stride(S, dt, ctrl, diag, 10, 1e5, 200.0)
        assert m2 == m and k2 == math.ceil(m * dt / 5e-3) and k2 > 1
        assert m * dt / k2 <= 5e-3 < m * dt / (k2 - 1)
    # ticks never come closer than dt_sample: a collision time below dt leaves one tick per dt
    assert run.sampling_stride(S, dt, ctrl, Diagnostics(profiles=True), 10, 1e7, 200.0)[:2] == (m, m)
    # no collision in the warm-up (t_coll infinite): one tick per row
    assert run.sampling_stride(S, dt, ctrl, Diagnostics(profiles=True), 10, 0.0, 200.0)[:2] == (m, 1)
    short = RunControl(dt_sample=dt, t_sample=8.0, tau_fraction=0.25)            # 4096 samples at least
    assert run.sampling_stride(S, dt, short, Diagnostics(profiles=False), 10, 1e5, 200.0)[0] == 1
    off = RunControl(dt_sample=dt, t_sample=1e4, tau_fraction=0.0)
    assert run.sampling_stride(S, dt, off, Diagnostics(profiles=False), 10, 1e5, 200.0)[0] == 1
    # a warm-up too short for theta's decay (tau 2 s, 10 s of samples: 200 lags looked at) bounds tau
    # from below by 0.2 s; the stride is 1/4 of that, and the tau is flagged as not measured
    slow = _samples(1.0 + 0.01 * _ar1(10_000, math.exp(-dt / 2.0), rng), np.full(10_000, 2.0))
    m4, k4, t4, _, ok4 = run.sampling_stride(slow, dt, ctrl, Diagnostics(profiles=False), 10, 5e3, 10.0)
    assert (m4, k4, t4, ok4) == (50, 1, pytest.approx(0.2), False)
    white = _samples(1.0 + 0.01 * rng.standard_normal(200_000), np.full(200_000, 2.0))
    assert run.sampling_stride(white, dt, ctrl, Diagnostics(profiles=False), 10, 1e5, 200.0)[0] == 1
    with pytest.raises(ParameterError, match="tau_fraction"):
        RunControl(tau_fraction=1.5)


@pytest.mark.unit
def test_sampling_stride_serves_the_fastest_of_theta_T_xy_and_T_z():
    """T_xy slow (tau 0.05 s), T_z fast (0.01 s): theta mixes both (about 0.03 s), and the stride
    follows T_z's, the shortest, so T_z's error loses no more than theta's would."""
    rng = np.random.default_rng(5)
    dt, n = 1e-3, 400_000
    slow, fast = _ar1(n, math.exp(-dt / 0.05), rng), _ar1(n, math.exp(-dt / 0.01), rng)
    S = _samples(1.0 + 0.01 * slow, 2.0 + 0.02 * fast)
    ctrl = RunControl(dt_sample=dt, t_sample=1e4, tau_fraction=0.25)
    m, _, t_meas, _, ok = run.sampling_stride(S, dt, ctrl, Diagnostics(profiles=False), 10, 1e5, 200.0)
    assert ok and t_meas == pytest.approx(0.01, rel=0.2)
    assert m == int(0.25 * t_meas // dt) == 2
    # a common slow drift (tau 1e4 s, not resolved in 400 s) cancels in theta: theta's tau is the flag
    drift = 1.0 + 0.05 * _ar1(n, math.exp(-dt / 1e4), rng)
    S2 = _samples(drift * (1.0 + 0.01 * fast), 2.0 * drift)
    m3, _, t3, _, ok3 = run.sampling_stride(S2, dt, ctrl, Diagnostics(profiles=False), 10, 1e5, 200.0)
    assert ok3 and t3 == pytest.approx(0.01, rel=0.2) and m3 == 2
    only_theta = _samples(1.0 + 0.01 * slow, np.full(n, 2.0))     # a constant T_z sets no bound
    assert run.sampling_stride(only_theta, dt, ctrl, Diagnostics(profiles=False), 10, 1e5, 200.0)[2] == \
        pytest.approx(0.05, rel=0.2)


@pytest.mark.unit
def test_decay_time_is_the_1_over_e_lag_and_needs_50_of_them():
    """AR(1) with rho = exp(-1/k): the autocorrelation falls to 1/e at lag k; a series shorter than
    50 such lags, a constant one and a drift slower than the series give None, or with bound=True
    (but for the constant one) the lower bound n / 50 lags."""
    rng = np.random.default_rng(11)
    for k in (1.5, 5.0, 40.0):
        ks = [stats.decay_time(_ar1(100_000, math.exp(-1.0 / k), rng)) for _ in range(4)]
        assert np.mean(ks) == pytest.approx(k, rel=0.08), (k, ks)
    slow = _ar1(1500, math.exp(-1.0 / 40.0), rng)
    assert stats.decay_time(slow) is None                                          # 1500 < 50 x 40
    assert stats.decay_time(slow, bound=True) == 30.0                             # at least 1500 / 50 lags
    assert stats.decay_time(np.full(1000, 3.0)) is None
    assert stats.decay_time(np.full(1000, 3.0), bound=True) is None               # no information
    assert stats.decay_time(_ar1(100_000, math.exp(-1e-6), rng)) is None
    white = stats.decay_time(rng.standard_normal(10_000))
    assert 0.5 < white < 0.75                   # below 1/e within the first lag: interpolated 1 - 1/e


@pytest.mark.unit
def test_set_sample_interval_moves_the_next_sample():
    ph = Physics(N=10)
    st = run.make_state(ph, RunControl(dt_sample=1e-3, t_sample=1.0), Diagnostics(profiles=False))
    run.advance_samples(st, 5)
    run.set_sample_interval(st, 4e-3)
    S, *_ = run.advance_samples(st, 3)
    t = [st.P[engine.P_T0S] + k * st.P[engine.P_DT] for k in range(1, 4)]
    assert np.allclose(np.diff(t), 4e-3) and t[0] == pytest.approx(5e-3 + 4e-3, abs=1e-12)
    assert st.P[engine.P_DT] == 4e-3


@pytest.mark.unit
def test_rows_of_S_every_sub_ticks_and_the_profiles_every_tick():
    """After set_sample_interval(st, dt, 3), a row of S is taken every third tick: 4 rows are 12
    ticks. The profile counts every particle at every tick (the bins hold the whole gas), and a row
    sums the energy fluxes over its 3 ticks (their sum over the rows is the counter's)."""
    ph = Physics(N=10)
    diag = Diagnostics(profiles=True, budget=True, z_max=1.0)
    st = run.make_state(ph, RunControl(dt_sample=1e-3, t_sample=1.0), diag)
    run.advance_samples(st, 5)
    run.set_sample_interval(st, 2e-3, 3)
    ks0, n_pl0 = int(st.I[engine.I_KS]), int(st.C[engine.C_PLATE])
    S, prof, _, _ = run.advance_samples(st, 4)
    assert int(st.I[engine.I_KS]) - ks0 == 12 and int(st.I[engine.I_SUBK]) == 0
    assert prof[:, engine.PR_N].sum() == 10 * 12
    assert S[:, engine.S_NPL].sum() == int(st.C[engine.C_PLATE]) - n_pl0
    # the last row is at the 12th tick, 24 ms after the last sample at 1 ms intervals (5 ms)
    assert st.P[engine.P_T0S] + (st.I[engine.I_KS] - 1) * st.P[engine.P_DT] == pytest.approx(5e-3 + 24e-3, abs=1e-12)


@pytest.mark.slow
def test_a_run_records_where_its_time_went_and_its_interval():
    ph = Physics(N=50, r_p=1.18e-3, L=2.265e-2, e_p=0.9, e_w=1.0, drive="sine", f=72.648, a=1e-3)   # Fig. 1a
    ds = run.simulate(ph, RunControl(t_warmup=20.0, t_sample=200.0, dt_sample=1e-3, tau_fraction=0.25, seed=5,
                                     progress_s=0.0), Diagnostics(profiles=False, budget=True, z_max=0.5))
    a = ds.attrs
    for k in ("cost_jit_cpu_s", "cost_setup_cpu_s", "cost_warmup_cpu_s", "cost_event_loop_cpu_s",
              "cost_batch_analysis_cpu_s", "cost_analysis_cpu_s"):
        assert a[k] >= 0, k
    assert a["cost_event_loop_cpu_s"] == a["cpu_time_s"]
    assert a["sample_stride"] > 1 and a["dt_sample_used"] == pytest.approx(a["sample_stride"] * 1e-3)
    assert ds["theta"].size == 1 and a["n_samples"] == pytest.approx(200.0 / a["dt_sample_used"], rel=0.02)
    assert a["dt_profile_used"] == a["dt_sample_used"]             # no profiles: one tick per row
    # with profiles, theta's rows keep their interval and the profile ticks come every 1/4 of a
    # particle's time between collisions; n(z) is normalised by the ticks, not the rows (z_max as
    # above: it sets the cell layers, and other cells change the trajectory at round-off)
    prof = run.simulate(ph, RunControl(t_warmup=20.0, t_sample=100.0, dt_sample=1e-3, tau_fraction=0.25, seed=5,
                                       progress_s=0.0), Diagnostics(profiles=True, z_max=0.5))
    p = prof.attrs
    ticks = p["dt_sample_used"] / p["dt_profile_used"]
    assert p["dt_sample_used"] == a["dt_sample_used"] and ticks == pytest.approx(round(ticks), abs=1e-9) and ticks > 1
    assert 0.25 * p["collision_interval_warmup_s"] / 2 < p["dt_profile_used"] <= 0.25 * p["collision_interval_warmup_s"]
    in_range = float(prof["counts"].sum()) / (ph.N * p["n_samples"] * round(ticks))
    assert in_range > 0.99
    assert float(prof["n"].sum()) * p["diag_dz"] * ph.L ** 2 / ph.N == pytest.approx(in_range, rel=1e-12)
    short = run.simulate(Physics(N=20), RunControl(t_warmup=2.0, t_sample=200.0, dt_sample=1e-3, tau_fraction=0.25,
                                                   seed=5, progress_s=0.0), Diagnostics(profiles=False))
    # theta's decay time (~0.15 s) is beyond what 1 s of warm-up samples resolves (1000 samples / 50 =
    # 20 lags): tau is at least 0.02 s, and the stride is 1/4 of that bound
    assert not short.attrs["tau_theta_measured"] and short.attrs["tau_warmup_s"] == pytest.approx(0.02)
    assert short.attrs["sample_stride"] == 5
