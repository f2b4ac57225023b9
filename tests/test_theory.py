"""Tests of granular.theory: the paper's model, eqs. (3)-(13), footnote [f3]."""
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from granular import theory

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
THETAS_EXT = [1e-6, 1e-4, 1e-2, 0.3, 0.7, 0.95, 0.999, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 1.001, 1.2, 1.5]


# ----------------------------------------------------------------------------- F and G
@pytest.mark.slow
@pytest.mark.parametrize("e_p", [0.0, 0.9])
def test_closed_forms_vs_adaptive_double_integral(e_p):
    """Closed forms against scipy nested adaptive quadrature of the paper's double integrals."""
    warnings.simplefilter("ignore")
    for th in THETAS_EXT:
        fq, gq = theory.FG_adaptive_2d(th, e_p)
        assert abs(float(theory.G(th)) / gq - 1) < 1e-12, th
        assert abs(float(theory.F(th, e_p)) / fq - 1) < 1e-12, th


@pytest.mark.unit
def test_closed_forms_vs_mpmath():
    ths = np.concatenate([np.geomspace(1e-6, 1.5, 41), 1 + np.array([-0.25, -1e-3, -1e-7, 1e-7, 1e-3, 0.25]),
                          np.nextafter(0.75, [0, 1]), np.nextafter(1.25, [0, 2])])
    for e_p in (0.0, 0.37, 1.0):
        for th in ths:
            fm, gm = theory.FG_mp(th, e_p)
            assert abs(float(theory.G(th) / gm) - 1) < 2e-15, th
            if e_p < 1 or th != 1:
                assert abs(float(theory.F(th, e_p) / fm) - 1) < 5e-15, (th, e_p)
    # the mpmath closed form against mpmath quadrature of the reduced integrals (independent)
    for th in (1e-6, 0.2, 0.9, 1.4):
        a, b = theory.FG_mp(th, 0.6), theory.FG_mp_quad(th, 0.6)
        assert abs(a[0] / b[0] - 1) < 1e-25 and abs(a[1] / b[1] - 1) < 1e-25


@pytest.mark.unit
def test_vectorised():
    """Arrays give what scalars give. (F and G against their defining double integrals:
    test_closed_forms_vs_adaptive_double_integral and test_closed_forms_vs_mpmath; comparing F
    with F_closed_explicit, a copy of its own formula, tested nothing more.)"""
    th = np.linspace(0.01, 0.7, 50)
    assert theory.F(th, 0.5).shape == th.shape and theory.G(th).shape == th.shape
    assert theory.F(th, 0.5).tolist() == [float(theory.F(float(x), 0.5)) for x in th]
    assert theory.G(th).tolist() == [float(theory.G(float(x))) for x in th]


@pytest.mark.unit
def test_exact_anchors():
    assert theory.G(1.0) == pytest.approx(4.0, rel=1e-15, abs=0)
    for e in (0.0, 0.3, 0.9, 1.0):
        assert float(theory.F(1.0, e)) == pytest.approx(4 / 3 * (1 - e), rel=1e-15, abs=1e-300)
        assert float(theory.F(0.0, e)) == pytest.approx((4 - 2 * e) / 3, rel=1e-15)
    assert float(theory.G(0.0)) == pytest.approx(1.0, rel=1e-15)


@pytest.mark.unit
def test_series_closed_switch_continuity():
    for a0 in (0.25, -0.25):
        th = 1 - a0
        lo, hi = np.nextafter(th, 0), np.nextafter(th, 2)
        for f in (lambda t: theory.G(t), lambda t: theory.F(t, 0.2), lambda t: theory.eq11_parts(t)[0]):
            assert abs(float(f(lo)) / float(f(hi)) - 1) < 1e-14


@pytest.mark.unit
def test_quadrature_variants_converge():
    th, e = 0.3, 0.9
    ref = theory.FG_mp(th, e)
    errs = [abs(theory.FG_gauss_legendre(th, e, n)[1] / float(ref[1]) - 1) for n in (4, 8, 16, 32)]
    assert errs[-1] < 1e-11 and all(b < a for a, b in zip(errs, errs[1:]))
    errs = [abs(theory.FG_gauss_laguerre(th, e, n)[1] / float(ref[1]) - 1) for n in (8, 16, 32, 64)]
    assert errs[-1] < 1e-4 and all(b < a for a, b in zip(errs, errs[1:]))
    assert abs(theory.FG_adaptive_1d(th, e)[0] / float(ref[0]) - 1) < 1e-12


# ----------------------------------------------------------------------------- eq. (11)
@pytest.mark.unit
def test_eq11_slope_five_halves():
    slopes = []
    for eps0 in (1e-3, 1e-5, 1e-7, 1e-9, 1e-11, 1e-13):
        e_p = 1 - eps0
        eps = 1 - e_p                      # the 1 - e_p actually represented
        slopes.append(theory.delta_elastic(e_p) / eps)
        assert abs(slopes[-1] - 2.5) < 10 * eps + 1e-14
    # next order: (slope - 5/2)/eps tends to a constant (smooth expansion)
    c1 = [(s - 2.5) / e for s, e in zip(slopes[:3], (1e-3, 1e-5, 1e-7))]
    assert abs(c1[2] / c1[1] - 1) < 1e-3
    assert theory.theta_elastic(1.0)[0] == 1.0


@pytest.mark.unit
def test_eq11_unique_root_sign_changes():
    ths = np.linspace(0.0, 1.0, 4001)[:-1]
    eps_grid = np.linspace(0.0, 1.0, 201)[:-1]
    roots, _ = theory.theta_elastic(eps_grid)
    for e, r in zip(eps_grid, roots):
        v = theory.F(ths, e) - (1 - e) * theory.G(ths)
        n_changes = np.count_nonzero(np.sign(v[1:]) != np.sign(v[:-1]))
        assert n_changes == 1, e
        k = np.nonzero(np.sign(v[1:]) != np.sign(v[:-1]))[0][0]
        assert ths[k] <= r <= ths[k + 1]


@pytest.mark.unit
@pytest.mark.parametrize("e_p", [0.0, 1e-12, 0.5, 0.9, 1 - 1e-12, 1.0])
def test_eq11_extremes(e_p):
    th, res = theory.theta_elastic(e_p)
    assert 0 <= th <= 1 and res < 1e-13
    if e_p < 1:
        assert th < 1
        Fv, Gv = float(theory.F(th, e_p)), float(theory.G(th))
        assert abs(Fv - (1 - e_p) * Gv) <= 1e-12 * (1 - e_p) * Gv + 4e-16
    assert abs(theory.theta_elastic(1e-12)[0] - theory.theta_elastic(0.0)[0]) < 1e-11
    assert theory.theta_asymptote(0.9) == pytest.approx(0.75)


# ----------------------------------------------------------------------------- Monte Carlo
@pytest.mark.unit
@pytest.mark.parametrize("theta,e_p", [(0.2, 0.3), (0.6, 0.9)])
def test_mc_prefactors_small(theta, e_p):
    r = theory.mc_collision_fluxes(theta, e_p, 1_500_000, seed=7, chunk=150_000)
    for k in ("Qz", "Qpp", "Qz_over_Qpp"):
        x, s = r[f"ratio_{k}"], r[f"ratio_{k}_err"]
        assert s < 0.01, (k, s)          # resolves a factor 2 (or sqrt 2) by far
        assert abs(x - 1) < 4 * s, (k, x, s)


# ----------------------------------------------------------------------------- psi
@pytest.mark.unit
def test_psi_triangle_vs_mpmath_and_limits():
    g = np.geomspace(1e-3, 1e8, 60)
    ref = np.array([float(theory.psi_triangle_mp(x)) for x in g])
    assert np.max(np.abs(theory.psi_triangle(g) / ref - 1)) < 5e-15
    assert theory.psi_triangle(1e8) == pytest.approx(1.0, abs=1e-15)
    assert theory.psi_triangle(1e-3) == pytest.approx(0.5 + math.sqrt(math.pi) * 1e-3 / 4, rel=1e-14)
    assert (theory.psi_triangle(1e4) - 1) * 1e8 == pytest.approx(1 / 3, rel=1e-6)


@pytest.mark.unit
def test_psi_triangle_series_switch_and_vs_mpmath():
    gs = theory.GAMMA_SERIES_TRI
    assert abs(theory._psi_tri_closed(gs) - theory._psi_tri_series(gs)) < 1e-14
    lo, hi = np.nextafter(gs, 0), np.nextafter(gs, 10)
    assert abs(theory.psi_triangle(lo) - theory.psi_triangle(hi)) < 1e-14
    for g in (4.0, 7.0, 30.0, 1e3, 1e6):   # series vs [f3] at 60 digits, including psi - 1
        ref = theory.psi_triangle_mp(g, dps=60)
        assert abs(theory._psi_tri_series(g) - float(ref)) < 2e-16
        assert abs(theory.psi_triangle_minus_one(g) / float(ref - 1) - 1) < 1e-13


@pytest.mark.unit
def test_psi_model_reproduces_f3_triangle():
    """The ballistic plate model (generic code) gives [f3]: eta pointwise, then psi."""
    ys = np.array([1e-3, 0.3, 0.999, 1.001, 1.5, 1.999, 2.0, 2.01, 2.5, 2.9995, 3.0, 3.5])
    I, J = theory.plate_flux_integrals(ys * 4.0, "triangle")
    exact = []
    for y in ys:
        p, q, r = next(v for hi, v in theory._ETA_TRI.items() if y <= hi) if y <= 3 else (0, 4, 0)
        exact.append(p + q * y + r * y * y)
    assert np.max(np.abs(I / 64.0 / np.array(exact) - 1)) < 1e-13
    assert np.max(np.abs(J / (4.0 * ys) - 1)) < 1e-13       # every arriving particle hits once first
    g = np.geomspace(1e-3, 1e6, 40)
    ref = np.array([float(theory.psi_triangle_mp(x)) for x in g])
    assert np.max(np.abs(theory.psi_from_eta_tri_exact(g) / ref - 1)) < 1e-14
    assert np.max(np.abs(theory.psi_ballistic(g, "triangle") / ref - 1)) < 1e-12


@pytest.mark.unit
def test_psi_sine_same_model():
    g = np.geomspace(1e-3, 1e8, 200)
    ps, pt = theory.psi_sine(g), theory.psi_triangle(g)
    assert abs(theory.psi_sine(1e8) - 1) < 1e-14 and abs(theory.psi_sine(1e4) - 1) < 1e-7
    # flux conservation of the model for the sine
    wf = theory.WAVEFORMS["sine"]
    c = np.array([1e-3, 0.5, 1.3, 1.45, 2.5, 4.0]) * wf.u
    assert np.max(np.abs(theory.plate_flux_integrals(c, wf)[1] / c - 1)) < 1e-12
    # slow particles meet the sine plate near its top: psi ~ gamma as gamma -> 0 (triangle: 1/2)
    assert 0 < ps[0] < 0.01 and abs(theory.psi_sine(2e-4) / theory.psi_sine(1e-4) - 2) < 5e-3
    for p in (ps, pt):   # bounds the solver relies on
        assert np.all(p > 0) and np.all(p <= theory.PSI_MAX)
        assert np.max(np.diff(np.log(p)) / np.diff(np.log(g))) < 2
    assert theory.psi(g[:3], "sine", "unity").tolist() == [1.0, 1.0, 1.0]


# ----------------------------------------------------------------------------- solvers
CASES = [
    dict(N=50, r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, drive="triangle", a=1e-3, f=30),
    dict(N=50, r_p=1.18e-3, L=2.265e-2, e_p=0.9, e_w=1.0, drive="sine", a=1e-3, f=72.648),
    dict(N=1, r_p=1.18e-3, L=4.8e-2, e_p=0.5, e_w=0.0, drive="triangle", a=1e-3, f=30),
    dict(N=1e6, r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, drive="sine", a=1e-3, f=30),
    dict(N=1e6, r_p=1e-4, L=1.0, e_p=0.0, e_w=0.5, drive="triangle", a=1e-6, f=1.0),    # very weak
    dict(N=10, r_p=1e-3, L=2e-2, e_p=1 - 1e-12, e_w=0.99, drive="sine", a=1e-1, f=1e3),  # very strong
    dict(N=20, r_p=1e-3, L=2e-2, e_p=1.0, e_w=0.9, drive="triangle", a=1e-3, f=50),
    dict(N=20, r_p=1e-3, L=2e-2, e_p=1e-12, e_w=1.0, drive="triangle", a=1e-3, f=50),
]


@pytest.mark.unit
@pytest.mark.parametrize("case", CASES)
def test_solver_residuals(case):
    r = theory.solve(**case)
    assert r.converged and r.residual < 1e-12
    assert r.T_z > 0 and 0 < r.theta <= 1 and r.T_xy == pytest.approx(r.theta * r.T_z, rel=1e-15)
    q = theory.fluxes(r.T_xy, r.T_z, **case)
    assert abs(q["Q_in"] - q["Q_z"]) < 1e-12 * q["Q_in"]
    assert abs(q["Q_in"] - q["Q_pp"] - q["Q_w"]) < 1e-12 * q["Q_in"]
    assert r.gamma == pytest.approx(math.sqrt(2 * r.T_z) / theory.plate_speed(case["drive"], case["a"], case["f"]))
    if case["e_w"] == 1.0:
        assert r.theta == theory.theta_elastic(case["e_p"])[0]


@pytest.mark.unit
def test_solver_unity_psi_and_trends():
    base = dict(r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, drive="triangle", a=1e-3, f=30)
    r = theory.solve(N=50, **base, psi_model="unity")
    assert r.psi == 1.0 and r.residual < 1e-12
    th = [theory.solve(N=n, **base).theta for n in (5, 50, 500, 5000, 5e5)]
    assert th[-1] == pytest.approx(theory.theta_elastic(0.95)[0], rel=1e-3)   # dense: walls negligible
    assert all(b > a for a, b in zip(th, th[1:]))


@pytest.mark.unit
def test_solver_errors():
    with pytest.raises(theory.TheoryError):
        theory.solve(50, 1e-3, 2e-2, 1.0, 1.0, "sine", 1e-3, 50)      # no dissipation
    with pytest.raises(theory.TheoryError):
        theory.solve(50, 1e-3, 2e-2, 0.9, 1.0, "sine", 0.0, 50)       # no driving
    for kw, name in ((dict(e_p=1.2), "e_p"), (dict(N=0.5), "N"), (dict(a=-1.0), "a"),
                     (dict(drive="square"), "drive"), (dict(e_w="x"), "e_w")):
        args = dict(N=50, r_p=1e-3, L=2e-2, e_p=0.9, e_w=1.0, drive="sine", a=1e-3, f=50)
        args.update(kw)
        with pytest.raises(theory.ParameterError) as ex:
            theory.solve(**args)
        assert name in str(ex.value)


@pytest.mark.unit
def test_match_frequency():
    # (match_frequency(0.9) == 72.648 is its own reference point, not a test; the T_z equality is)
    f = theory.match_frequency(0.7)
    tz = theory.solve(50, 1.18e-3, 2.265e-2, 0.7, 1.0, "sine", 1e-3, f).T_z
    ref = theory.solve(50, 1.18e-3, 2.265e-2, 0.9, 1.0, "sine", 1e-3, 72.648).T_z
    assert tz == pytest.approx(ref, rel=1e-12) and f > 72.648
    f2 = theory.match_frequency(0.7, e_w=0.9, drive="triangle")
    assert theory.solve(50, 1.18e-3, 2.265e-2, 0.7, 0.9, "triangle", 1e-3, f2).T_z == pytest.approx(
        theory.solve(50, 1.18e-3, 2.265e-2, 0.9, 0.9, "triangle", 1e-3, 72.648).T_z, rel=1e-12)


def _plate_velocity(drive, a, f, n=200_000):
    """Plate velocity over one period, by differentiating the drive's position numerically
    (sine: a sin(2 pi f t); triangle: between -a and a at constant speed)."""
    ph = np.arange(n + 1) / n                     # the triangle's corners (0, 1/2) fall on nodes
    z = a * np.sin(2 * math.pi * ph) if drive == "sine" else a * (1 - 4 * np.abs(ph - 0.5))
    return np.diff(z) * n * f                     # at mid-intervals: exact for the triangle


@pytest.mark.unit
@pytest.mark.parametrize("drive", ["sine", "triangle"])
def test_plate_speed_is_the_rms_plate_velocity(drive):
    """u of eq. (13) against the mean square of the drive's velocity, <V_b^2> = u^2."""
    a, f = 1e-3, 30.0
    v = _plate_velocity(drive, a, f)
    assert theory.plate_speed(drive, a, f) == pytest.approx(math.sqrt(np.mean(v ** 2)), rel=1e-6)
    if drive == "sine":            # the peak speed a w, a plausible slip, is 41 % off
        assert 2 * math.pi * a * f != pytest.approx(math.sqrt(np.mean(v ** 2)), rel=0.1)


@pytest.mark.unit
def test_Q_w_is_the_wall_flux_of_a_maxwellian():
    """Eq. (12) against quadrature: 4 walls of width L see the column of N / L^2 per unit floor
    area; each hit at normal speed v loses (1 - e_w^2) v^2 / 2 at the rate v f(v), f = N(0, T_xy)."""
    from scipy import integrate
    T_xy, N, L, e_w = 2.0, 10, 0.1, 0.5
    f = lambda v: math.exp(-v * v / (2 * T_xy)) / math.sqrt(2 * math.pi * T_xy)  # noqa: E731
    per_area = integrate.quad(lambda v: v * f(v) * 0.5 * (1 - e_w ** 2) * v * v, 0, np.inf, epsrel=1e-13)[0]
    assert theory.Q_w(T_xy, N, L, e_w) == pytest.approx(4 * L * (N / L ** 2) * per_area, rel=1e-12)


@pytest.mark.unit
def test_Q_pp_isotropic_limit_is_the_dilute_cooling_rate():
    """theta = 1 (isotropic Maxwellian): eq. (10) must equal the dilute homogeneous loss rate,
    (n omega / 2)(1 - e_p^2) T per volume with omega = 4 n sigma^2 sqrt(pi T) and (1 - e_p^2) T
    lost per collision, integrated over the barometric column (quadrature; no F or G used)."""
    from scipy import integrate
    T_z, N, r_p, L, e_p, g = 0.5, 10, 1e-3, 0.1, 0.8, 9.81
    sig = 2 * r_p
    col = integrate.quad(lambda z: math.exp(-g * z / T_z), 0, np.inf, epsrel=1e-13)[0]
    n = lambda z: N / (L ** 2 * col) * math.exp(-g * z / T_z)  # noqa: E731
    rate = lambda z: 0.5 * n(z) * 4 * n(z) * sig ** 2 * math.sqrt(math.pi * T_z) * (1 - e_p ** 2) * T_z  # noqa: E731
    ref = L ** 2 * integrate.quad(rate, 0, np.inf, epsrel=1e-13)[0]
    assert float(theory.Q_pp(T_z, T_z, N, r_p, L, e_p, g)) == pytest.approx(ref, rel=1e-12)


@pytest.mark.unit
@pytest.mark.parametrize("drive", ["sine", "triangle"])
def test_Q_in_small_amplitude_limit(drive):
    """psi = 1 (a -> 0): the plate's input is the rate of plate hits of the barometric gas,
    L^2 n(0) int c f(c) dc, times the mean gain per hit, averaged over the plate phase with the
    weight of the approach speed c + V_b (quadrature over the drive's numerical velocity). That
    is qin_model='kinetic'; the printed eq. (13) is 1/sqrt(2) of it (test_qin_kinetic_variant)."""
    from scipy import integrate
    T_z, N, a, f, g = 0.3, 10, 1e-3, 30.0, 9.81
    v = _plate_velocity(drive, a, f)
    fc = lambda c: math.exp(-c * c / (2 * T_z)) / math.sqrt(2 * math.pi * T_z)  # noqa: E731
    col = integrate.quad(lambda z: math.exp(-g * z / T_z), 0, np.inf, epsrel=1e-13)[0]
    hits = N / col * integrate.quad(lambda c: c * fc(c), 0, np.inf, epsrel=1e-13)[0]
    c = 10.0 * np.abs(v).max()                     # any arrival faster than the plate gives the same gain
    gain = np.mean((c + v) * (2 * v ** 2 + 2 * v * c)) / np.mean(c + v)
    q = float(theory.Q_in(T_z, N, drive, a, f, g, psi_model="unity", qin_model="kinetic"))
    assert q == pytest.approx(hits * gain, rel=1e-5)
    # the reference tells the printed prefactor from the kinetic one
    assert float(theory.Q_in(T_z, N, drive, a, f, g, psi_model="unity")) != pytest.approx(hits * gain, rel=0.1)


# ----------------------------------------------------------------------------- CLI and grid
def _cli(*args):
    return subprocess.run([sys.executable, str(SCRIPTS / "theory.py"), *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.slow
def test_cli_json_keys_and_errors():
    p = _cli("theta", "--e-p", "0.9", "--json")
    assert p.returncode == 0
    d = json.loads(p.stdout)
    assert set(d) == {"theta", "theta_asymptote", "residual"}
    assert d["theta"] == pytest.approx(theory.theta_elastic(0.9)[0], rel=1e-15)
    p = _cli("solve", "--N", "50", "--r-p", "1.18e-3", "--L", "4.8e-2", "--e-p", "0.95", "--e-w", "0.95",
             "--drive", "triangle", "--f", "30", "--a", "1e-3", "--json")
    assert p.returncode == 0
    d = json.loads(p.stdout)
    assert list(d) == ["T_xy", "T_z", "theta", "gamma", "psi", "Q_in", "Q_pp", "Q_w", "Q_z", "residual",
                       "converged"]
    assert d["converged"] is True and d["residual"] < 1e-12
    for bad, name in ((["--e-p", "1.5"], "e_p"), (["--N", "0"], "N"), (["--a", "-1"], "a"),
                      (["--drive", "square"], "drive"), (["--f", "abc"], "--f")):
        args = {"--N": "50", "--r-p": "1e-3", "--L": "2e-2", "--e-p": "0.9", "--e-w": "1", "--drive": "sine",
                "--f": "50", "--a": "1e-3"}
        args[bad[0]] = bad[1]
        code, err = _cli_inproc("solve", *[x for kv in args.items() for x in kv])
        assert code == 2 and name in err, (bad, err)
    p = _cli("theta", "--e-p", "-0.1")
    assert p.returncode == 2 and "e_p" in p.stderr


def _cli_inproc(*args):
    """Run scripts/theory.py's main() in this process: (exit code, stderr)."""
    import contextlib
    import importlib.util
    import io
    spec = importlib.util.spec_from_file_location("theory_cli", SCRIPTS / "theory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = mod.main(list(args))
        except SystemExit as e:   # argparse: non-numeric input
            code = e.code
    return code, err.getvalue()


@pytest.mark.slow
def test_grid_netcdf_units(tmp_path):
    import xarray as xr
    out = tmp_path / "g.nc"
    p = _cli("grid", "--N", "10", "50", "--r-p", "1.18e-3", "--L", "2.265e-2", "--e-p", "0.9", "0.95",
             "--e-w", "1", "0.95", "--drive", "triangle", "--f", "72.648", "--a", "1e-3", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert not list(tmp_path.glob("*.tmp"))
    ds = xr.open_dataset(out)
    assert set(ds.sizes) == set(theory.GRID_PARAMS) and ds.sizes["N"] == 2 and ds.sizes["e_p"] == 2
    for k in ds.variables:
        assert ds[k].attrs.get("units") and ds[k].attrs.get("long_name"), k
    assert ds["theta_eq11"].dims == ("e_p",)
    assert np.all(ds["converged"] == 1) and float(ds["residual"].max()) < 1e-12
    sel = ds.sel(e_w=1.0, e_p=0.9).squeeze()
    assert np.allclose(sel["theta"], ds["theta_eq11"].sel(e_p=0.9), rtol=1e-15)


@pytest.mark.unit
def test_qin_kinetic_variant_is_sqrt2_and_still_solves():
    """qin_model='kinetic' multiplies eq. (13) by sqrt(2) only, and the solver still balances."""
    kw = dict(N=50, r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, drive="triangle", a=1e-3, f=30.0)
    q_p = theory.Q_in(0.3, kw["N"], kw["drive"], kw["a"], kw["f"])
    q_k = theory.Q_in(0.3, kw["N"], kw["drive"], kw["a"], kw["f"], qin_model="kinetic")
    assert q_k / q_p == pytest.approx(math.sqrt(2), rel=1e-15)
    rp = theory.solve(**kw)
    rk = theory.solve(**kw, qin_model="kinetic")
    assert rk.converged and rk.residual < 1e-12
    assert rk.Q_in == pytest.approx(rk.Q_pp + rk.Q_w, rel=1e-12)
    assert rk.T_z > rp.T_z and rk.theta < rp.theta       # more input, more vertical heating
    # with reflecting walls theta is set by eq. (11) alone, whatever the input prefactor
    r1 = theory.solve(**dict(kw, e_w=1.0), qin_model="kinetic")
    assert r1.theta == pytest.approx(theory.solve(**dict(kw, e_w=1.0)).theta, rel=1e-12)
    with pytest.raises(theory.ParameterError):
        theory.solve(**kw, qin_model="other")
