"""Are the error bars right?

1. Synthetic: on AR(1) series, whose variance of the mean is known exactly, the blocking
   estimator recovers it on average over many realisations. The same check flags the naive
   i.i.d. error and Jonsson's uncorrected plateau estimate (what stats.py used before).
2. MD: across independent runs with different seeds, the scatter of theta (and of T_xy, T_z,
   Q_in, Q_pp, Q_z) agrees with the single-run error bars (chi-square test); with the naive
   error bars of the very same runs the same test fails.
3. Adaptive run length: a run stops at the target error ('target') or at the CPU budget
   ('max_cpu_s'), and records what it achieved.
"""
import math

import numpy as np
import pytest
from scipy import stats as st
from scipy.signal import lfilter

from granular import engine
from granular import run
from granular import stats
from granular.params import Diagnostics, Physics, RunControl

# ============================================================================ synthetic AR(1)
N_REAL = 400          # realisations per case
SYS_TOL = 0.05        # allowed systematic bias of <err^2>/var (= 2.5 % on the error bar)


def ar1(phi, n, m, rng):
    """m stationary AR(1) series of length n with unit variance."""
    e = rng.standard_normal((m, n))
    e[:, 0] /= math.sqrt(1.0 - phi ** 2)          # x_0 drawn from the stationary law
    return lfilter([math.sqrt(1.0 - phi ** 2)], [1.0, -phi], e, axis=1)


def var_of_mean(phi, n):
    """Exact variance of the mean of n consecutive samples of a unit-variance AR(1)."""
    k = np.arange(1, n)
    return float(n + 2.0 * np.sum((n - k) * phi ** k)) / n ** 2


def recovery(estimator, X, phi):
    """(<err^2> / exact var, its standard error over the realisations)."""
    r = np.array([estimator(x) ** 2 for x in X]) / var_of_mean(phi, X.shape[1])
    return float(r.mean()), float(r.std(ddof=1) / math.sqrt(r.size))


def recovers(ratio, se):
    """The check: <err^2>/var equals 1 within 3 standard errors of the average over the
    realisations (statistical) plus SYS_TOL (the estimator's systematic allowance: blocking is
    exact only for block sizes >> the correlation time, and the plateau is picked from data)."""
    return abs(ratio - 1.0) <= 3.0 * se + SYS_TOL


CASES = [(0.0, 2 ** 14), (0.5, 2 ** 14), (0.9, 2 ** 14), (0.9, 12_000), (0.99, 2 ** 14)]


@pytest.fixture(scope="module")
def ar1_series():
    rng = np.random.default_rng(20240606)
    return {(phi, n): ar1(phi, n, N_REAL, rng) for phi, n in CASES}


@pytest.mark.slow
@pytest.mark.parametrize("phi, n", CASES)
def test_blocking_recovers_ar1_variance_of_the_mean(ar1_series, phi, n):
    X = ar1_series[phi, n]
    ratio, se = recovery(lambda x: stats.blocking_error(x)[0], X, phi)
    plateau = np.mean([stats.blocking_error(x)[1] for x in X[:50]])
    print(f"AR(1) phi={phi} n={n}: <err^2>/var = {ratio:.3f} +- {se:.3f} "
          f"(error-bar ratio {math.sqrt(ratio):.3f}), plateau found in {100 * plateau:.0f} %")
    assert plateau > 0.95
    assert recovers(ratio, se), (ratio, se)


@pytest.mark.slow
@pytest.mark.parametrize("phi, n", [(0.5, 2 ** 14), (0.9, 2 ** 14), (0.99, 2 ** 14)])
def test_the_recovery_check_flags_wrong_estimators(ar1_series, phi, n):
    X = ar1_series[phi, n]
    naive = recovery(stats.naive_error, X, phi)
    plain = recovery(lambda x: stats.blocking_error(x, correct=False)[0], X, phi)
    print(f"AR(1) phi={phi}: naive <err^2>/var = {naive[0]:.4f} +- {naive[1]:.4f}; "
          f"uncorrected blocking {plain[0]:.3f} +- {plain[1]:.3f}")
    assert not recovers(*naive)
    if phi >= 0.9:      # Jonsson's plain plateau value: -18 % (phi=0.9), -35 % (0.99) in variance
        assert not recovers(*plain)


@pytest.mark.unit
def test_blocking_white_noise_and_edge_cases():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(1000)
    err, plateau = stats.blocking_error(x)
    assert plateau and err == pytest.approx(1 / math.sqrt(1000), rel=0.1)
    assert math.isnan(stats.blocking_error(x[:7])[0])
    assert stats.blocking_error(np.ones(100)) == (0.0, True)
    # too short for its correlation time: no plateau, and the value is a lower bound
    y = ar1(0.999, 1024, 1, rng)[0]
    err, plateau = stats.blocking_error(y)
    assert not plateau and err < math.sqrt(var_of_mean(0.999, 1024))
    # every sample is used: odd lengths do not throw away up to half the series
    n, s, gam, used = stats.blocking_levels(rng.standard_normal(1500))
    assert n[0] == 1500 and used[1] == 1500 and used[2] == 1500 and used[3] == 1496


@pytest.mark.unit
def test_ratio_error_matches_the_scatter_over_realisations():
    """Independent reference: the spread of mean(a)/mean(b) over 400 independent correlated
    realisations, not the delta-method formula itself."""
    rng = np.random.default_rng(2)
    A = 2.0 + 0.1 * ar1(0.8, 4096, 400, rng)
    B = 4.0 + 0.1 * ar1(0.8, 4096, 400, rng)
    res = [stats.ratio_error(a, b) for a, b in zip(A, B)]
    r = np.array([x[0] for x in res])
    err = np.array([x[1] for x in res])
    assert all(x[2] for x in res)                                        # plateaus found
    assert r[0] == pytest.approx(A[0].mean() / B[0].mean(), rel=1e-14)
    # the rms error bar equals the realisations' scatter (chi2 of 400: +-7 % at 1 sigma, allow 3)
    assert np.sqrt(np.mean(err ** 2)) / r.std(ddof=1) == pytest.approx(1.0, abs=0.2)
    assert r.mean() == pytest.approx(0.5, abs=4 * r.std(ddof=1) / math.sqrt(r.size))


@pytest.mark.unit
def test_ratio_error_check_flags_an_error_bar_that_ignores_correlation():
    rng = np.random.default_rng(2)
    A = 2.0 + 0.1 * ar1(0.8, 4096, 400, rng)
    B = 4.0 + 0.1 * ar1(0.8, 4096, 400, rng)
    r = A.mean(axis=1) / B.mean(axis=1)
    naive = np.array([np.std(a / b.mean() - (a.mean() / b.mean()) * b / b.mean(), ddof=1) / math.sqrt(a.size)
                      for a, b in zip(A, B)])
    assert np.sqrt(np.mean(naive ** 2)) / r.std(ddof=1) < 0.8           # the same check rejects it


# ============================================================================ MD, many seeds
SEEDS = range(1, 17)
MD_PHYS = Physics(N=20)          # fig1a geometry, 20 spheres: ~1e5 collisions per CPU second
# 1000 s: the bulk temperatures of this tall, dilute gas relax with the total energy (tau ~ E/Q_pp
# ~ 5 s, correlations visible up to ~10 s blocks), so a plateau needs >~ 100 such blocks. With
# 100 s runs blocking finds its "plateau" at 24 blocks and T_z's error bars come out 35 % low;
# stats.blocking_error now reports plateau=False there (min_blocks). Samples every 0.1 s: far
# below every correlation time here, and it keeps the per-batch error trace cheap.
MD_CTRL = dict(t_warmup=10.0, t_sample=1000.0, dt_sample=0.1, target_rel_err=0.0, max_cpu_s=0.0,
               progress_s=0.0)
QUANTITIES = ("theta", "T_xy_mean", "T_z_mean", "Q_pp", "Q_z")
P_MIN = 1e-3                     # two-sided: chi2 must be neither too large nor too small


def chi2_consistency(values, errors):
    """chi^2 of independent estimates about their weighted mean, dof, and the two one-sided
    p-values (P(chi2 >= observed): errors too small; P(chi2 <= observed): errors too large)."""
    v, e = np.asarray(values, float), np.asarray(errors, float)
    w = 1.0 / e ** 2
    mean = float((w * v).sum() / w.sum())
    chi2 = float((((v - mean) / e) ** 2).sum())
    dof = v.size - 1
    return chi2, dof, float(st.chi2.sf(chi2, dof)), float(st.chi2.cdf(chi2, dof))


def consistent(chi2, dof, p_hi, p_lo):
    return p_hi > P_MIN and p_lo > P_MIN


@pytest.fixture(scope="module")
def md_runs():
    """Independent runs (one per seed) and, for each, the sample series simulate() used."""
    runs, series = [], []
    with pytest.MonkeyPatch.context() as mp:
        kept = {}
        orig = run._theta

        def spy(S):                       # the last, longest call is _dataset's on the whole sample
            if S.shape[0] >= kept.get("n", 0):
                kept["n"], kept["S"] = S.shape[0], np.array(S)
            return orig(S)

        mp.setattr(run, "_theta", spy)
        for seed in SEEDS:
            kept.clear()
            ds = run.simulate(MD_PHYS, RunControl(seed=seed, **MD_CTRL), Diagnostics(profiles=False, budget=True))
            runs.append(ds)
            series.append(kept["S"])
    return runs, series


@pytest.mark.slow
def test_md_scatter_over_seeds_matches_the_error_bars(md_runs):
    runs, _ = md_runs
    assert all(r.attrs["stop_reason"] == "t_sample" and r.attrs["theta_err_plateau"] for r in runs)
    assert len({float(r["theta"]) for r in runs}) == len(runs)           # really independent runs
    report = []
    for q in QUANTITIES:
        v = [float(r[q]) for r in runs]
        e = [float(r[q + "_err"]) for r in runs]
        res = chi2_consistency(v, e)
        scatter = np.std(v, ddof=1) / math.sqrt(np.mean(np.square(e)))
        report.append((q, res, scatter))
        print(f"{q:10s} chi2 = {res[0]:6.2f} / {res[1]} dof, P(>=) = {res[2]:.3f}, P(<=) = {res[3]:.3f}, "
              f"scatter / rms error bar = {scatter:.2f}")
    bad = [(q, res) for q, res, _ in report if not consistent(*res)]
    assert not bad, bad


MD_CTRL_ADAPTIVE = dict(MD_CTRL, t_warmup=100.0, dt_sample=0.01, tau_fraction=0.25)


@pytest.fixture(scope="module")
def md_runs_adaptive():
    """The same runs with the sampling interval chosen from the warm-up's correlation time."""
    return [run.simulate(MD_PHYS, RunControl(seed=seed, **MD_CTRL_ADAPTIVE), Diagnostics(profiles=False, budget=True))
            for seed in SEEDS]


@pytest.mark.slow
def test_md_error_bars_hold_with_adaptive_sampling(md_runs_adaptive):
    """Blocking stays right when the runs sample every tau_fraction x their measured correlation time."""
    runs = md_runs_adaptive
    assert all(r.attrs["stop_reason"] == "t_sample" and r.attrs["theta_err_plateau"] for r in runs)
    assert all(r.attrs["sample_stride"] > 1 and r.attrs["tau_theta_measured"] for r in runs)   # it adapted
    bad = []
    for q in QUANTITIES:
        res = _chi2_of(runs, q)
        print(f"{q:10s} chi2 = {res[0]:6.2f} / {res[1]} dof, P(>=) = {res[2]:.3f}, P(<=) = {res[3]:.3f}, "
              f"dt_sample_used {sorted({r.attrs['dt_sample_used'] for r in runs})}")
        bad += [] if consistent(*res) else [(q, res)]
    assert not bad, bad


def _chi2_of(runs, q):
    return chi2_consistency([float(r[q]) for r in runs], [float(r[q + "_err"]) for r in runs])


@pytest.mark.slow
def test_md_q_in_error_bars_are_not_too_small(md_runs):
    """Q_in's error bars are conservative (one-sided test only). Measured: scatter / rms error bar
    ~0.6 (chi2 ~5 / 15 dof): the plate's energy input is spiky on short times and anti-correlated on
    long ones (int Q_in dt = Delta E + int (Q_pp + Q_w) dt), so its blocking curve keeps falling after
    the first plateau. A sharper error would come from the Q_pp + Q_w series (run._budget)."""
    res = _chi2_of(md_runs[0], "Q_in")
    print(f"Q_in chi2 = {res[0]:.2f} / {res[1]} dof, P(>=) = {res[2]:.3f}, P(<=) = {res[3]:.4f}")
    assert res[2] > P_MIN


@pytest.mark.slow
def test_md_naive_error_bars_fail_the_same_check(md_runs):
    runs, series = md_runs
    v, e_naive, e_block = [], [], []
    for ds, S in zip(runs, series):
        txy = 0.5 * (S[:, engine.S_TX] + S[:, engine.S_TY])
        tz = S[:, engine.S_TZ]
        r = txy.mean() / tz.mean()
        assert r == pytest.approx(float(ds["theta"]), rel=1e-12)          # the series behind the run's theta
        v.append(r)
        e_naive.append(stats.naive_error((txy - r * tz) / tz.mean()))
        e_block.append(float(ds["theta_err"]))
    res = chi2_consistency(v, e_naive)
    ratio = np.mean(e_block) / np.mean(e_naive)
    print(f"naive theta errors: chi2 = {res[0]:.1f} / {res[1]} dof, P(>=) = {res[2]:.2e}; "
          f"blocking / naive error = {ratio:.1f}")
    assert not consistent(*res)


@pytest.mark.slow
def test_md_error_trace_falls_like_one_over_sqrt_time(md_runs):
    """The per-batch trace is usable on log axes: over its last decade the relative error of theta
    falls like t^(-1/2) (slope fitted per run, averaged over the seeds)."""
    runs, _ = md_runs
    slopes = []
    for ds in runs:
        t, rel = ds["trace_sim_time"].values, ds["trace_theta_rel_err"].values
        assert np.all(np.diff(t) > 0) and np.all(np.diff(ds["trace_cpu_time"].values) >= 0)
        ok = (t >= t[-1] / 10) & np.isfinite(rel) & (rel > 0)
        slopes.append(np.polyfit(np.log(t[ok]), np.log(rel[ok]), 1)[0])
    m, se = float(np.mean(slopes)), float(np.std(slopes, ddof=1) / math.sqrt(len(slopes)))
    print(f"trace slope d log(rel err) / d log t = {m:.3f} +- {se:.3f} over {len(slopes)} runs")
    assert abs(m + 0.5) < 3 * se + 0.1


# ============================================================================ adaptive run length
def _run(**ctrl):
    c = dict(t_warmup=1.0, t_sample=200.0, dt_sample=2.0e-3, min_t_sample=0.0, progress_s=0.0, seed=7)
    c.update(ctrl)
    return run.simulate(MD_PHYS, RunControl(**c), Diagnostics(profiles=False, budget=False))


@pytest.mark.unit
def test_loose_target_stops_early_with_target():
    target = 0.05
    ds = _run(target_rel_err=target, max_cpu_s=0.0)
    rel = float(ds["theta_err"]) / float(ds["theta"])
    tr = ds["trace_theta_rel_err"].values
    print(f"target {target}: stopped after {ds.attrs['sim_time_s']:.1f} s of 200 s, rel err {rel:.4f}")
    assert ds.attrs["stop_reason"] == "target"
    assert ds.attrs["sim_time_s"] < 0.5 * 200.0
    assert rel < target and tr[-1] == pytest.approx(rel, rel=1e-12)    # the file records what it achieved
    # ... at the first evaluation that may stop (from batch MIN_BATCHES on; theta's error is
    # evaluated on run.next_evaluation's schedule, every nb / EVAL_GAP batches once the target is near)
    dt = ds.attrs["dt_sample_used"]
    batch = (round(200.0 / dt) // run.N_BATCHES) * dt          # a batch's simulated time (whole rows)
    may_stop = (ds["trace_sim_time"].values >= run.MIN_BATCHES * batch * (1 - 1e-9)) \
        & ds["trace_theta_plateau"].values.astype(bool)
    assert may_stop[-1] and np.all(tr[may_stop][:-1] >= target)


@pytest.mark.unit
def test_tiny_cpu_budget_stops_with_max_cpu_s():
    # max_cpu_s bounds warm-up and sampling together: a budget spent in the warm-up leaves one
    # sample, no error estimate, and a run flagged as not warmed up and not steady
    ds = _run(target_rel_err=0.0, max_cpu_s=1e-6)
    assert ds.attrs["stop_reason"] == "max_cpu_s"
    assert ds.attrs["warmup_complete"] == 0 and ds.attrs["steady_state"] == 0
    assert ds.attrs["sim_time_s"] < 200.0 and ds.sizes["trace"] == 1
    assert not math.isfinite(float(ds["theta_err"]))
    # a budget that covers the warm-up but not the sampling, by orders of magnitude either way (no
    # threshold from another run's CPU time): a 1 ms warm-up (microseconds of CPU) and a 1e4 s
    # sample (~100 CPU s): cut after the first batches, warmed up
    ds = _run(target_rel_err=0.0, max_cpu_s=0.3, t_warmup=1e-3, t_sample=1e4, dt_sample=0.1)
    assert ds.attrs["stop_reason"] == "max_cpu_s" and ds.attrs["warmup_complete"] == 1
    assert ds.attrs["sim_time_s"] < 1e4


@pytest.mark.unit
def test_without_target_or_budget_runs_to_t_sample():
    ds = _run(t_sample=20.0, target_rel_err=0.0, max_cpu_s=0.0)
    assert ds.attrs["stop_reason"] == "t_sample"
    assert 20.0 * (1 - 1 / run.N_BATCHES) <= ds.attrs["sim_time_s"] <= 20.0   # whole batches
    schedule, nb = [], 1
    while nb < run.N_BATCHES:
        schedule.append(nb)
        nb = run.next_evaluation(nb, math.nan, 0.0)
    assert ds.sizes["trace"] == len(schedule) + 1             # the schedule, and the last batch


@pytest.mark.unit
def test_chi2_quantiles_without_scipy_match_scipy():
    """The blocking test's chi-square quantiles, computed without scipy (a simulate job does not
    import it), are scipy's to round-off, from 1 to 60 degrees of freedom and in both tails."""
    from scipy.special import gammaincinv
    for p in (0.01, 0.5, 0.9, 0.99, 0.999):
        q = stats._chi2_quantiles(p, 60)
        np.testing.assert_allclose(q, st.chi2.ppf(p, np.arange(60, 0, -1)), rtol=1e-12)
    for a in (0.05, 0.5, 3.7, 150.0, 1e4):
        for p in (1e-6, 0.3, 0.99):
            assert stats.gamma_p_inverse(a, p) == pytest.approx(gammaincinv(a, p), rel=1e-12)
            assert stats.gamma_pq(a, stats.gamma_p_inverse(a, p))[0] == pytest.approx(p, rel=1e-12)
