"""Numerical-stability suite (issue 7): every case's expected behaviour, at the quick level.

The cases live in granular/stability.py (also run by the `stability` scene at the full level, which
writes results/stability/summary.nc and paper_figures/STABILITY.md). Known bugs of the engine, the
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

from granular import checks as CK
from granular import stability as S
from granular import theory as T


@pytest.fixture(scope="module", autouse=True)
def _jit():
    from granular.run import warm_jit
    warm_jit()


def run(name):
    rec = S.run_case_inline(name, "quick")
    print(f"\n{name}: {rec.outcome}\n  {rec.conservation}\n  {rec.overlap}\n  {rec.guards}")
    return rec


# ============================================================================= engine
@pytest.mark.parametrize("e_p", [0.3, 0.5])
def test_collapse_hcs(e_p):
    r = run(f"collapse_hcs_ep{e_p}")
    m = r.metrics
    assert abs(m["rate_ratio"] - 1) < 0.03                      # Enskog-CS collision rate
    assert abs(m["onset_ratio"] - 1) < 4 * m["onset_err"]       # (1 - e^2) T lost per collision
    assert m["book_rel"] < 1e-12 and m["momentum_rel"] < 1e-10     # every replica, guard off included
    assert m["min_pair_gap"] > -S.OVERLAP_TOL and m["state_finite"]
    assert abs(m["loss_change_sigma"]) < 4
    assert r.n_plate_fix == 0
    assert r.passed and "momentum" in r.expected and "TC guard actions" in r.expected


def test_judge_generates_the_text_and_flags_a_failed_check():
    rec = S.Record(case="x", outcome="ran")
    rec.judge([CK.check("a", 0.0, 1.0), CK.check("b", 5.0, 1.0, op="<="), CK.check("c", 9.0, 0, op="info")], "intro")
    assert rec.expected == "intro: a |x| <= 1; b <= 1; c (reported)"
    assert not rec.passed and rec.outcome == "ran; FAIL: b = 5"
    rec.judge([CK.check("a", 0.0, 1.0), CK.check("c", 9.0, 0, op="info")])
    assert rec.passed
    rec.judge([CK.check("c", 9.0, 0, op="info")])               # nothing judged: not a pass
    assert not rec.passed


@pytest.mark.parametrize("e_p", [0.3, 0.5])
def test_collapse_bed_theta_vs_guard_threshold(e_p):
    r = run(f"collapse_bed_ep{e_p}")
    m = r.metrics
    assert m["sigma_max"] >= 0.15                               # a dense bed
    assert abs(m["theta_change_sigma"]) < 4                      # t_c -> t_c/10 does not move theta
    assert m["budget_residual_rel"] < 1e-10
    assert r.n_plate_fix == 0 and r.passed


def test_no_dissipation_is_diagnosed():
    r = run("no_dissipation")
    assert r.passed and "no_steady_state" in r.outcome


@pytest.fixture(scope="module")
def weak():
    return run("weak_shaking")


def test_weak_shaking_guards_act_no_overlap_no_nan(weak):
    m = weak.metrics
    assert m["stop_reason"] == "max_cpu_s"
    assert m["n_guard"] > 0 and m["guards_direct"] > 0          # the guards act and are counted
    assert m["outputs_finite"] and m["state_finite"]
    assert m["min_pair_gap"] > -S.OVERLAP_TOL and m["min_plate_gap"] > -S.PLATE_TOL
    assert weak.n_plate_fix == 0 and m["plate_fix_direct"] == 0
    assert m["events_per_sim_s"] > 1e7                          # the event rate diverges


def test_weak_shaking_is_stopped_by_its_cpu_budget(weak):
    """The budget stops the run long before t_sample (Gamma = 0.4 bed at ~7e7 events per simulated
    s); no CPU-time threshold is asserted (machine-dependent), the CPU used is reported."""
    m = weak.metrics
    assert m["stop_reason"] == "max_cpu_s" and m["sim_time_s"] < 20.0
    assert "sampling CPU / max_cpu_s (reported)" in weak.expected


def test_weak_shaking_warmup_within_cpu_budget():
    """The warm-up counts against max_cpu_s (it once spent ~20 CPU s for a 0.5 s budget)."""
    r = S.run_case("weak_shaking_warmup_budget", "quick")
    print(r.outcome)
    assert r.passed


def test_strong_shaking():
    r = run("strong_shaking_G161")
    m = r.metrics
    assert m["Gamma"] > 100 and r.n_plate_fix == 0
    assert abs(m["gain_dev_sigma"]) < 4 and m["plate_iter_per_hit"] < 30
    assert r.passed and "searches at their iteration cap" in r.expected


def test_strong_shaking_gain_check_catches_a_5_percent_error():
    """At the full level's 1 % standard error, a plate input 5 % off fails; so does a run too short
    to resolve it (the quick runs' ~20 % error is reported only)."""
    assert all(CK.status(c) == "pass" for c in S.gain_checks(1.0, S.GAIN_REL_ERR))
    assert CK.status(S.gain_checks(1.05, S.GAIN_REL_ERR)[0]) == "FAIL"
    assert CK.status(S.gain_checks(0.95, S.GAIN_REL_ERR)[0]) == "FAIL"
    assert CK.status(S.gain_checks(1.0, 0.02)[1]) == "FAIL"
    assert CK.status(S.gain_checks(1.0, 0.2, full=False)[1]) == "info"


def _snap_and_cap(rec):
    cap = next(c for c in rec.checks if "iteration cap" in c["name"])
    snap = next(c for c in rec.checks if "snap" in c["name"])
    return cap, snap


def _bad_plate_values_are_flagged(rec):
    cap, snap = _snap_and_cap(rec)
    assert CK.status(cap) == "pass" and CK.status(snap) == "pass", (cap, snap)
    # the same checks with one capped search, or a snap of 100 x the bound (either sign)
    scale = (snap["tolerance"] - S.engine_contact_floor()) / (CK.SNAP_ULPS * CK.EPS)
    assert CK.status(S.plate_contact_checks("p", 0.0, 1, scale)[0]) == "FAIL"
    for bad in (100 * snap["tolerance"], -100 * snap["tolerance"]):
        assert CK.status(S.plate_contact_checks("p", bad, 0, scale)[1]) == "FAIL"


def test_grazing_contacts_at_high_frequency():
    r = run("grazing_hf")
    m = r.metrics
    assert m["min_plate_gap"] > -S.PLATE_TOL and m["min_pair_gap"] > -S.OVERLAP_TOL
    assert r.n_plate_fix == 0 and m["plate_iter_per_hit"] < 100 and r.passed
    _bad_plate_values_are_flagged(r)


def test_single_particle_static_elastic():
    r = run("single_static_elastic")
    m = r.metrics
    assert m["energy_dev"] < 1e-12
    assert abs(m["n_plate"] - m["n_plate_analytic"]) <= 1 and abs(m["n_wall"] - m["n_wall_analytic"]) <= 1
    assert r.passed and "wall hits - analytic |x| <= 1" in r.expected


def test_single_particle_sine_energy_input():
    r = run("single_sine_qin")
    assert abs(r.metrics["dev_sigma"]) < 4 and r.metrics["gain_ratio_err"] < 0.03 and r.passed


def test_near_1d_column():
    r = run("column_1d")
    assert r.metrics["kxy_dev"] < 1e-12 and r.metrics["min_pair_gap"] > -S.OVERLAP_TOL
    assert r.n_guard_tc > 0                 # 1D inelastic collapse: the guard has to act
    assert r.passed


def test_walls_ew0():
    """The horizontal balance is an identity (bookkeeping); the physics against the model is reported."""
    r = run("walls_ew0")
    assert abs(r.metrics["xy_balance_sigma"]) < 4 and r.passed
    kinds = {c["name"]: c["kind"] for c in r.checks}
    assert kinds["horizontal balance (Q_z - Q_pp - Q_w)/sigma"] == "bookkeeping"
    assert kinds["theta / dilute model"] == "info" and kinds["Q_w / eq. (12) at the measured T_xy"] == "info"


@pytest.mark.parametrize("drive", ["static", "sine"])
def test_tall_flight(drive):
    r = run(f"tall_flight_{drive}")
    m = r.metrics
    assert m["apex_rel_err"] < 1e-12 and m["land_rel_err"] < 1e-12 and r.passed
    _bad_plate_values_are_flagged(r)


def test_tall_flight_without_walls_control():
    assert S.tall_flight_walls_run(0.0)["n_plate_fix"] == 0


def test_tall_flight_with_many_wall_hits_keeps_particle_on_plate():
    """~3e5 wall hits in one flight (150 m/s up, 100 m/s sideways): a wall hit must not touch the
    vertical parabola, or the cached plate time drifts from it (it did: 3 of 3 contacts below the
    plate by up to 2e-9 m, before walls re-anchored the normal coordinate instead of advancing)."""
    cnt = S.tall_flight_walls_run(100.0)
    assert cnt["n_plate_fix"] == 0


def test_long_elastic_short_version():
    r = run("long_elastic")
    m = r.metrics
    assert r.n_events >= 2e6
    assert m["energy_dev"] < m["energy_tol"] and m["min_pair_gap"] > -S.OVERLAP_TOL and r.passed


# ============================================================================= theory
def test_FG_limits_vs_mpmath():
    r = run("theory_FG_limits")
    for k in ("G", "F", "F1", "h", "K"):
        assert r.metrics[f"worst_{k}"] < 1e-13, k


def test_FG_finite_for_tiny_theta():
    """Below theta = 1.1e-16, 1 - theta rounds to 1; Lam must use ln(theta) (it gave NaN)."""
    for th in (5e-324, 1e-300, 1e-30, 1e-17):
        with np.errstate(all="ignore"):
            assert float(T.G(th)) == pytest.approx(1.0, rel=1e-15)
            assert float(T.F(th, 0.5)) == pytest.approx(1.0, rel=1e-15)


def test_solver_extreme_wall_dissipation_is_clear():
    with np.errstate(all="ignore"):
        try:
            r = T.solve(1, 1.18e-3, 4.8e-2, 0.9, 0.0, "triangle", 10.0, 1e5)
        except Exception as e:           # only a named model error is acceptable
            assert isinstance(e, T.TheoryError), repr(e)
            return
    assert r.converged and 0 < r.theta < 1e-10 and math.isfinite(r.T_z)


def test_psi_range():
    assert run("theory_psi_range").passed


def test_psi_against_independent_monte_carlo():
    r = run("theory_psi_mc")
    assert all(abs(v) < 4 for v in r.metrics.values()) and r.passed


def test_theta_of_e_p_vs_mpmath():
    r = run("theory_theta_ep")
    assert r.metrics["worst_theta_rel"] < 1e-14 and r.metrics["worst_delta_rel"] < 1e-10 and r.passed


def test_general_solver_range():
    r = run("theory_solver")
    assert r.metrics["worst_vs_mp"] < 1e-11 and r.metrics["worst_residual"] < 1e-12 and r.passed


# ============================================================================= bad input
@pytest.mark.parametrize("name,override,key", S.BAD_CLI, ids=[c[0] for c in S.BAD_CLI])
def test_cli_bad_input(tmp_path, name, override, key):
    out = tmp_path / "run.nc"
    code, err, exists = S.cli_bad_input(override, out)
    assert code == 2, err
    assert S.names_parameter(err.strip().splitlines()[-1], key), err
    assert not exists and not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def repo_copy(tmp_path_factory):
    return S.minimal_repo(tmp_path_factory.mktemp("stab") / "repo")


@pytest.mark.parametrize("which", S.BAD_CONFIG_NAMES)
def test_workflow_bad_config(repo_copy, which):
    key = next(k for n, _, k in S._bad_configs() if n == which)
    code, msg, written, jobs = S.workflow_bad_config(which, repo=repo_copy)
    assert code != 0
    assert f"['{key}']" in msg or f"'{key}'" in msg, msg[-2000:]
    assert not jobs and not written, written


def test_workflow_unknown_stability_case(repo_copy):
    import subprocess
    import sys
    import yaml
    cfg = yaml.safe_load((S.REPO / "tests" / "config_test.yaml").read_text())
    cfg["stability"] = {"level": "quick", "cases": ["tall_flight_static", "no_such_case"]}
    (repo_copy / "bad_stab.yaml").write_text(yaml.safe_dump(cfg))
    p = subprocess.run([sys.executable, "-m", "snakemake", "-n", "stability", "--configfile", "bad_stab.yaml",
                        "--replace-workflow-config"], cwd=repo_copy, capture_output=True, text=True, timeout=300)
    assert p.returncode != 0 and "no_such_case" in p.stdout + p.stderr and "Job stats" not in p.stdout


# ============================================================================= the machinery
def test_wall_clock_guard_reports_a_hang(monkeypatch):
    def hang(level):
        """never returns"""
        while True:
            time.sleep(0.05)
    monkeypatch.setitem(S.CASES, "hang_forever", {"fn": hang, "args": (), "group": "engine",
                                                  "wall": {"quick": 1.0, "full": 1.0}})
    t0 = time.time()
    r = S.run_case("hang_forever", "quick")
    assert time.time() - t0 < 8 and not r.passed and r.outcome.startswith("HANG")


def test_errors_become_failed_rows(monkeypatch):
    def boom(level):
        raise RuntimeError("kaputt")
    monkeypatch.setitem(S.CASES, "boom", {"fn": boom, "args": (), "group": "engine",
                                          "wall": {"quick": 30.0, "full": 30.0}})
    r = S.run_case("boom", "quick")
    assert not r.passed and "kaputt" in r.outcome


def test_names_parameter_is_not_a_substring_match():
    assert S.names_parameter("invalid parameter 'a': amplitude must be >= 0", "a")
    assert S.names_parameter("argument --a: expected one argument", "a")
    assert not S.names_parameter("argument --drive: invalid choice", "a")
    assert S.names_parameter("argument --e-w: bad", "e_w") and not S.names_parameter("argument --e-wx", "e_w")


def test_nan_cannot_look_like_agreement():
    assert S._nmax(0.0, float("nan")) == math.inf and S._err(float("nan"), 1.0) == math.inf
    w = S.Worst()
    w.add({"min_pair": float("nan"), "min_wall": 1.0, "min_plate": 1.0, "finite": True})
    assert not w.ok()


def test_summary_and_markdown_are_generated_from_results(tmp_path):
    import subprocess
    import sys
    import xarray as xr
    recs = [S.run_case("tall_flight_static", "quick"), S.run_case("cli_restitution", "quick")]
    bad = S.Record(case="made_up", group="engine", expected="x", outcome="went wrong | badly", passed=False,
                   wall_s=1.5, cpu_s=0.5)
    files = []
    for r in recs + [bad]:
        files.append(tmp_path / f"{r.case}.nc")
        S.write_case(r, files[-1])
    S.combine(files, tmp_path / "summary.nc")
    with xr.open_dataset(tmp_path / "summary.nc") as ds:
        assert list(ds["case"].values) == ["tall_flight_static", "cli_restitution", "made_up"]
        back = S.dataset_to_records(ds.load())[0]
        assert [CK.status(c) for c in back.checks] == [CK.status(c) for c in recs[0].checks] and back.checks
        assert ds["passed"].values.tolist() == [int(recs[0].passed), int(recs[1].passed), 0]
        assert ds["wall_s"].attrs["units"] == "s" and ds.attrs["n_cases"] == 3
    md = tmp_path / "STABILITY.md"
    p = subprocess.run([sys.executable, str(S.SCRIPTS / "render_stability.py"), str(tmp_path / "summary.nc"),
                        str(md)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    text = md.read_text()
    rows = [ln for ln in text.splitlines() if ln.startswith("| `")]
    assert len(rows) == 3
    assert recs[0].outcome.split(";")[0].replace("|", "\\|") in text     # the case's own numbers
    made_up = next(ln for ln in rows if ln.startswith("| `made_up`"))
    assert "went wrong \\| badly" in made_up and "**FAIL**" in made_up
    assert f"{2 if all(r.passed for r in recs) else 1} of 3 cases" in text
