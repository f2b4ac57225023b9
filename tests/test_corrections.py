"""Tests of granular.corrections: each derived correction against an independent calculation
(Monte Carlo, quadrature or a toy simulation written here), the paper model unchanged, the CLI."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granular import corrections
from granular import theory

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
FIG4 = dict(r_p=1.18e-3, L=4.8e-2, e_p=0.95, e_w=0.95, drive="triangle", a=1e-3, f=30.0)
# the paper model at the Fig. 4 points, computed with the unmodified code (commit 0970e61)
PAPER_FIG4 = {5: (0.09743866661789985, 2.2324913655192558), 20: (0.14623269727647814, 0.6083055214819375),
              50: (0.16513160034909918, 0.32112083628010213), 200: (0.12589878672246868, 0.1558570319541489)}
KINETIC_FIG4 = {5: (0.10950421364856243, 3.1520985008529543), 50: (0.19478842982882852, 0.4226680711382745),
                200: (0.16066874401266157, 0.20432523344088327)}


# ----------------------------------------------------------------------------- the paper model is unchanged
@pytest.mark.unit
@pytest.mark.parametrize("N", sorted(PAPER_FIG4))
def test_paper_model_bit_identical(N):
    r = theory.solve(N, **FIG4)
    assert (r.T_xy, r.T_z) == PAPER_FIG4[N]
    r2 = theory.solve(N, **FIG4, model="paper")
    assert (r2.T_xy, r2.T_z) == PAPER_FIG4[N]


@pytest.mark.unit
@pytest.mark.parametrize("N", sorted(KINETIC_FIG4))
def test_kinetic_model_is_qin_kinetic(N):
    for r in (theory.solve(N, **FIG4, model="kinetic"), theory.solve(N, **FIG4, qin_model="kinetic"),
              theory.solve(N, **FIG4, model="corrected", corrections=["kinetic_flux"])):
        assert (r.T_xy, r.T_z) == KINETIC_FIG4[N]


@pytest.mark.unit
def test_fig4_printed_values():
    r = theory.solve(50, **FIG4)
    assert round(r.T_xy, 5) == 0.16513 and round(r.T_z, 5) == 0.32112


@pytest.mark.unit
def test_fluxes_paper_default_unchanged():
    a = theory.fluxes(0.18, 0.42, 50, **FIG4)
    b = theory.fluxes(0.18, 0.42, 50, **FIG4, model="paper", corrections=None)
    assert a == b
    c = theory.fluxes(0.18, 0.42, 50, **FIG4, model="corrected", corrections=[])
    assert all(float(a[k]) == c[k] for k in a)


@pytest.mark.unit
def test_names_and_errors():
    assert list(theory.CORRECTIONS) == list(corrections.CORRECTIONS)
    assert all(isinstance(v, str) and v for v in theory.CORRECTIONS.values())
    v = corrections.variant_names()
    assert v[:3] == ["paper", "kinetic", "corrected"]
    assert v[-1] == "paper+" + "+".join(theory.CORRECTIONS)
    assert corrections.parse_variant(v[-1]) == ("corrected", tuple(theory.CORRECTIONS))
    with pytest.raises(theory.ParameterError):
        theory.solve(50, **FIG4, model="corrected", corrections=["no_such"])
    with pytest.raises(theory.ParameterError):
        theory.solve(50, **FIG4, model="bogus")
    with pytest.raises(theory.ParameterError):
        theory.solve(50, **FIG4, model="paper", corrections=["enskog"])
    # order of the given names does not matter: CORRECTIONS order is used
    assert corrections.check_corrections(["enskog", "kinetic_flux"]) == ("kinetic_flux", "enskog")


@pytest.mark.unit
@pytest.mark.parametrize("N", [20, 50, 200])
def test_corrected_solution_balances_corrected_fluxes(N):
    r = theory.solve(N, **FIG4, model="corrected")
    assert r.converged and r.residual < 1e-9
    q = theory.fluxes(r.T_xy, r.T_z, N, **FIG4, model="corrected")
    assert abs(q["Q_in"] - q["Q_pp"] - q["Q_w"]) / q["Q_in"] < 1e-9
    assert abs(q["Q_in"] - q["Q_z"]) / q["Q_in"] < 1e-9


# ----------------------------------------------------------------------------- CLI
def _cli(*args):
    return subprocess.run([sys.executable, str(SCRIPTS / "theory.py"), *args], capture_output=True, text=True)


SOLVE = ["solve", "--N", "50", "--r-p", "1.18e-3", "--L", "4.8e-2", "--e-p", "0.95", "--e-w", "0.95",
         "--drive", "triangle", "--f", "30", "--a", "1e-3", "--json"]


@pytest.mark.slow
def test_cli_models():
    out = json.loads(_cli(*SOLVE).stdout)
    assert (out["T_xy"], out["T_z"]) == PAPER_FIG4[50]
    assert set(out) >= {"T_xy", "T_z", "theta", "Q_in", "Q_pp", "Q_w", "Q_z", "residual", "converged"}
    k = json.loads(_cli(*SOLVE, "--model", "kinetic").stdout)
    assert (k["T_xy"], k["T_z"]) == KINETIC_FIG4[50]
    c = json.loads(_cli(*SOLVE, "--model", "corrected").stdout)
    r = theory.solve(50, **FIG4, model="corrected")
    assert (c["T_xy"], c["T_z"]) == (r.T_xy, r.T_z)
    s = json.loads(_cli(*SOLVE, "--model", "corrected", "--corrections", "kinetic_flux,plate_momentum").stdout)
    r = theory.solve(50, **FIG4, model="corrected", corrections=["kinetic_flux", "plate_momentum"])
    assert (s["T_xy"], s["T_z"]) == (r.T_xy, r.T_z)
    bad = _cli(*SOLVE, "--model", "corrected", "--corrections", "kinetic_flux,nope")
    assert bad.returncode == 2 and "corrections" in bad.stderr


@pytest.mark.slow
def test_cli_list_and_help():
    out = _cli("--list-corrections")
    lines = out.stdout.strip().splitlines()
    assert [ln.split("\t")[0] for ln in lines] == list(theory.CORRECTIONS)
    h = _cli("solve", "--help").stdout
    for opt in ("--N", "--r-p", "--L", "--e-p", "--e-w", "--drive", "--f", "--a", "--g", "--psi-model",
                "--model", "--corrections", "--json"):
        assert opt in h
    for unit in ("[m]", "[Hz]", "[m s-2]", "[1]"):
        assert unit in h


@pytest.mark.unit
def test_grid_variants():
    ds = theory.theory_grid(models=["paper", "corrected"], N=[20, 50], **{k: [v] for k, v in FIG4.items()})
    assert list(ds.variant.values) == corrections.variant_names()
    base = theory.theory_grid(N=[20, 50], **{k: [v] for k, v in FIG4.items()})
    assert "variant" not in base.dims
    for k in ("T_xy", "T_z"):
        assert np.array_equal(ds[k].values, base[k].values)
        assert np.array_equal(ds[k + "_variant"].sel(variant="paper").values, base[k].values)
        assert np.array_equal(ds[k + "_variant"].sel(variant="kinetic").values, base[k + "_kinetic"].values)
        assert np.array_equal(ds[k + "_variant"].sel(variant="corrected").values,
                              ds[k + "_variant"].isel(variant=-1).values)


# ----------------------------------------------------------------------------- plate: kinetic_flux, plate_momentum
def _plate_mc(drive, T_z, u_af, n, seed):
    """Independent Monte Carlo of the ballistic plate (no gravity over the stroke, as in [f3]).

    Units: a = f = 1 (plate z_b in [-1, 1], period 1). Particles cross the top of the stroke z = 1
    at uniform times going down, with speeds from the Maxwellian flux c exp(-c^2/(2 T_z)); each is
    followed by time stepping (step 1/2000 period, then bisection) through all its plate hits until it
    is above z = 1 and rising (no gravity: it never returns). Returns per arrival: mean gain, mean momentum given
    (c + w_final) and mean number of hits, with standard errors."""
    rng = np.random.default_rng(seed)
    if drive == "triangle":
        zb = lambda t: np.where(np.mod(t, 1) < 0.5, -1 + 4 * np.mod(t, 1), 3 - 4 * np.mod(t, 1))  # noqa: E731
        vb = lambda t: np.where(np.mod(t, 1) < 0.5, 4.0, -4.0)  # noqa: E731
    else:
        zb = lambda t: np.sin(2 * np.pi * t)  # noqa: E731
        vb = lambda t: 2 * np.pi * np.cos(2 * np.pi * t)  # noqa: E731
    c = np.sqrt(-2.0 * T_z * np.log(rng.random(n)))          # flux-weighted speeds
    t = rng.random(n)
    z = np.ones(n)
    v = -c
    hits = np.zeros(n)
    dt = 1.0 / 2000
    live = np.ones(n, bool)
    for _ in range(40000):
        if not live.any():
            break
        i = np.nonzero(live)[0]
        t1 = t[i] + dt
        z1 = z[i] + v[i] * dt
        cross = z1 <= zb(t1)
        j = i[cross]
        lo, hi = t[j].copy(), t1[cross]
        for _ in range(45):
            mid = 0.5 * (lo + hi)
            below = z[j] + v[j] * (mid - t[j]) <= zb(mid)
            hi, lo = np.where(below, mid, hi), np.where(below, lo, mid)
        z[j] = z[j] + v[j] * (hi - t[j])
        t[j] = hi
        v[j] = 2 * vb(hi) - v[j]
        hits[j] += 1
        k = i[~cross]
        t[k], z[k] = t1[~cross], z1[~cross]
        live[i] = ~((z[i] > 1.0) & (v[i] > 0)) | (hits[i] == 0)   # above the stroke, rising: gone
    assert not live.any()
    gain, mom = 0.5 * (v * v - c * c), c + v
    se = lambda x: x.std(ddof=1) / math.sqrt(n)  # noqa: E731
    return {"gain": (gain.mean(), se(gain)), "mom": (mom.mean(), se(mom)), "hits": (hits.mean(), se(hits))}


@pytest.mark.slow
@pytest.mark.parametrize("drive,gamma", [("triangle", 1.2), ("triangle", 3.0), ("sine", 1.5)])
def test_plate_moments_and_kinetic_flux_against_monte_carlo(drive, gamma):
    """M/T_z, hits per arrival (plate_momentum) and the energy input with the kinetic flux
    n(0) sqrt(T_z/2pi) (kinetic_flux: sqrt(2) x eq. 13) against the independent plate Monte Carlo."""
    u = theory.plate_speed(drive, 1.0, 1.0)
    T_z = 0.5 * (gamma * u) ** 2
    mc = _plate_mc(drive, T_z, u, 12000 if drive == "triangle" else 5000, seed=7)
    flux = math.sqrt(T_z / (2 * math.pi))
    Mt, H = corrections.plate_moments(gamma, drive)
    m, dm = mc["mom"]
    assert abs(m * flux / T_z - Mt) < 4 * dm * flux / T_z + 2e-3 * Mt
    h, dh = mc["hits"]
    assert abs(h - H) < 4 * dh + 2e-3
    # kinetic plate flux: Q_in = N g <gain> flux / T_z (n(0) = N g/(L^2 T_z)); eq. (13) with sqrt(2)
    e, de = mc["gain"]
    q_kin = float(theory.Q_in(T_z, 1, drive, 1.0, 1.0, g=1.0, qin_model="kinetic"))
    assert abs(e * flux / T_z - q_kin) < 4 * de * flux / T_z + 2e-3 * q_kin
    q_pap = float(theory.Q_in(T_z, 1, drive, 1.0, 1.0, g=1.0))
    assert abs(e * flux / T_z / q_pap - math.sqrt(2)) < 4 * de / e * math.sqrt(2) + 3e-3   # kinetic = sqrt(2) x eq. 13


@pytest.mark.slow
def test_plate_momentum_limits():
    # large gamma: M/T_z = 1 + <V_b^2>/T_z = 1 + 2/gamma^2 (both drives: <V_b^2> = u^2), ~one hit per arrival
    for drive in ("triangle", "sine"):
        for gm in (20.0, 60.0):
            Mt, H = corrections.plate_moments(gm, drive)
            assert abs(Mt - (1 + 2 / gm**2)) < 5e-6 and 0 < H - 1 < 1.0 / gm**2   # re-hits: O(gamma^-2)
    # triangle closed forms against the numerical ballistic model of granular.theory.plate (extra moments)
    y = np.array([0.3, 1.5, 2.5, 3.5])
    _, J, P, Hh = theory.plate_flux_integrals(4 * y, "triangle", extra=True)
    assert np.allclose(P / J / 4, [2 * 1.3, (1.5**2 + 6 - 1) / 1.5, (3 * 2.5**2 - 15 + 11) / 2.5, 2 * (3.5**2 + 1) / 3.5],
                       rtol=1e-10)
    assert np.allclose(Hh / J, [1, 1 + 0.5 / 3, 1 + 0.5 / 5, 1], rtol=1e-10)


# ----------------------------------------------------------------------------- accessible area, contact cut
@pytest.mark.unit
@pytest.mark.parametrize("T_z", [0.1, 0.4])
def test_pair_geometry_against_monte_carlo(T_z):
    """Accessible volume and cut contact spheres: Monte Carlo of centre pairs at contact.

    Centre 1 from the barometric density in the accessible box (x, y uniform on [r, L - r], height
    above the lowest centre position exponential), centre 2 = centre 1 + sigma k, k uniform on the
    sphere; the contact sphere counts where centre 2 is accessible. int n^2 (accessible fraction) dV,
    relative to the paper's N^2 g / (2 L^2 T_z), is the pair factor."""
    N, r, L, g = 50, 1.18e-3, 4.8e-2, 9.81
    rng = np.random.default_rng(3)
    n = 2_000_000
    Lp, sig = L - 2 * r, 2 * r
    x, y = rng.random(n) * Lp, rng.random(n) * Lp
    zz = rng.exponential(T_z / g, n)
    k = rng.standard_normal((n, 3))
    k /= np.linalg.norm(k, axis=1)[:, None]
    x2, y2, z2 = x + sig * k[:, 0], y + sig * k[:, 1], zz + sig * k[:, 2]
    ok = (x2 >= 0) & (x2 <= Lp) & (y2 >= 0) & (y2 <= Lp) & (z2 >= 0)
    # E over centre 1 of n(z1) * fraction; int n^2 dV = N E[n(z1)] with n(z1) = n0 exp(-g z1/T)
    n0 = N * g / (Lp * Lp * T_z)
    w = n0 * np.exp(-g * zz / T_z) * ok
    est = N * w.mean() / (N * N * g / (2 * L * L * T_z))
    err = N * w.std() / math.sqrt(n) / (N * N * g / (2 * L * L * T_z))
    fpp, fw = corrections.pair_and_wall_factors(0.4 * T_z, T_z, N, r, L, 0.95, g, ("accessible_area", "contact_cut"))
    assert abs(est - fpp) < 4 * err + 3e-4
    assert fw == pytest.approx(L / Lp, rel=1e-14)
    fpp_a, _ = corrections.pair_and_wall_factors(0.4 * T_z, T_z, N, r, L, 0.95, g, ("accessible_area",))
    assert fpp_a == pytest.approx((L / Lp) ** 2, rel=1e-14)
    assert abs(fpp / fpp_a - 1) > 10 * err    # the cut is resolved by the Monte Carlo


# ----------------------------------------------------------------------------- wall momentum
def _wall_toy(e_w, lam, n, t_end, seed):
    """Toy: non-interacting particles in 1-D between walls at 0 and 1 (restitution e_w), velocities
    redrawn from N(0, 1) at Poisson rate lam (a BGK 'gas'). Returns the time-averaged <v^2> over the
    box, wall hits per particle per time, the mean incoming |v| per hit, the number of hits and the
    standard error of the sum-rule ratio (particles as independent samples)."""
    rng = np.random.default_rng(seed)
    x = rng.random(n)
    v = rng.standard_normal(n)
    t = np.zeros(n)
    tnext = rng.exponential(1 / lam, n)
    v2t = np.zeros(n)
    hits, vin = np.zeros(n), np.zeros(n)
    live = np.ones(n, bool)
    while live.any():
        i = np.nonzero(live)[0]
        tw = np.where(v[i] > 0, (1 - x[i]) / v[i], -x[i] / np.where(v[i] < 0, v[i], -1.0))
        tw = np.where(v[i] == 0, np.inf, tw)
        dt_r = tnext[i] - t[i]
        stop = np.minimum(np.minimum(tw, dt_r), t_end - t[i])
        v2t[i] += v[i] ** 2 * stop
        x[i] += v[i] * stop
        t[i] += stop
        wall = (tw <= dt_r) & (t[i] < t_end)
        jw = i[wall]
        hits[jw] += 1
        vin[jw] += np.abs(v[jw])
        x[jw] = np.where(v[jw] > 0, 1.0, 0.0)
        v[jw] *= -e_w
        jr = i[~wall & (t[i] < t_end)]
        v[jr] = rng.standard_normal(jr.size)
        tnext[jr] = t[jr] + rng.exponential(1 / lam, jr.size)
        live[i] = t[i] < t_end
    mom = (1 + e_w) * vin                      # momentum given to the walls, per particle
    ratio = mom.sum() / (2 * v2t.sum())
    d = mom / mom.mean() - v2t / v2t.mean()    # delta method for the ratio of means
    return v2t.sum() / (n * t_end), hits.sum() / (n * t_end), vin.sum() / hits.sum(), ratio, \
        ratio * d.std(ddof=1) / math.sqrt(n)


@pytest.mark.unit
@pytest.mark.parametrize("e_w,lam", [(0.7, 1.0), (0.95, 0.6), (0.7, 5.0)])
def test_wall_momentum_sum_rule_in_toy(e_w, lam):
    """wall_momentum rests on the exact sum rule: the walls take up the box's kinetic stress,
    (hit rate) (1 + e_w) <|v|>_in = 2 N <v^2>_box / L (1-D, two walls; here N = L = 1). With a
    Gaussian incoming flux at T = <v^2>_box, <|v|>_in = sqrt(pi T/2) and the rate is 2/(1 + e_w) times
    the Maxwellian estimate 2 n sqrt(T/2pi) -- the factor in granular.corrections."""
    T_box, rate, vin, ratio, err = _wall_toy(e_w, lam, n=400, t_end=40.0, seed=11)
    assert abs(ratio - 1) < 4 * err + 1e-3 and err < 0.02    # exact up to the finite run's statistics
    maxwell = 2 * math.sqrt(T_box / (2 * math.pi))
    gauss_in = 2 * T_box / ((1 + e_w) * math.sqrt(math.pi * T_box / 2))
    assert gauss_in / maxwell == pytest.approx(2 / (1 + e_w), rel=1e-12)
    fa = corrections.factors(0.18, 0.42, 50, 1.18e-3, 4.8e-2, 0.95, e_w, "triangle", 1e-3, 30.0,
                             corrections=["wall_momentum"])
    assert fa["Q_w"] == pytest.approx(2 / (1 + e_w), rel=1e-14)


# ----------------------------------------------------------------------------- Enskog
@pytest.mark.slow
def test_enskog_stress_coefficients_against_monte_carlo():
    """Collisional stress of an anisotropic Maxwellian: <Theta(g.k) (g.k)^2 k_i k_j> over Gaussian
    relative velocities (covariance 2 T) and k uniform, relative to the isotropic value at T = T_z:
    zz -> (3 T_z + 2 T_xy)/5, xx -> (4 T_xy + T_z)/5 (the coefficients Bz, Bx of MODEL.md)."""
    rng = np.random.default_rng(5)
    n = 4_000_000
    th = 0.4
    sd = np.sqrt(2 * np.array([th, th, 1.0]))
    gv = rng.standard_normal((n, 3)) * sd
    k = rng.standard_normal((n, 3))
    k /= np.linalg.norm(k, axis=1)[:, None]
    gk = np.einsum("ij,ij->i", gv, k)
    w = np.where(gk > 0, gk * gk, 0.0)
    iso = 2.0 / 2 / 3                       # isotropic T = 1: <Theta (g.k)^2> k_z^2 -> (1/2)(2)(1/3)
    zz, xx = np.mean(w * k[:, 2] ** 2), np.mean(w * k[:, 0] ** 2)
    ezz, exx = np.std(w * k[:, 2] ** 2) / math.sqrt(n), np.std(w * k[:, 0] ** 2) / math.sqrt(n)
    assert abs(zz / iso - (3 + 2 * th) / 5) < 4 * ezz / iso
    assert abs(xx / iso - (4 * th + 1) / 5) < 4 * exx / iso


@pytest.mark.unit
def test_enskog_profile_against_ode():
    """Pair and wall integrals of the Enskog hydrostatic profile against scipy's ODE solver in z."""
    from scipy.integrate import solve_ivp
    N, r, L, e_p, g = 200, 1.18e-3, 4.8e-2, 0.95, 9.81
    T_xy, T_z = 0.15, 0.2
    th = T_xy / T_z
    Lp = L - 2 * r
    vp = 4 / 3 * math.pi * r**3
    Bz, Bx = 2 * (1 + e_p) * (3 + 2 * th) / 5, 2 * (1 + e_p) * (4 + 1 / th) / 5
    chi = corrections.chi_cs

    def p(ph):
        return ph * (1 + Bz * ph * chi(ph))
    from scipy.optimize import brentq
    phi0 = brentq(lambda ph: p(ph) - g * vp * N / (Lp**2 * T_z), 0, 0.5, xtol=1e-15)
    # d phi/dz from dP/dz = -n g with P = n T_z (1 + Bz phi chi): p'(phi) phi' = -g phi / T_z (numerical p')
    h = 1e-7

    def rhs(z, s):
        ph = s[0]
        dpdphi = (p(ph + h) - p(ph - h)) / (2 * h)
        cap = 0.5 * (1 - z / (2 * r)) if z < 2 * r else 0.0
        return [-g * ph / (T_z * dpdphi), (ph / vp) ** 2 * chi(ph) * (1 - cap),
                ph / vp * (1 + Bx * ph * chi(ph)), ph / vp]
    sol = solve_ivp(rhs, [0, 60 * T_z / g], [phi0, 0, 0, 0], rtol=1e-10, atol=1e-14, max_step=r / 4)
    I2, Iw, Ntot = sol.y[1, -1], sol.y[2, -1], sol.y[3, -1] * Lp**2
    assert Ntot == pytest.approx(N, rel=1e-6)
    fpp, fw = corrections.pair_and_wall_factors(T_xy, T_z, N, r, L, e_p, g,
                                                ("accessible_area", "contact_cut", "enskog"))
    axy = (1 - r / Lp) ** 2
    assert fpp == pytest.approx(Lp**2 * axy * I2 / (N * N * g / (2 * L * L * T_z)), rel=2e-6)
    assert fw == pytest.approx(Lp * Iw / (N / L), rel=2e-6)
    # dilute limit: the Enskog factors tend to those without enskog
    a = corrections.pair_and_wall_factors(T_xy, T_z, 2, r, L, e_p, g, ("accessible_area", "contact_cut", "enskog"))
    b = corrections.pair_and_wall_factors(T_xy, T_z, 2, r, L, e_p, g, ("accessible_area", "contact_cut"))
    assert a[0] == pytest.approx(b[0], rel=2e-3) and a[1] == pytest.approx(b[1], rel=2e-3)


@pytest.mark.unit
def test_ingredients_identities():
    """With plate_momentum the plate carries the weight: nu_plate <dp> = N g; the products of rate
    and mean per collision give the fluxes; without it the barometric n(0) over-counts the momentum."""
    N, T_xy, T_z = 50, 0.18, 0.42
    q = theory.fluxes(T_xy, T_z, N, **FIG4, model="corrected")
    m = theory.ingredients(T_xy, T_z, N, **FIG4, model="corrected")
    assert m["nu_plate"] * m["dp_plate"] == pytest.approx(N * 9.81, rel=1e-12)
    assert m["nu_plate"] * m["dE_plate"] == pytest.approx(q["Q_in"], rel=1e-12)
    assert m["nu_wall"] * m["dE_wall"] == pytest.approx(q["Q_w"], rel=1e-12)
    p = theory.ingredients(T_xy, T_z, N, **FIG4, model="kinetic")
    Mt, _ = corrections.plate_moments(float(theory.gamma_of(T_z, theory.plate_speed("triangle", 1e-3, 30.0))),
                                      "triangle")
    assert p["nu_plate"] * p["dp_plate"] / (N * 9.81) == pytest.approx(Mt, rel=1e-12)
    assert p["dE_wall"] == pytest.approx((1 - 0.95**2) * T_xy, rel=1e-12)   # eq. (12): (1 - e_w^2) T_xy per hit
