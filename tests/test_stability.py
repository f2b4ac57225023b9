"""Numerical-stability suite: every case's expected behaviour, at the quick level.

The cases live in the package granular/stability/ (also run by the `stability` section at the full
level, which writes results/stability/summary.nc and paper_figures/STABILITY.md). The bad-config
checks of the workflow are in tests/test_workflow.py (test_bad_config_fails_before_any_job). Known bugs of the engine, the
run driver and the theory were strict xfails here until fixed; each test keeps the numbers in its docstring.

Already covered elsewhere (not repeated): F, G vs mpmath/quadrature on 1e-6 <= theta <= 1.5 and
psi_triangle vs mpmath on 60 points (tests/test_theory.py); the eq. (11) residual at the extreme e_p
(test_eq11_extremes); solver residuals on 8 cases (test_solver_residuals); grazing sine-plate
roots against brute force (tests/test_engine.py); the undamped-gas runaway (test_engine.py, repeated
here as a suite case on its own parameters).
"""
import math
import time

import numpy as np
import pytest

from conftest import ROOT
from granular import checks
from granular import theory
from granular.stability import (common, dense_cases, driven_cases, exact_cases, input_cases, probes, record,
                                runner, theory_cases)

unit = pytest.mark.unit
slow = pytest.mark.slow


@pytest.fixture(scope="module")
def _jit():
    from granular.run import warm_jit
    warm_jit()


@pytest.fixture(autouse=True)
def _warm_jit_for_slow_tests(request):
    if request.node.get_closest_marker("slow"):
        request.getfixturevalue("_jit")


def run(name):
    rec = runner.run_case_inline(name, "quick")
    print(f"\n{name}: {rec.outcome}\n  {rec.conservation}\n  {rec.overlap}\n  {rec.guards}")
    return rec


# ============================================================================= engine
@slow
@pytest.mark.parametrize("e_p", [0.3, 0.5])
def test_collapse_hcs(e_p):
    r = run(f"collapse_hcs_ep{e_p}")
    m = r.metrics
    assert abs(m["rate_ratio"] - 1) < 0.03                      # Enskog-CS collision rate
    assert abs(m["onset_ratio"] - 1) < 4 * m["onset_err"]       # (1 - e^2) T lost per collision
    assert m["book_rel"] < 1e-12 and m["momentum_rel"] < 1e-10     # every replica, guard off included
    assert m["min_pair_gap"] > -probes.OVERLAP_TOL and m["state_finite"]
    assert abs(m["loss_change_sigma"]) < 4
    assert r.n_plate_fix == 0
    assert r.passed and "momentum" in r.expected and "TC guard actions" in r.expected


@unit
def test_judge_generates_the_text_and_flags_a_failed_check():
    rec = record.Record(case="x", outcome="ran")
    rec.judge([checks.check("a", 0.0, 1.0), checks.check("b", 5.0, 1.0, op="<="), checks.check("c", 9.0, 0, op="info")],
              "intro")
    assert rec.expected == "intro: a |x| <= 1; b <= 1; c (reported)"
    assert not rec.passed and rec.outcome == "ran; FAIL: b = 5"
    rec.judge([checks.check("a", 0.0, 1.0), checks.check("c", 9.0, 0, op="info")])
    assert rec.passed
    rec.judge([checks.check("c", 9.0, 0, op="info")])               # nothing judged: not a pass
    assert not rec.passed


def _each_check_can_fail(checks_fn, good, wrong):
    """checks_fn(good) passes; each (key, bad value) of ``wrong`` makes at least one check FAIL;
    together they fail every judged check (so no check of the case is one that cannot fail)."""
    cs = checks_fn(good)
    assert checks.all_pass(cs), [(c["name"], checks.status(c)) for c in cs]
    failed = set()
    for key, bad in wrong:
        out = checks_fn({**good, key: bad})
        names = {c["name"] for c in out if checks.status(c) == "FAIL"}
        assert names, (key, bad)
        failed |= names
    assert failed == {c["name"] for c in cs if c["op"] != "info"}


@slow
@pytest.mark.parametrize("e_p", [0.3, 0.5])
def test_collapse_bed_theta_vs_guard_threshold(e_p):
    r = run(f"collapse_bed_ep{e_p}")
    m = r.metrics
    assert m["sigma_max"] >= 0.15                               # a dense bed
    assert abs(m["theta_change_sigma"]) < 4                      # t_c -> t_c/10 does not move theta
    assert m["budget_residual_rel"] < 1e-10
    assert r.n_plate_fix == 0 and r.passed
    assert r.expected.endswith(checks.expected_text(dense_cases.collapse_bed_checks(m)))


@unit
def test_collapse_bed_checks_can_fail():
    good = {"n_not_t_sample": 0, "n_nonfinite": 0, "budget_residual_rel": 1e-15, "plate_fix": 0, "sigma_max": 0.2,
            "theta_change_sigma": 0.5, "guard_fraction_1e-7": 1e-3, "guard_fraction_1e-8": 1e-4}
    _each_check_can_fail(dense_cases.collapse_bed_checks, good, [
        ("n_not_t_sample", 1), ("n_nonfinite", 1), ("budget_residual_rel", 1e-8), ("plate_fix", 1),
        ("sigma_max", 0.1), ("theta_change_sigma", -4.5)])


@slow
def test_no_dissipation_is_diagnosed():
    r = run("no_dissipation")
    assert r.passed and "no_steady_state" in r.outcome
    assert r.metrics["energy_gain_rel"] >= 0.5 and r.metrics["Q_dissipated"] == 0.0


@unit
def test_no_dissipation_checks_can_fail():
    good = {"stop_reason": "no_steady_state", "sim_time_s": 300.0, "t_sample": 2000.0, "steady_state": 0,
            "energy_gain_rel": 2.0, "Q_dissipated": 0.0, "budget_residual_rel": 1e-16, "plate_fix": 0}
    _each_check_can_fail(driven_cases.no_dissipation_checks, good, [
        ("stop_reason", "t_sample"), ("steady_state", 1), ("energy_gain_rel", 0.1), ("Q_dissipated", 1e-6),
        ("budget_residual_rel", 1e-6), ("plate_fix", 1)])
    # ran to the end of t_sample although flagged as a runaway: not the expected early stop
    assert not checks.all_pass(driven_cases.no_dissipation_checks({**good, "sim_time_s": 2000.0}))


@pytest.fixture(scope="module")
def weak():
    return run("weak_shaking")


@slow
def test_weak_shaking_guards_act_no_overlap_no_nan(weak):
    m = weak.metrics
    assert m["stop_reason"] == "max_cpu_s"
    assert m["n_guard"] > 0 and m["guards_direct"] > 0          # the guards act and are counted
    assert m["outputs_finite"] and m["state_finite"]
    assert m["min_pair_gap"] > -probes.OVERLAP_TOL and m["min_plate_gap"] > -probes.PLATE_TOL
    assert weak.n_plate_fix == 0 and m["plate_fix_direct"] == 0
    assert m["events_per_sim_s"] > 1e7                          # the event rate diverges


@slow
def test_weak_shaking_is_stopped_by_its_cpu_budget(weak):
    """The budget stops the run long before t_sample (Gamma = 0.4 bed at ~7e7 events per simulated
    s); no CPU-time threshold is asserted (machine-dependent), the CPU used is reported."""
    m = weak.metrics
    assert m["stop_reason"] == "max_cpu_s" and m["sim_time_s"] < 20.0
    assert "sampling CPU / max_cpu_s (reported)" in weak.expected


@slow
def test_weak_shaking_warmup_within_cpu_budget():
    """The warm-up counts against max_cpu_s (it once spent ~20 CPU s for a 0.5 s budget)."""
    r = runner.run_case("weak_shaking_warmup_budget", "quick")
    print(r.outcome)
    assert r.passed


@slow
def test_strong_shaking():
    r = run("strong_shaking_G161")
    m = r.metrics
    assert m["Gamma"] > 100 and r.n_plate_fix == 0
    assert abs(m["gain_dev_sigma"]) < 4 and m["plate_iter_per_hit"] < 30
    assert r.passed and "searches at their iteration cap" in r.expected


@unit
def test_strong_shaking_gain_check_catches_a_5_percent_error():
    """At the full level's 1 % standard error, a plate input 5 % off fails; so does a run too short
    to resolve it (the quick runs' ~20 % error is reported only)."""
    assert all(checks.status(c) == "pass" for c in driven_cases.gain_checks(1.0, driven_cases.GAIN_REL_ERR))
    assert checks.status(driven_cases.gain_checks(1.05, driven_cases.GAIN_REL_ERR)[0]) == "FAIL"
    assert checks.status(driven_cases.gain_checks(0.95, driven_cases.GAIN_REL_ERR)[0]) == "FAIL"
    assert checks.status(driven_cases.gain_checks(1.0, 0.02)[1]) == "FAIL"
    assert checks.status(driven_cases.gain_checks(1.0, 0.2, full=False)[1]) == "info"


def _snap_and_cap(rec):
    cap = next(c for c in rec.checks if "iteration cap" in c["name"])
    snap = next(c for c in rec.checks if "snap" in c["name"])
    return cap, snap


def _bad_plate_values_are_flagged(rec):
    cap, snap = _snap_and_cap(rec)
    assert checks.status(cap) == "pass" and checks.status(snap) == "pass", (cap, snap)
    # the same checks with one capped search, or a snap of 100 x the bound (either sign)
    scale = (snap["tolerance"] - probes.engine_contact_floor()) / (checks.SNAP_ULPS * checks.EPS)
    assert checks.status(probes.plate_contact_checks("p", 0.0, 1, scale)[0]) == "FAIL"
    for bad in (100 * snap["tolerance"], -100 * snap["tolerance"]):
        assert checks.status(probes.plate_contact_checks("p", bad, 0, scale)[1]) == "FAIL"


@slow
def test_grazing_contacts_at_high_frequency():
    r = run("grazing_hf")
    m = r.metrics
    assert m["min_plate_gap"] > -probes.PLATE_TOL and m["min_pair_gap"] > -probes.OVERLAP_TOL
    assert r.n_plate_fix == 0 and m["plate_iter_per_hit"] < 100 and r.passed
    _bad_plate_values_are_flagged(r)


@slow
def test_single_particle_static_elastic():
    r = run("single_static_elastic")
    m = r.metrics
    assert m["energy_dev"] < 1e-12
    assert abs(m["n_plate"] - m["n_plate_analytic"]) <= 1 and abs(m["n_wall"] - m["n_wall_analytic"]) <= 1
    assert r.passed and "wall hits - analytic |x| <= 1" in r.expected


@slow
def test_single_particle_sine_energy_input():
    r = run("single_sine_qin")
    assert abs(r.metrics["dev_sigma"]) < 4 and r.metrics["gain_ratio_err"] < 0.03 and r.passed


@slow
def test_near_1d_column():
    r = run("column_1d")
    assert r.metrics["kxy_dev"] < 1e-12 and r.metrics["min_pair_gap"] > -probes.OVERLAP_TOL
    assert r.n_guard_tc > 0                 # 1D inelastic collapse: the guard has to act
    assert abs(r.metrics["n_wall_1"] - r.metrics["n_wall_1_analytic"]) <= 1       # the +-1 the text states
    assert r.passed and "TC guard actions" in r.expected


@unit
def test_column_1d_checks_can_fail():
    good = {"min_pair_gap": -1e-15, "min_wall_gap": 0.0, "min_plate_gap": 1e-18, "state_finite": True, "plate_fix": 0,
            "guard_tc": 1000, "kxy_dev": 0.0, "n_wall_1": 1060, "n_wall_1_analytic": 1060, "ok_1": True}
    _each_check_can_fail(dense_cases.column_1d_checks, good, [
        ("min_pair_gap", -1e-6), ("min_wall_gap", -1e-6), ("min_plate_gap", -1e-9), ("state_finite", False),
        ("plate_fix", 1), ("guard_tc", 0), ("kxy_dev", 1e-10), ("n_wall_1", 1062), ("ok_1", False)])


@slow
def test_walls_ew0():
    """The horizontal balance is an identity (bookkeeping); the physics against the model is reported."""
    r = run("walls_ew0")
    assert abs(r.metrics["xy_balance_sigma"]) < 4 and r.passed
    kinds = {c["name"]: c["kind"] for c in r.checks}
    assert kinds["horizontal balance (Q_z - Q_pp - Q_w)/sigma"] == "bookkeeping"
    assert kinds["theta / dilute model"] == "info" and kinds["Q_w / eq. (12) at the measured T_xy"] == "info"


@slow
@pytest.mark.parametrize("drive", ["static", "sine"])
def test_tall_flight(drive):
    r = run(f"tall_flight_{drive}")
    m = r.metrics
    assert m["apex_rel_err"] < 1e-12 and m["land_rel_err"] < 1e-12 and r.passed
    _bad_plate_values_are_flagged(r)


@slow
def test_tall_flight_without_walls_control():
    assert exact_cases.tall_flight_walls_run(0.0)["n_plate_fix"] == 0


@slow
def test_tall_flight_with_many_wall_hits_keeps_particle_on_plate():
    """~3e5 wall hits in one flight (150 m/s up, 100 m/s sideways): a wall hit must not touch the
    vertical parabola, or the cached plate time drifts from it (it did: 3 of 3 contacts below the
    plate by up to 2e-9 m, before walls re-anchored the normal coordinate instead of advancing)."""
    cnt = exact_cases.tall_flight_walls_run(100.0)
    assert cnt["n_plate_fix"] == 0


@slow
def test_long_elastic_short_version():
    r = run("long_elastic")
    m = r.metrics
    assert r.n_events >= exact_cases.LONG_ELASTIC_EVENTS["quick"]
    assert abs(m["drift_per_event_eps"]) <= exact_cases.DRIFT_ULPS and m["min_pair_gap"] > -probes.OVERLAP_TOL and r.passed
    assert m["drift_err_eps"] <= exact_cases.DRIFT_ULPS / 3          # the drift check is conclusive at this length


@unit
def test_long_elastic_length_is_derived_from_the_drift_tolerance():
    """The drift check needs (4 sigma / tol)^2 events (sigma = 0.046 eps measured): a few hundred;
    both levels run thousands of times that, and full is never shorter than quick."""
    need = exact_cases.drift_events_needed(0.046)
    assert 300 <= need <= 400
    assert exact_cases.LONG_ELASTIC_EVENTS["full"] >= exact_cases.LONG_ELASTIC_EVENTS["quick"] >= 1000 * need


@unit
def test_single_sine_qin_trials_give_its_standard_error():
    """qin_trials: relative standard deviation c / (sqrt 2 a w) per trial over sqrt(n) = QIN_REL_ERR;
    the full level is never below quick's 20000."""
    n = exact_cases.qin_trials(3.5)
    assert 3.5 / math.sqrt(2) / math.sqrt(n) == pytest.approx(exact_cases.QIN_REL_ERR, rel=1e-3)
    assert n >= 20_000


def _energy_walk(n_blocks, step_eps, drift_eps, events_per_block=1000, seed=1):
    """E/E0 - 1 of a round-off random walk (step_eps x eps per event) with a drift per event."""
    eps = np.finfo(float).eps
    rng = np.random.default_rng(seed)
    n = events_per_block * np.arange(n_blocks + 1)
    steps = rng.normal(0.0, step_eps * eps * math.sqrt(events_per_block), n_blocks)
    x = np.r_[0.0, np.cumsum(steps)] + drift_eps * eps * n
    return n, x, float(np.abs(x).max())


@unit
def test_energy_drift_checks_catch_a_drift_and_a_large_walk():
    """A round-off walk (0.05 eps per event, as measured) passes; a drift of 2 x DRIFT_ULPS per
    event fails the drift check; a walk 1000 x round-off breaks the sqrt(n) envelope."""
    ok = exact_cases.energy_drift_checks(*_energy_walk(2000, 0.05, 0.0))
    assert [checks.status(c) for c in ok] == ["pass", "pass", "info"]
    assert ok[2]["value"] == pytest.approx(0.05, rel=0.1)        # the step is recovered from the increments
    drift = exact_cases.energy_drift_checks(*_energy_walk(2000, 0.05, 2 * exact_cases.DRIFT_ULPS))
    assert checks.status(drift[0]) == "FAIL"
    walk = exact_cases.energy_drift_checks(*_energy_walk(2000, 1000.0, 0.0))
    assert checks.status(walk[1]) == "FAIL"
    # too short to decide a drift of the tolerance's size: inconclusive, never a pass
    drift = exact_cases.energy_drift_checks(*_energy_walk(3, 50.0, 0.0, events_per_block=10))
    assert checks.status(drift[0]) == "inconclusive"


# ============================================================================= theory
@unit
def test_FG_limits_vs_mpmath():
    r = run("theory_FG_limits")
    for k in ("G", "F", "F1", "h", "K"):
        assert r.metrics[f"worst_{k}"] < 1e-13, k
    assert r.passed


@unit
def test_theory_case_checks_can_fail():
    """Each theory case's checks, fed one deliberately wrong number at a time."""
    fg = {**{f"worst_{k}": 3e-16 for k in ("G", "F", "F1", "h", "K")}, "G0_err": 0.0, "F0_err": 0.0}
    _each_check_can_fail(theory_cases.fg_limits_checks, fg, [*[(f"worst_{k}", 1e-12) for k in ("G", "F", "F1", "h", "K")],
                                                  ("worst_G", math.inf), ("G0_err", 2e-16), ("F0_err", 1e-14)])
    pr = {"n_nonfinite": 0, "n_out_of_bounds": 0, "max_dlnpsi": 1.0, "tri_vs_mp": 4e-16, "psi_1e12_minus_1": 0.0,
          "n_bad_gamma_accepted": 0, "drive_named": 1}
    _each_check_can_fail(theory_cases.psi_range_checks, pr, [("n_nonfinite", 1), ("n_out_of_bounds", 1), ("max_dlnpsi", 2.5),
                                                  ("tri_vs_mp", 1e-13), ("psi_1e12_minus_1", 1e-14),
                                                  ("n_bad_gamma_accepted", 1), ("drive_named", 0)])
    te = {"worst_theta_rel": 5e-16, "worst_delta_rel": 5e-16, "theta1_err": 0.0}
    _each_check_can_fail(theory_cases.theta_ep_checks, te, [("worst_theta_rel", 1e-13), ("worst_delta_rel", 1e-9),
                                                 ("theta1_err", 1e-16)])
    sv = {"n_failed": 0, "worst_residual": 4e-15, "worst_vs_mp": 2e-15, "n_ew1_not_eq11": 0, "worst_scaling_ew1": 2e-16,
          "worst_weak_ew0_vs_eq11": 0.0, "n_strong_ew0_not_below": 0}
    _each_check_can_fail(theory_cases.solver_checks, sv, [("n_failed", 1), ("worst_residual", 1e-11), ("worst_vs_mp", 1e-10),
                                               ("n_ew1_not_eq11", 1), ("worst_scaling_ew1", 1e-11),
                                               ("worst_weak_ew0_vs_eq11", 1e-8), ("n_strong_ew0_not_below", 1)])


@unit
def test_psi_mc_is_sized_to_its_tolerance_and_catches_a_wrong_psi():
    """The MC size gives a standard error of PSI_MC_ERR x the tolerance; at that size a psi 3 %
    off (the size of psi(3) - 1, i.e. the unity model) fails, and an undersized MC is inconclusive."""
    n = theory_cases.psi_mc_sample_size(0.6)
    assert 0.6 / math.sqrt(n) == pytest.approx(theory_cases.PSI_MC_ERR * theory_cases.PSI_MC_TOL, rel=1e-3)
    err = theory_cases.PSI_MC_ERR * theory_cases.PSI_MC_TOL
    row = ("sine", 3.0, 1.0, err, 1.0, n)
    assert checks.status(theory_cases.psi_mc_checks([row])[0]) == "pass"
    assert checks.status(theory_cases.psi_mc_checks([("sine", 3.0, 1.03, err, 1.0, n)])[0]) == "FAIL"
    assert checks.status(theory_cases.psi_mc_checks([("sine", 3.0, 1.0, 0.01, 1.0, 100)])[0]) == "inconclusive"


@unit
def test_psi_mc_strata_and_their_error():
    """Two points in every cell of the m x m grid; on a smooth integrand the pair-difference error
    matches the scatter of independent replicas (and is far below the iid error)."""
    rng = np.random.default_rng(3)
    ut, uc, m = theory_cases._stratified_uniforms(4000, rng)
    assert ut.size == 2 * m * m >= 4000
    cells = np.floor(ut * m).astype(int) * m + np.floor(uc * m).astype(int)
    assert np.array_equal(np.bincount(cells, minlength=m * m), np.full(m * m, 2))
    means, errs = [], []
    for _ in range(40):
        ut, uc, m = theory_cases._stratified_uniforms(2000, rng)
        x = np.cos(2 * math.pi * ut) * np.sqrt(-np.log(1.0 - uc))
        d = x[0::2] - x[1::2]
        means.append(x.mean())
        errs.append(math.sqrt(np.sum(d * d) / 4) / (m * m))
    assert np.std(means, ddof=1) == pytest.approx(np.mean(errs), rel=0.35)
    assert np.mean(errs) < 0.2 * x.std() / math.sqrt(x.size)


@unit
def test_FG_finite_for_tiny_theta():
    """Below theta = 1.1e-16, 1 - theta rounds to 1; Lam must use ln(theta) (it gave NaN)."""
    for th in (5e-324, 1e-300, 1e-30, 1e-17):
        with np.errstate(all="ignore"):
            assert float(theory.G(th)) == pytest.approx(1.0, rel=1e-15)
            assert float(theory.F(th, 0.5)) == pytest.approx(1.0, rel=1e-15)


@unit
def test_solver_extreme_wall_dissipation_is_clear():
    with np.errstate(all="ignore"):
        try:
            r = theory.solve(1, 1.18e-3, 4.8e-2, 0.9, 0.0, "triangle", 10.0, 1e5)
        except Exception as e:           # only a named model error is acceptable
            assert isinstance(e, theory.TheoryError), repr(e)
            return
    assert r.converged and 0 < r.theta < 1e-10 and math.isfinite(r.T_z)


@slow
def test_psi_range():
    assert run("theory_psi_range").passed


@slow
def test_psi_against_independent_monte_carlo():
    r = run("theory_psi_mc")
    assert r.passed and all(checks.status(c) == "pass" for c in r.checks)
    assert all(v <= theory_cases.PSI_MC_TOL / 3 for k, v in r.metrics.items() if k.endswith("_rel_err"))


@unit
def test_theta_of_e_p_vs_mpmath():
    r = run("theory_theta_ep")
    assert r.metrics["worst_theta_rel"] < 1e-14 and r.metrics["worst_delta_rel"] < 1e-10 and r.passed


@slow
def test_general_solver_range():
    r = run("theory_solver")
    assert r.metrics["worst_vs_mp"] < 1e-11 and r.metrics["worst_residual"] < 1e-12 and r.passed


# ============================================================================= bad input
@slow
@pytest.mark.parametrize("name,override,key", input_cases.BAD_CLI, ids=[c[0] for c in input_cases.BAD_CLI])
def test_cli_bad_input(tmp_path, name, override, key):
    out = tmp_path / "run.nc"
    code, err, exists = input_cases.cli_bad_input(override, out)
    assert code == 2, err
    assert input_cases.names_parameter(err.strip().splitlines()[-1], key), err
    assert not exists and not list(tmp_path.iterdir())


@unit
def test_bad_input_checks_can_fail():
    """The cli_* checks on what a wrong exit, message or output would give."""
    good = input_cases.bad_cli_checks(2, "error: invalid parameter 'e_p': restitution", "e_p", False, [])
    assert checks.all_pass(good)
    for bad in (input_cases.bad_cli_checks(1, "error: invalid parameter 'e_p'", "e_p", False, []),
                input_cases.bad_cli_checks(2, "error: invalid parameter 'e_w'", "e_p", False, []),
                input_cases.bad_cli_checks(2, "error: --e-p", "e_p", True, []),
                input_cases.bad_cli_checks(2, "error: --e-p", "e_p", False, ["run.nc.tmp"])):
        assert not checks.all_pass(bad)


@slow
def test_cli_case_states_its_checks():
    r = run("cli_restitution")
    assert r.passed and r.expected.startswith("simulate.py --e-p 1.5: exit code - 2")


@slow
def test_workflow_unknown_stability_case(repo_copy):
    import subprocess
    import sys
    import yaml
    cfg = yaml.safe_load((ROOT / "tests" / "config_test.yaml").read_text())
    cfg["stability"] = {"level": "quick", "cases": ["tall_flight_static", "no_such_case"]}
    (repo_copy / "bad_stab.yaml").write_text(yaml.safe_dump(cfg))
    p = subprocess.run([sys.executable, "-m", "snakemake", "-n", "stability", "--configfile", "bad_stab.yaml",
                        "--replace-workflow-config"], cwd=repo_copy, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0 and "no_such_case" in p.stdout + p.stderr and "Job stats" not in p.stdout


@unit
def test_long_cases_run_quick_in_the_suite():
    from granular.stability import runner
    cases = ["tall_flight_static", "strong_shaking_G1600"]
    assert runner.case_levels(cases, "full", ["strong_shaking_G1600"]) == {
        "tall_flight_static": "full", "strong_shaking_G1600": "quick"}
    assert runner.case_levels(cases, "full") == {c: "full" for c in cases}
    with pytest.raises(ValueError, match="no_such_case"):
        runner.case_levels(cases, "full", ["no_such_case"])
    with pytest.raises(ValueError, match="level"):
        runner.case_levels(cases, "fast")


@slow
def test_workflow_plans_long_cases_only_in_stability_long(repo_copy):
    """`all` runs a long case at level quick (its usual file); `stability_long` runs only the long
    cases, at the full level, into their own files and STABILITY_LONG.md."""
    import re
    import subprocess
    import sys
    import yaml
    cfg = yaml.safe_load((ROOT / "tests" / "config_test.yaml").read_text())
    cfg["stability"] = {"level": "full", "cases": ["tall_flight_static", "single_static_elastic"],
                        "long": ["single_static_elastic"]}
    (repo_copy / "long_stab.yaml").write_text(yaml.safe_dump(cfg))

    def dry(target):
        p = subprocess.run([sys.executable, "-m", "snakemake", "-n", target, "--configfile", "long_stab.yaml",
                            "--replace-workflow-config"], cwd=repo_copy, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stdout + p.stderr
        return p.stdout
    out = dry("stability")
    assert re.search(r"^stability_case\s+2$", out, re.M) and "stability_long_case" not in out
    assert re.search(r"runtime=%d\b" % (int(runner_wall("single_static_elastic", "quick") // 60) + 5), out)
    figures = repo_copy / cfg["paths"]["figures"]          # a fresh clone holds the committed report
    figures.mkdir(parents=True, exist_ok=True)
    (figures / "STABILITY_LONG.md").write_text("# committed\n")
    out = dry("stability_long")
    assert re.search(r"^stability_long_case\s+1$", out, re.M) and not re.search(r"^stability_case\s", out, re.M)
    assert "stability/long/single_static_elastic.nc" in out and "STABILITY_LONG.md" in out
    assert re.search(r"runtime=%d\b" % (int(runner_wall("single_static_elastic", "full") // 60) + 5), out)


def runner_wall(case, level):
    from granular.stability import runner
    return runner.CASES[case]["wall"][level]


# ============================================================================= the machinery
@slow
def test_wall_clock_guard_reports_a_hang(monkeypatch):
    def hang(level):
        """never returns"""
        while True:
            time.sleep(0.05)
    monkeypatch.setitem(runner.CASES, "hang_forever", {"fn": hang, "args": (), "group": "engine",
                                                  "wall": {"quick": 1.0, "full": 1.0}})
    t0 = time.time()
    r = runner.run_case("hang_forever", "quick")
    assert time.time() - t0 < 8 and not r.passed and r.outcome.startswith("HANG")


@unit
def test_errors_become_failed_rows(monkeypatch):
    def boom(level):
        raise RuntimeError("kaputt")
    monkeypatch.setitem(runner.CASES, "boom", {"fn": boom, "args": (), "group": "engine",
                                          "wall": {"quick": 30.0, "full": 30.0}})
    r = runner.run_case("boom", "quick")
    assert not r.passed and "kaputt" in r.outcome


@unit
def test_names_parameter_is_not_a_substring_match():
    assert input_cases.names_parameter("invalid parameter 'a': amplitude must be >= 0", "a")
    assert input_cases.names_parameter("argument --a: expected one argument", "a")
    assert not input_cases.names_parameter("argument --drive: invalid choice", "a")
    assert input_cases.names_parameter("argument --e-w: bad", "e_w") and not input_cases.names_parameter("argument --e-wx", "e_w")


@unit
def test_nan_cannot_look_like_agreement():
    assert common.nan_max(0.0, float("nan")) == math.inf and common.rel_err(float("nan"), 1.0) == math.inf
    w = probes.Worst()
    w.add({"min_pair": float("nan"), "min_wall": 1.0, "min_plate": 1.0, "finite": True})
    assert not w.ok()


@slow
def test_summary_and_markdown_are_generated_from_results(tmp_path):
    import xarray as xr
    recs = [runner.run_case("tall_flight_static", "quick"), runner.run_case("cli_restitution", "quick")]
    bad = record.Record(case="made_up", group="engine", expected="x", outcome="went wrong | badly", passed=False,
                   wall_s=1.5, cpu_s=0.5)
    files = []
    for r in recs + [bad]:
        files.append(tmp_path / f"{r.case}.nc")
        runner.write_case(r, files[-1])
    runner.combine(files, tmp_path / "summary.nc")
    with xr.open_dataset(tmp_path / "summary.nc") as ds:
        assert list(ds["case"].values) == ["tall_flight_static", "cli_restitution", "made_up"]
        back = record.dataset_to_records(ds.load())[0]
        assert [checks.status(c) for c in back.checks] == [checks.status(c) for c in recs[0].checks] and back.checks
        assert ds["passed"].values.tolist() == [int(recs[0].passed), int(recs[1].passed), 0]
        assert ds["wall_s"].attrs["units"] == "s" and ds.attrs["n_cases"] == 3
    md = tmp_path / "STABILITY.md"
    import render_stability                    # the rule script, called as Snakemake would
    from types import SimpleNamespace
    render_stability.main(SimpleNamespace(input=[str(tmp_path / "summary.nc")], output=[str(md)]), print)
    text = md.read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| `")]
    assert len(rows) == 3
    assert recs[0].outcome.split(";")[0].replace("|", "\\|") in text     # the case's own numbers
    made_up = next(ln for ln in rows if ln.startswith("| `made_up`"))
    assert "went wrong \\| badly" in made_up and "**FAIL**" in made_up
    assert f"{2 if all(r.passed for r in recs) else 1} of 3 cases" in text
    assert f"Generated from `{tmp_path / 'summary.nc'}`" in text       # its own source (long/summary.nc too)
