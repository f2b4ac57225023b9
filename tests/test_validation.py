"""Engine validation (granular.validation): cheap versions of the exact hard-sphere checks.

Each engine check is paired with a deliberately wrong reference (chi = 1, a wrong e_p, a wrong T,
a perturbed plate) that the same check must reject, so none of them can pass vacuously.
The full-size runs are the workflow's `validation` target (results/validation, VALIDATION.md).
"""
import math

import numpy as np
import pytest

from granular import validation

pytestmark = pytest.mark.unit


def by_name(checks, part):
    found = [c for c in checks if part in c["name"]]
    assert len(found) == 1, (part, [c["name"] for c in checks])
    return found[0]


# ---------------------------------------------------------------- references
def test_cs_references_are_consistent():
    phi = np.linspace(0.01, 0.4, 40)
    assert np.allclose(validation.z_cs(phi), 1 + 4 * phi * validation.chi_cs(phi), rtol=1e-13)      # Z = 1 + 4 phi chi
    assert float(validation.z_cs(0.3)) == pytest.approx(3.97376, abs=1e-5)
    # beta mu_ex' = (d(phi Z)/dphi - 1)/phi  (Gibbs-Duhem)
    h = 1e-6
    dmu = (validation.mu_ex_cs(phi + h) - validation.mu_ex_cs(phi - h)) / (2 * h)
    dpz = ((phi + h) * validation.z_cs(phi + h) - (phi - h) * validation.z_cs(phi - h)) / (2 * h)
    assert np.allclose(dmu, (dpz - 1) / phi, rtol=1e-6)
    # Enskog rate: dilute limit 4 sqrt(pi) n sigma^2 sqrt(T)
    assert float(validation.enskog_rate(1e-9, T=4.0)) == pytest.approx(
        4 * math.sqrt(math.pi) * validation.number_density(1e-9) * 2, rel=1e-8)


def test_haff_forms_and_sonine():
    e, om = 0.9, 2.0
    t0 = 6 / ((1 - e * e) * om)
    assert float(validation.haff_T(t0, e, om)) == pytest.approx(0.25)
    # early times: both forms agree with tau = omega t
    assert float(validation.haff_T(1e-4, e, om)) == pytest.approx(float(validation.haff_T_per_collision(om * 1e-4, e)),
                                                                  rel=1e-8)
    assert validation.sonine_a2(1.0) == 0.0
    assert validation.sonine_a2(0.9) == pytest.approx(-0.01456, abs=1e-4)
    assert validation.sonine_a2(0.5) > 0          # sign change at e = 1/sqrt(2)


def test_period1_orbit_and_its_stability():
    a, t_star, v, trace = validation.plate_period1(10.0, 9.81, 0.5)
    assert a * (2 * math.pi * 10) ** 2 / 9.81 == pytest.approx(0.5)
    assert math.cos(2 * math.pi * 10 * t_star) == pytest.approx(0.0, abs=1e-12)    # V_plate = 0 at impact
    assert v * 2 / 9.81 == pytest.approx(0.1)                                     # flight time 1/f
    assert abs(trace) < 2                                                         # elliptic
    assert abs(validation.plate_period1(10.0, 9.81, 2.0)[3]) > 2                           # hyperbolic
    assert validation.hyperbolic_eigenvalue(2.0) == pytest.approx(3 + math.sqrt(8))


def test_check_ops_resolution_and_table():
    cs = [validation.check("a", 0.005, 0.01, err=0.001), validation.check("b", -0.02, 0.01, err=0.001),
          validation.check("c", 0.005, 0.01, err=0.02), validation.check("d", 0.5, 1e-3,
                                                                         op=">="), validation.check("e", 3, 0, op="<="),
          validation.check("f", 1e-9, 1e-3, op="info")]
    assert [validation.status(c) for c in cs] == ["pass", "FAIL", "inconclusive", "pass", "FAIL", "info"]
    ds = validation.checks_dataset(cs)
    back = validation.read_checks(ds)
    assert [validation.status(c) for c in back] == [validation.status(c) for c in cs]
    md = validation.validation_markdown({"x": ds})
    assert "**1 of" not in md and "2 of 5 checks pass, 2 fail, 1 inconclusive" in md
    assert md.count("**FAIL**") == 2 and md.count("| info |") == 1


def test_chi2_and_flow_diagnostics_detect_what_they_should():
    rng = np.random.default_rng(0)
    z = np.linspace(0, 1, 30)
    T = 1 + 0.01 * rng.normal(size=z.size)
    assert validation.isothermal_chi2(T, np.full(z.size, 0.01), 1.0)[2] > 1e-3
    assert validation.isothermal_chi2(T - 0.05 * z, np.full(z.size, 0.01), 1.0)[2] < 1e-6     # a gradient is seen
    pos = rng.uniform(0, 10, size=(4000, 3))
    vel = rng.normal(size=(4000, 3))
    assert 0.7 < validation.flow_energy_ratio(pos, vel, 10.0) < 1.3
    vel[:, 0] += 0.5 * np.sin(2 * math.pi * pos[:, 1] / 10)                            # a shear mode
    assert validation.flow_energy_ratio(pos, vel, 10.0) > 3


# ---------------------------------------------------------------- scene 1: elastic gas
@pytest.fixture(scope="module")
def gas():
    return validation.elastic_gas(0.2, N=1000, coll_per_particle=300, warmup_per_particle=20, n_snapshots=10, seed=3)


def test_elastic_gas_rate_pressure_maxwell(gas):
    assert gas["n_guard"] == 0 and gas["T"] == pytest.approx(1.0, abs=1e-9)
    assert gas["rate_rel_err"] < 0.004
    assert abs(gas["rate"] / gas["rate_ref"] - 1) < 0.01
    assert abs(gas["Z"] / gas["Z_ref"] - 1) < 0.01
    assert gas["ks_p"] > 1e-3


def test_elastic_gas_wrong_references_are_rejected(gas):
    chi1 = validation.enskog_rate(0.2, T=gas["T"], chi=1.0)                                 # Boltzmann, no chi
    assert abs(gas["rate"] / chi1 - 1) > 0.5
    assert abs(gas["Z"] / (1 + 4 * 0.2 * 1.0) - 1) > 0.2
    assert validation.ks_normal(gas["v_sample"], 1.2 * gas["T"])[1] < 1e-6                 # wrong width
    u = np.random.default_rng(1).uniform(-math.sqrt(3), math.sqrt(3), gas["v_sample"].size)
    assert validation.ks_normal(u,
                                1.0)[1] < 1e-6                                           # same variance, not Gaussian


# ---------------------------------------------------------------- scene 2: Haff
@pytest.fixture(scope="module")
def cooling():
    return [validation.haff_run(0.9, N=1000, phi=0.05, T_end=0.3, n_samples=60, warmup_per_particle=10, seed=s)
            for s in (1, 2, 3, 4)]


def test_haff_law(cooling):
    checks = validation.haff_checks(cooling, tol=0.02, flow_max=3.0)
    for part in ("over t of", "over tau of", "homogeneous"):
        assert validation.status(by_name(checks, part)) == "pass", by_name(checks, part)
    # t_c = 0 switches the guard off: its count is reported, not counted as a pass
    assert validation.status(by_name(checks, "TC guard")) == "info"
    assert cooling[0]["T"][-1] < 0.4


def test_haff_wrong_restitution_is_rejected(cooling):
    checks = validation.haff_checks(cooling, tol=0.02, flow_max=3.0, e_ref=0.85)
    assert validation.status(by_name(checks, "over t of")) == "FAIL"
    assert validation.status(by_name(checks, "over tau of")) == "FAIL"


# ---------------------------------------------------------------- scene 3: gravity
@pytest.fixture(scope="module")
def box():
    return validation.gravity_run(N=30, r_p=0.5e-3, L=3e-2, T0=0.3, anisotropy=2.0, t_warmup=10.0, n_coll=3e5,
                                  dt_sample=2e-3, dz=5e-3, z_max=0.2, n_batches=16, seed=5)


def test_gravity_box_equilibrium_and_energy(box):
    checks = validation.gravity_checks(box, tol_drift=1e-10, tol_slope=0.05, iso_p_min=1e-3, min_counts=500,
                                       z_fit_min=5e-3,
                                       n_coll_min=3e5)
    for part in ("isotropic", "exact finite-N", "bulk", "relative energy drift", "below the bottom", "barometric"):
        assert validation.status(by_name(checks, part)) == "pass", by_name(checks, part)
    # true by construction (the run stops at n_coll; guards off): reported only
    assert validation.status(by_name(checks, "collisions (energy")) == "info"
    assert validation.status(by_name(checks, "guard events")) == "info"
    assert box["n_coll"] >= 3e5 and box["n_pp"] > 1000


def test_gravity_wrong_temperature_is_rejected(box):
    Tm = float(np.mean([box["Tmean"][c][0] for c in "xyz"]))
    checks = validation.gravity_checks(box, 1e-10, 0.05, 1e-3, 500, 5e-3, n_coll_min=3e5, T_ref=1.2 * Tm)
    assert validation.status(by_name(checks, "barometric")) == "FAIL"


def test_microcanonical_profile():
    # mean over the barometric-like density of the exact T(z) equals E/(2.5 N) for large N
    T = validation.microcanonical_T(np.array([0.0, 1.0]), E_above=250.0, N=100, r_p=0.0, g=1.0)
    assert T[0] == pytest.approx(250.0 / 249.0)
    assert (T[0] - T[1]) / T[0] == pytest.approx(1 / 250.0)


# ---------------------------------------------------------------- scene 4: plate
def test_plate_elliptic_fixed_point_is_kept():
    r = validation.plate_fixed_point(f=10.0, g=9.81, Gamma=0.5, n_bounces=100)
    assert r["t"].size == 100 and r["missed"] == 0
    assert np.max(np.abs(r["dt"])) < 1e-9 and np.max(np.abs(r["dv"])) < 1e-9
    # the engine's snap distance and search-cap counter: round-off and zero (FAIL if not recorded)
    cs = validation.plate_contact_checks("fp", r["snap_max"], r["n_cap"], r["z_scale"])
    assert [validation.status(c) for c in cs] == ["pass", "pass"], cs
    # the same checks flag a snap of 1000 round-off bounds and one capped search
    snap = 1000 * validation.plate_contact_checks("x", 0, 0, r["z_scale"])[1]["tolerance"]
    bad = validation.plate_contact_checks("fp", snap, 1, r["z_scale"])
    assert [validation.status(c) for c in bad] == ["FAIL", "FAIL"]


def test_plate_exact_map_reproduces_the_fixed_point():
    a, t_star, v, _ = validation.plate_period1(10.0, 9.81, 0.5)
    s = 0.5 / 10.0 - t_star
    z0 = 1e-3 + a + v * v / (2 * 9.81) - 0.5 * 9.81 * s * s
    t, u, amb = validation.exact_impacts(z0, -9.81 * s, 1e-3, a, 10.0, 9.81, 5, dps=30)
    assert np.allclose(t, t_star + np.arange(5) / 10.0, atol=1e-13) and np.allclose(u, v, rtol=1e-12)
    assert not amb.any()


@pytest.fixture(scope="module")
def hyperbolic():
    G = 2.0
    a, t_star, v, _ = validation.plate_period1(10.0, 9.81, G)
    s = 0.5 / 10.0 - t_star
    z0 = 1e-3 + a + v * v / (2 * 9.81) - 0.5 * 9.81 * s * s
    return validation.plate_compare(z0, -9.81 * s, f=10.0, g=9.81, Gamma=G, n_bounces=20, dps=30)


def test_plate_engine_follows_the_exact_map(hyperbolic):
    checks = validation.plate_compare_checks(hyperbolic, "hyp", tol_t=1e-6, factor=100.0, floor_t=1e-12)
    assert all(validation.status(c) == "pass" for c in checks), checks
    lam = validation.growth_factor(hyperbolic["err_t"])
    assert lam / validation.hyperbolic_eigenvalue(2.0) - 1 == pytest.approx(0.0, abs=0.02)


def test_plate_wrong_amplitude_is_rejected(hyperbolic):
    # the exact map of a plate 1e-9 (relative) stronger is not what the engine computed
    r = dict(hyperbolic)
    G = 2.0 * (1 + 1e-9)
    a, t_star, v, _ = validation.plate_period1(10.0, 9.81, 2.0)
    s = 0.5 / 10.0 - t_star
    z0 = 1e-3 + a + v * v / (2 * 9.81) - 0.5 * 9.81 * s * s
    w = 2 * math.pi * 10.0
    t_x, v_x, amb = validation.exact_impacts(z0, -9.81 * s, 1e-3, G * 9.81 / w ** 2, 10.0, 9.81, 20, dps=30)
    n = min(t_x.size, r["t_engine"].size)
    r.update(t_exact=t_x[:n], err_t=np.abs(r["t_engine"][:n] - t_x[:n]), ambiguous=amb[:n],
             shadow_t=r["shadow_t"][:n])
    checks = validation.plate_compare_checks(r, "wrong", tol_t=1e-6, factor=100.0, floor_t=1e-12)
    assert validation.status(checks[0]) == "FAIL"
