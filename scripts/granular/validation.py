"""Validation of the event-driven engine against exact hard-sphere results (issue 8).

Library code (no snakemake import). Each ``scene_*`` function drives :func:`granular.run.make_state`
and :func:`granular.run.advance_samples` directly, and returns an ``xarray.Dataset`` holding the
measured series, the exact curve it is compared with, and a table of checks along the dim
``check`` (see :func:`check`). ``scripts/validate.py`` writes one file per scene
(``results/validation/<scene>.nc``); ``scripts/plot_validation.py`` draws them and writes
``VALIDATION.md`` from the stored checks.

Scenes and their exact references
---------------------------------
``elastic``  Elastic spheres in a periodic cube (g = 0) at solid fraction phi, reduced units
    sigma = 2 r_p = 1, m = 1, T = 1. Velocities: Maxwell-Boltzmann (KS test on the pooled
    components of snapshots several collision times apart). Collision frequency per particle:
    omega_E = 4 sqrt(pi) n sigma^2 chi sqrt(T/m) with the Carnahan-Starling (CS) contact value
    chi = (1 - phi/2)/(1 - phi)^3 (the total pair-collision rate is N omega_E / 2). Pressure from
    the collision virial: P V = N T + W/(3 t), Z = 1 + W/(3 N T t), against CS
    Z = (1 + phi + phi^2 - phi^3)/(1 - phi)^3.
    For equilibrium elastic hard spheres both relations are exact given the true contact value
    g(sigma) (positions and velocities are uncorrelated): omega = 4 sqrt(pi) n sigma^2 g(sigma)
    sqrt(T) and Z = 1 + 4 phi g(sigma). The only approximation in the reference is CS itself,
    which is 0.1-0.5 % off the simulated hard-sphere EOS near phi = 0.3 (CS Z(0.3) = 3.9738 vs.
    about 3.98 from MD/virial series). Finite-N effects: T is 2K/(3N); with the total momentum
    fixed, <|v_i - v_j|^2> = 6 T N/(N-1), so the rate is higher by ~1/(2N) (5e-4 at N = 1000).

``haff``  Homogeneous cooling (periodic, inelastic e_p, no driving, TC guard off). Elastic
    equilibration first (so the pair structure is the equilibrium one), then a fresh state with
    e_p from the same positions and velocities, T0 = 1. Haff: T(t) = T0/(1 + t/t0)^2,
    t0 = 6/[(1 - e_p^2) omega_E(0)]; per collision: T = T0 exp[-(1 - e_p^2) tau/3], tau = 2 N_pp/N
    collisions per particle. Both assume a Maxwellian; the homogeneous cooling state has the
    Sonine coefficient a2 = 16 (1-e)(1-2e^2)/[81 - 17e + 30 e^2 (1-e)] (van Noije & Ernst 1998,
    d = 3), which changes the cooling rate by (1 + 3 a2/16) and the collision rate by
    (1 - a2/16): -0.27 % and +0.09 % at e = 0.9 (see :func:`sonine_a2`), far below the 2 %
    tolerance. The check is made only while the gas is homogeneous: the kinetic energy of the
    coarse-grained flow field (4^3 cells) must stay below 3x its value for uncorrelated velocities.

``gravity``  Elastic gas on a static elastic bottom in the box (e_p = e_w = 1, a = 0, g > 0).
    Equilibrium: isothermal (T_x = T_y = T_z = T at all heights), density barometric
    n ~ exp(-g z/T) in the dilute limit; with excluded volume (local-density approximation with
    the CS equation of state) ln n + beta mu_ex(phi(z)) is linear in z with slope -g/T exactly,
    where beta mu_ex = (8 phi - 9 phi^2 + 3 phi^3)/(1 - phi)^3. The run starts from anisotropic,
    uniform (non-Maxwellian) velocities, so isotropy must be produced by the pair collisions.
    Energy: the total (kinetic + potential) must not drift by more than 1e-10 relative.

``plate``  One elastic ball on a sine plate z_p = a sin(w t), no walls reached (vx = vy = 0).
    Period-1 orbit: flight time 1/f between impacts at the same phase, so the ball leaves and
    lands at the same height: v_out = -v_in = g/(2f), and the elastic rule v_out = 2 V_p - v_in
    gives V_p = a w cos(w t*) = 0 (for restitution e the condition is (1+e) a w cos(w t*) =
    (1-e) g/(2f) ... with e = 1, cos(w t*) = 0). Linearising the impact map about t* with
    sin(w t*) = 1 (plate at its top) gives the Jacobian [[1, 2/g], [2A, 1 + 4A/g]], A = -a w^2,
    det 1, trace 2 - 4 Gamma (Gamma = a w^2/g): elliptic (stable) for Gamma < 1, hyperbolic for
    Gamma > 1 (eigenvalue lambda = 2 Gamma - 1 + sqrt((2 Gamma - 1)^2 - 1) in magnitude). The
    engine started on the elliptic fixed point must stay on it; in unstable/chaotic cases its
    impacts are compared with the exact impact map solved to 50 digits (mpmath), and agree until
    round-off, amplified by the dynamics, grows: an exact orbit started 1e-15 (relative) away
    measures that amplification.
"""
from __future__ import annotations

import math

import numpy as np

from . import engine as E
from . import stats
from . import checks as _checks
from .checks import OPS, RESOLVE_FRACTION, check, checks_dataset, read_checks, status  # noqa: F401
from .params import Diagnostics, Physics, RunControl


# the engine-facing halves of the plate-contact checks live beside their users (here and in
# stability), so granular.checks itself does not depend on the engine
def engine_plate_health(st):
    """(plate_snap_max [m], n_plate_search_cap) of a run state, from granular.run.run_checks;
    (None, None) for an engine without them (plate_contact_checks then fails)."""
    from . import run as R
    if not hasattr(R, "run_checks"):
        return None, None
    rc = R.run_checks(st)
    return rc["plate_snap_max"], rc["n_plate_search_cap"]


def plate_contact_checks(label, snap_max, n_cap, scale, floor=None):
    """granular.checks.plate_contact_checks with the engine's sine-plate contact criterion
    (E.H_TOL) as the floor unless ``floor`` is given."""
    floor = float(getattr(E, "H_TOL", 0.0)) if floor is None else floor
    return _checks.plate_contact_checks(label, snap_max, n_cap, scale, floor)

# ============================================================================================
# exact references
# ============================================================================================


def chi_cs(phi):
    """Carnahan-Starling contact value of the pair distribution, (1 - phi/2)/(1 - phi)^3."""
    phi = np.asarray(phi, dtype=float)
    return (1.0 - 0.5 * phi) / (1.0 - phi) ** 3


def z_cs(phi):
    """Carnahan-Starling compressibility factor PV/(NT) = (1 + phi + phi^2 - phi^3)/(1 - phi)^3."""
    phi = np.asarray(phi, dtype=float)
    return (1.0 + phi + phi ** 2 - phi ** 3) / (1.0 - phi) ** 3


def mu_ex_cs(phi):
    """Carnahan-Starling excess chemical potential beta mu_ex = (8 phi - 9 phi^2 + 3 phi^3)/(1-phi)^3."""
    phi = np.asarray(phi, dtype=float)
    return (8.0 * phi - 9.0 * phi ** 2 + 3.0 * phi ** 3) / (1.0 - phi) ** 3


def number_density(phi, sigma=1.0):
    return 6.0 * np.asarray(phi, dtype=float) / (math.pi * sigma ** 3)


def enskog_rate(phi, T=1.0, sigma=1.0, m=1.0, chi=None):
    """Enskog collision frequency per particle, 4 sqrt(pi) n sigma^2 chi sqrt(T/m) (chi: CS default)."""
    chi = chi_cs(phi) if chi is None else chi
    return 4.0 * math.sqrt(math.pi) * number_density(phi, sigma) * sigma ** 2 * chi * np.sqrt(T / m)


def haff_T(t, e_p, omega0, T0=1.0):
    """Haff's law T0/(1 + t/t0)^2, t0 = 6/[(1 - e_p^2) omega0]."""
    t0 = 6.0 / ((1.0 - e_p ** 2) * omega0)
    return T0 / (1.0 + np.asarray(t, dtype=float) / t0) ** 2


def haff_T_per_collision(tau, e_p, T0=1.0):
    """Temperature after tau collisions per particle, T0 exp[-(1 - e_p^2) tau/3]."""
    return T0 * np.exp(-(1.0 - e_p ** 2) * np.asarray(tau, dtype=float) / 3.0)


def sonine_a2(e):
    """Second Sonine coefficient of the homogeneous cooling state in 3D (van Noije & Ernst 1998)."""
    return 16.0 * (1.0 - e) * (1.0 - 2.0 * e ** 2) / (81.0 - 17.0 * e + 30.0 * e ** 2 * (1.0 - e))


def plate_period1(f, g, Gamma):
    """The elastic period-1 orbit on a sine plate: (a, t*, v_out, trace of the impact map's
    Jacobian). Impacts at w t* = pi/2 (plate at its top, V_p = 0), v_out = g/(2f)."""
    w = 2.0 * math.pi * f
    a = Gamma * g / w ** 2
    t_star = 0.25 / f
    return a, t_star, g / (2.0 * f), 2.0 - 4.0 * Gamma


# ============================================================================================
# checks
# ============================================================================================
# the check model lives in granular.checks (shared with the stability suite and the summary)
# ============================================================================================
# shared measurement helpers
# ============================================================================================
def ks_normal(v, T):
    """Kolmogorov-Smirnov test of velocity components v against N(0, T): (D, p)."""
    from scipy import stats as st
    r = st.kstest(np.asarray(v, dtype=float).ravel() / math.sqrt(T), "norm")
    return float(r.statistic), float(r.pvalue)


def isothermal_chi2(T_bins, err_bins, T_ref):
    """chi^2 of profile temperatures against one common temperature: (chi2, dof, p-value).

    ``T_bins``/``err_bins`` are arrays (any shape, e.g. component x bin); nan entries are ignored.
    """
    from scipy import stats as st
    T_bins = np.asarray(T_bins, dtype=float)
    err_bins = np.asarray(err_bins, dtype=float)
    ok = np.isfinite(T_bins) & np.isfinite(err_bins) & (err_bins > 0)
    zz = (T_bins[ok] - T_ref) / err_bins[ok]
    chi2 = float((zz ** 2).sum())
    dof = int(ok.sum()) - 1
    return chi2, dof, float(st.chi2.sf(chi2, dof)) if dof > 0 else math.nan


def max_t_test(d):
    """Test that every column mean of d (batches x k) is 0: the largest |t| (batch means, nb - 1
    dof) with a Bonferroni correction, valid whatever the correlations between the columns
    (Hotelling's T^2 is not usable here: energy conservation makes one combination of the layer
    temperatures nearly noise-free, so it tests the reference far beyond the data's resolution).
    Returns (max |t|, k, nb - 1, p-value)."""
    from scipy import stats as st
    d = np.asarray(d, dtype=float)
    nb, k = d.shape
    t = d.mean(axis=0) / (d.std(axis=0, ddof=1) / math.sqrt(nb))
    tmax = float(np.max(np.abs(t)))
    return tmax, k, nb - 1, float(min(1.0, k * 2.0 * st.t.sf(tmax, nb - 1)))


def hotelling(d):
    """Hotelling's T^2 test that the mean of the rows of d (batches x k) is 0, with the
    covariance between the k columns estimated from the batches: (F, dof1, dof2, p-value)."""
    from scipy import stats as st
    d = np.asarray(d, dtype=float)
    nb, k = d.shape
    if nb <= k:
        raise ValueError(f"Hotelling's test needs more batches ({nb}) than quantities ({k})")
    m = d.mean(axis=0)
    S = np.cov(d, rowvar=False).reshape(k, k)
    t2 = float(nb * m @ np.linalg.solve(S, m))
    F = (nb - k) / (k * (nb - 1.0)) * t2
    return F, k, nb - k, float(st.f.sf(F, k, nb - k))


def layer_groups(counts, min_counts, n_layers):
    """Split the bins with at least min_counts samples into n_layers contiguous groups of about
    equal counts (lists of bin indices)."""
    idx = np.nonzero(np.asarray(counts) >= min_counts)[0]
    c = np.cumsum(np.asarray(counts, dtype=float)[idx])
    edges = np.searchsorted(c, c[-1] * np.arange(1, n_layers) / n_layers)
    return [g for g in np.split(idx, edges) if g.size]


def profile_test(prof_batches, ref_bins, groups, cols):
    """Per-batch layer temperatures minus the reference: Hotelling test over (component, layer).

    ``prof_batches`` is (batch, bin, column) of the engine's profile accumulators, ``ref_bins``
    the reference T per bin (count-weighted within each layer and batch), ``cols`` a list of
    column tuples, each averaged into one component (e.g. [(PR_VX2,), (PR_VY2,), (PR_VZ2,)]).
    Returns (F, k, dof, p, max |T/ref - 1|)."""
    pr = np.asarray(prof_batches, dtype=float)
    d, rel = [], []
    for cc in cols:
        for g in groups:
            n = pr[:, g, E.PR_N].sum(axis=1)
            T = sum(pr[:, g, c].sum(axis=1) for c in cc) / (len(cc) * n)
            ref = (pr[:, g, E.PR_N] * ref_bins[g]).sum(axis=1) / n
            d.append(T - ref)
            rel.append(abs(T.mean() / ref.mean() - 1.0))
    F, k, dof, p = max_t_test(np.stack(d, axis=1))
    return F, k, dof, p, float(max(rel))


def isotropy_test(prof_batches, groups):
    """Hotelling test of T_z - (T_x + T_y)/2 = 0 in every layer: (F, k, dof, p, max |T_z/T_xy - 1|)."""
    pr = np.asarray(prof_batches, dtype=float)
    d, rel = [], []
    for g in groups:
        n = pr[:, g, E.PR_N].sum(axis=1)
        tz = pr[:, g, E.PR_VZ2].sum(axis=1) / n
        txy = 0.5 * (pr[:, g, E.PR_VX2].sum(axis=1) + pr[:, g, E.PR_VY2].sum(axis=1)) / n
        d.append(tz - txy)
        rel.append(abs(tz.mean() / txy.mean() - 1.0))
    F, k, dof, p = max_t_test(np.stack(d, axis=1))
    return F, k, dof, p, float(max(rel))


def log_slope(z, n, n_err, correction=None):
    """Weighted least-squares slope of ln n (+ correction) against z: (slope, error)."""
    z = np.asarray(z, dtype=float)
    y = np.log(n)
    if correction is not None:
        y = y + correction
    w = np.asarray(n, dtype=float) / np.asarray(n_err, dtype=float)   # 1/sigma of ln n
    A = np.stack([z, np.ones_like(z)], axis=1) * w[:, None]
    coef, *_ = np.linalg.lstsq(A, y * w, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    res = (A @ coef - y * w)
    dof = max(len(z) - 2, 1)
    scale = max(float(res @ res) / dof, 1.0)      # inflate if the fit is worse than the errors
    return float(coef[0]), float(math.sqrt(cov[0, 0] * scale))


def flow_energy_ratio(pos, vel, L, m=4):
    """Kinetic energy of the coarse-grained flow (m^3 cells) over its value for uncorrelated
    velocities (the number of occupied cells times T): ~1 while homogeneous, grows with vortices
    and clusters."""
    N = pos.shape[0]
    idx = np.floor(np.mod(pos, L) / (L / m)).astype(int).clip(0, m - 1)
    c = (idx[:, 0] * m + idx[:, 1]) * m + idx[:, 2]
    cnt = np.bincount(c, minlength=m ** 3).astype(float)
    e_flow = 0.0
    for k in range(3):
        s = np.bincount(c, weights=vel[:, k], minlength=m ** 3)
        with np.errstate(invalid="ignore", divide="ignore"):
            e_flow += np.where(cnt > 0, s ** 2 / cnt, 0.0).sum()
    T = (vel ** 2).sum() / (3.0 * N)
    return float(e_flow / (3.0 * T * max((cnt > 0).sum() - 1, 1)))


def energy_drift(etot, e0):
    """Largest relative deviation of the total-energy series from e0."""
    etot = np.asarray(etot, dtype=float)
    return float(np.max(np.abs(etot / e0 - 1.0))) if etot.size else 0.0


def _periodic_physics(N, phi, e_p=1.0):
    r = 0.5
    L = (N * (4.0 / 3.0) * math.pi * r ** 3 / phi) ** (1.0 / 3.0)
    return Physics(N=N, r_p=r, L=L, e_p=e_p, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")


_NO_DIAG = Diagnostics(profiles=False, hist=False, budget=False)


# ============================================================================================
# scene 1: elastic gas, periodic
# ============================================================================================
def elastic_gas(phi, N=2000, coll_per_particle=1000.0, warmup_per_particle=20.0, n_snapshots=20,
                seed=1, chi_ref=None):
    """Run one elastic periodic gas; return the measured rate, Z, KS statistics (a dict).

    ``chi_ref`` overrides the contact value of the references (tests: chi = 1 must be rejected)."""
    from . import run as R
    ph = _periodic_physics(N, phi)
    omega = float(enskog_rate(phi))
    dt = 1.0 / omega                              # ~one collision per particle per sample
    ctrl = RunControl(dt_sample=dt, seed=seed, T0=1.0, t_c=0.0, progress_s=0.0)
    st = R.make_state(ph, ctrl, _NO_DIAG, T0=1.0)
    R.advance_samples(st, max(1, int(round(warmup_per_particle))))
    n_tot = max(n_snapshots, int(round(coll_per_particle)))
    per = max(1, n_tot // n_snapshots)
    S_parts, snaps, cpu = [], [], 0.0
    C0 = st.C.copy()
    for _ in range(n_snapshots):
        S, _, _, c = R.advance_samples(st, per)
        cpu += c
        S_parts.append(S.copy())
        snaps.append(st.vel.copy())              # g = 0: velocities are current between events
    S = np.concatenate(S_parts)
    t = S.shape[0] * dt
    T_series = (S[:, E.S_TX] + S[:, E.S_TY] + S[:, E.S_TZ]) / 3.0
    T = float(T_series.mean())
    npp = S[:, E.S_NPP]
    vir = S[:, E.S_VIR]
    rate = 2.0 * npp.sum() / (N * t)
    rate_rel_err = stats.blocking_error(npp)[0] / npp.mean()
    Z = 1.0 + vir.sum() / (3.0 * N * T * t)
    Z_err = stats.blocking_error(vir)[0] * S.shape[0] / (3.0 * N * T * t)
    chi = chi_cs(phi) if chi_ref is None else chi_ref
    rate_ref = float(enskog_rate(phi, T=T, chi=chi))
    Z_ref = float(z_cs(phi)) if chi_ref is None else 1.0 + 4.0 * phi * chi_ref
    v = np.concatenate(snaps).ravel()
    D, p = ks_normal(v, T)
    kurt = float(np.mean(v ** 4) / np.mean(v ** 2) ** 2)
    dC = st.C - C0
    return dict(phi=phi, N=N, T=T, t=t, n_pp=int(npp.sum()), rate=rate, rate_ref=rate_ref,
                rate_rel_err=float(rate_rel_err), Z=Z, Z_ref=Z_ref, Z_err=float(Z_err), ks_D=D, ks_p=p,
                kurtosis=kurt, n_v=int(v.size), v_sample=v, cpu=cpu,
                coll_per_s=float((dC[E.C_PP]) / cpu) if cpu > 0 else math.nan,
                n_guard=int(dC[E.C_GUARD_TC]))


def scene_elastic(cfg):
    """Scene 1 for every phi in cfg['phi']: dataset with rates, Z, KS and the checks."""
    import xarray as xr
    phis = [float(p) for p in cfg["phi"]]
    rows = [elastic_gas(p, N=int(cfg["N"]), coll_per_particle=float(cfg["coll_per_particle"]),
                        warmup_per_particle=float(cfg["warmup_per_particle"]),
                        n_snapshots=int(cfg["n_snapshots"]), seed=int(cfg.get("seed", 1))) for p in phis]
    tr, tz, pmin = float(cfg["tol_rate"]), float(cfg["tol_Z"]), float(cfg["ks_p_min"])
    checks = []
    for r in rows:
        ph = f"{r['phi']:g}"
        checks.append(check(f"elastic phi={ph}: collision rate / Enskog-CS - 1", r["rate"] / r["rate_ref"] - 1,
                            tr, err=r["rate_rel_err"], measured=r["rate"], reference=r["rate_ref"]))
        checks.append(check(f"elastic phi={ph}: Z (virial) / Carnahan-Starling - 1", r["Z"] / r["Z_ref"] - 1,
                            tz, err=r["Z_err"] / r["Z_ref"], measured=r["Z"], reference=r["Z_ref"]))
        checks.append(check(f"elastic phi={ph}: KS p-value, velocities vs Maxwell-Boltzmann", r["ks_p"], pmin,
                            op=">=", measured=r["ks_D"], reference=0.0,
                            note=f"KS D = {r['ks_D']:.2e} over {r['n_v']} components; kurtosis {r['kurtosis']:.4f} (MB: 3)"))
        # t_c = 0 here: the guard cannot fire, so the count is reported, not counted as a pass
        checks.append(check(f"elastic phi={ph}: TC guard events (guard off, t_c = 0)", r["n_guard"], 0, op="info",
                            unit="count"))
    ds = xr.Dataset(coords={"phi": phis})
    for k, u in (("rate", "1"), ("rate_ref", "1"), ("rate_rel_err", "1"), ("Z", "1"), ("Z_ref", "1"),
                 ("Z_err", "1"), ("ks_D", "1"), ("ks_p", "1"), ("kurtosis", "1"), ("T", "1"), ("t", "1"),
                 ("n_pp", "1"), ("coll_per_s", "s-1"), ("cpu", "s")):
        ds[k] = ("phi", np.array([r[k] for r in rows], dtype=float))
        ds[k].attrs["units"] = u
    ds["rate"].attrs["long_name"] = "pair collisions per particle per unit time (sigma = m = T0 = 1)"
    ds["Z"].attrs["long_name"] = "compressibility factor from the collision virial"
    # velocity pdf of the densest case for the figure
    v = rows[-1]["v_sample"] / math.sqrt(rows[-1]["T"])
    edges = np.linspace(-5, 5, 81)
    h, _ = np.histogram(v, bins=edges, density=True)
    ds = ds.assign_coords(v=0.5 * (edges[1:] + edges[:-1]))
    ds["v_pdf"] = ("v", h)
    ds["v_pdf"].attrs.update(units="1", long_name=f"pdf of v_i/sqrt(T) at phi = {phis[-1]:g}")
    ds.attrs.update(N=int(cfg["N"]), coll_per_particle=float(cfg["coll_per_particle"]),
                    units_note="reduced units: sigma = 2 r_p = 1, m = 1, T = 1")
    return xr.merge([ds, checks_dataset(checks)])


# ============================================================================================
# scene 2: homogeneous cooling
# ============================================================================================
def haff_run(e_p, N=2000, phi=0.05, T_end=0.2, n_samples=200, warmup_per_particle=20.0, seed=1,
             flow_cells=4, n_flow=20):
    """Cool a homogeneous gas from T0 = 1 until Haff's law predicts T_end; per-sample series."""
    from . import run as R
    ph_el = _periodic_physics(N, phi, 1.0)
    omega0 = float(enskog_rate(phi))
    st = R.make_state(ph_el, RunControl(dt_sample=1.0 / omega0, seed=seed, T0=1.0, t_c=0.0), _NO_DIAG, T0=1.0)
    R.advance_samples(st, max(1, int(round(warmup_per_particle))))      # equilibrium structure
    E.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
    pos = np.mod(st.pos.copy(), ph_el.L)
    vel = st.vel.copy()
    vel *= math.sqrt(3.0 * N / (vel ** 2).sum())     # T0 = 1 exactly (round-off only)
    t0 = 6.0 / ((1.0 - e_p ** 2) * omega0)
    t_end = t0 * (1.0 / math.sqrt(T_end) - 1.0)
    dt = t_end / n_samples
    ph = _periodic_physics(N, phi, e_p)
    st = R.make_state(ph, RunControl(dt_sample=dt, seed=seed, t_c=0.0, progress_s=0.0), _NO_DIAG,
                      pos=pos, vel=vel)
    S_parts, flow_t, flow = [], [0.0], [flow_energy_ratio(pos, vel, ph.L, flow_cells)]
    per = max(1, n_samples // n_flow)
    done = 0
    while done < n_samples:
        n = min(per, n_samples - done)
        S, _, _, _ = R.advance_samples(st, n)
        S_parts.append(S.copy())
        done += n
        E.synchronise(st.now, st.pos, st.vel, st.tp, st.N, st.P)
        flow_t.append(done * dt)
        flow.append(flow_energy_ratio(st.pos, st.vel, ph.L, flow_cells))
    S = np.concatenate(S_parts)
    t = dt * np.arange(1, S.shape[0] + 1)
    T = (S[:, E.S_TX] + S[:, E.S_TY] + S[:, E.S_TZ]) / 3.0
    tau = 2.0 * np.cumsum(S[:, E.S_NPP]) / N
    return dict(e_p=e_p, t=t, T=T, tau=tau, omega0=omega0, t0=t0, flow_t=np.array(flow_t),
                flow=np.array(flow), n_guard=int(st.C[E.C_GUARD_TC]), n_pp=int(st.C[E.C_PP]))


def haff_deviations(runs, e_ref=None):
    """Mean over replicate runs (same e_p, same sampling times) of T/T_Haff(t) - 1 and of
    T/T_Haff(tau) - 1, with standard errors across replicates: (dev_t, err_t, dev_c, err_c)."""
    e = runs[0]["e_p"] if e_ref is None else e_ref
    dt = np.stack([r["T"] / haff_T(r["t"], e, r["omega0"]) - 1.0 for r in runs])
    dc = np.stack([r["T"] / haff_T_per_collision(r["tau"], e) - 1.0 for r in runs])
    n = len(runs)

    def se(x):
        return x.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(x.shape[1], np.nan)

    return dt.mean(axis=0), se(dt), dc.mean(axis=0), se(dc)


def haff_checks(runs, tol, flow_max, e_ref=None):
    """Checks of replicate cooling runs against Haff's law (``e_ref``: the e_p the reference
    assumes, default the simulated one; tests set it wrong to see the check fail)."""
    r = runs[0]
    dev_t, err_t, dev_c, err_c = haff_deviations(runs, e_ref)
    i_t = int(np.argmax(np.abs(dev_t)))
    i_c = int(np.argmax(np.abs(dev_c)))
    a2 = sonine_a2(r["e_p"])
    T_end = float(np.mean([x["T"][-1] for x in runs]))
    tau_end = float(np.mean([x["tau"][-1] for x in runs]))
    name = f"haff e_p={r['e_p']:g}"
    return [
        check(f"{name}: max over t of |<T(t)>/Haff - 1|", dev_t[i_t], tol, err=err_t[i_t], measured=1 + dev_t[i_t],
              reference=1.0,
              note=f"{len(runs)} runs, down to T/T0 = {T_end:.3f} (t/t0 = {r['t'][-1] / r['t0']:.2f}); "
                   f"Sonine a2 = {a2:.4f} changes the cooling rate by {100 * 3 * a2 / 16:+.2f} %"),
        check(f"{name}: max over tau of |T(tau)/exp(-(1-e^2) tau/3) - 1|", dev_c[i_c], tol, err=err_c[i_c],
              measured=1 + dev_c[i_c], reference=1.0,
              note=f"tau up to {tau_end:.1f} collisions per particle; Sonine: energy loss per collision "
                   f"{100 * a2 / 4:+.2f} %"),
        check(f"{name}: homogeneous, max flow energy / uncorrelated value", float(max(np.max(x["flow"]) for x in runs)),
              flow_max, op="<=", note="coarse-grained flow field on 4^3 cells, every run"),
        check(f"{name}: TC guard events (guard off, t_c = 0)", sum(x["n_guard"] for x in runs), 0, op="info",
              unit="count"),
    ]


def scene_haff(cfg):
    import xarray as xr
    eps = [float(e) for e in cfg["e_p"]]
    n_samples = int(cfg["n_samples"])
    n_runs = int(cfg["n_runs"])
    seed = int(cfg.get("seed", 1))
    groups = [[haff_run(e, N=int(cfg["N"]), phi=float(cfg["phi"]), T_end=float(cfg["T_end"]), n_samples=n_samples,
                        warmup_per_particle=float(cfg["warmup_per_particle"]), seed=seed + k) for k in range(n_runs)]
              for e in eps]
    checks = []
    for runs in groups:
        checks += haff_checks(runs, float(cfg["tol"]), float(cfg["flow_max"]))
    ds = xr.Dataset(coords={"e_p": eps, "sample": np.arange(n_samples), "run": np.arange(n_runs),
                            "flow_point": np.arange(groups[0][0]["flow"].size)})
    for k, dims in (("T", ("e_p", "run", "sample")), ("tau", ("e_p", "run", "sample")),
                    ("flow", ("e_p", "run", "flow_point"))):
        ds[k] = (dims, np.stack([np.stack([r[k] for r in runs]) for runs in groups]))
    ds["t"] = (("e_p", "sample"), np.stack([runs[0]["t"] for runs in groups]))
    ds["flow_t"] = (("e_p", "flow_point"), np.stack([runs[0]["flow_t"] for runs in groups]))
    ds["T_haff"] = (("e_p", "sample"), np.stack([haff_T(runs[0]["t"], runs[0]["e_p"], runs[0]["omega0"])
                                                 for runs in groups]))
    devs = [haff_deviations(runs) for runs in groups]
    for j, k in enumerate(("dev_t", "dev_t_err", "dev_tau", "dev_tau_err")):
        ds[k] = (("e_p", "sample"), np.stack([d[j] for d in devs]))
    ds["t0"] = ("e_p", np.array([runs[0]["t0"] for runs in groups]))
    ds["sonine_a2"] = ("e_p", np.array([sonine_a2(e) for e in eps]))
    for k in ds.data_vars:
        ds[k].attrs["units"] = "1"
    ds["T"].attrs["long_name"] = "granular temperature (T0 = 1)"
    ds["tau"].attrs["long_name"] = "pair collisions per particle since the start"
    ds["dev_t"].attrs["long_name"] = "mean over runs of T(t)/T_Haff(t) - 1"
    ds["dev_tau"].attrs["long_name"] = "mean over runs of T/exp(-(1-e^2) tau/3) - 1"
    ds.attrs.update(N=int(cfg["N"]), phi=float(cfg["phi"]), n_runs=n_runs,
                    units_note="reduced units: sigma = 2 r_p = 1, m = 1, T0 = 1")
    return xr.merge([ds, checks_dataset(checks)])


# ============================================================================================
# scene 3: elastic gas on a static bottom under gravity
# ============================================================================================
def gravity_run(N=60, r_p=0.5e-3, L=3.0e-2, T0=0.3, g=9.81, anisotropy=2.0, t_warmup=60.0, n_coll=1.0e6,
                dt_sample=2e-3, dz=2.5e-3, z_max=0.2, n_batches=64, seed=7):
    """Run the elastic box; return the profiles (batch means) and the energy series."""
    from . import run as R
    ph = Physics(N=N, r_p=r_p, L=L, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=g, boundary="box")
    diag = Diagnostics(profiles=True, dz=dz, z_min=0.0, z_max=z_max, hist=False, budget=False)
    ctrl = RunControl(dt_sample=dt_sample, seed=seed, T0=T0, t_c=0.0, v_stick=0.0, progress_s=0.0)
    rng = np.random.default_rng(seed)
    # uniform (non-Maxwellian), anisotropic: T_z = anisotropy * T_x = anisotropy * T_y
    Ti = np.array([1.0, 1.0, anisotropy]) * 3.0 * T0 / (2.0 + anisotropy)
    vel = rng.uniform(-1.0, 1.0, size=(N, 3)) * np.sqrt(3.0 * Ti)
    st = R.make_state(ph, ctrl, diag, T0=T0, vel=vel)
    e0 = float(0.5 * (st.vel ** 2).sum() + g * st.pos[:, 2].sum())
    etot = []
    n_w = max(1, int(round(t_warmup / dt_sample)))
    S, _, _, _ = R.advance_samples(st, n_w)
    etot.append(S[:, E.S_ETOT].copy())
    R.rebase(st, ph)
    n_warm_coll = int(st.C[E.C_PP] + st.C[E.C_WALL] + st.C[E.C_PLATE])
    # sampling: batches until n_coll collisions (warm-up included in the energy series)
    rate = n_warm_coll / (n_w * dt_sample)
    n_samp = max(n_batches, int(math.ceil(1.1 * (n_coll - n_warm_coll) / max(rate, 1e-300) / dt_sample)))
    spb = max(1, n_samp // n_batches)
    profs, S_all, cpu = [], [], 0.0
    for _ in range(n_batches):
        S, prof, _, c = R.advance_samples(st, spb)
        R.rebase(st, ph)
        cpu += c
        profs.append(prof.copy())
        S_all.append(S.copy())
        etot.append(S[:, E.S_ETOT].copy())
    S = np.concatenate(S_all)
    pr = np.stack(profs)
    z = diag.z_min + (np.arange(diag.n_zbins) + 0.5) * diag.dz
    dens, dens_err = stats.batch_mean(pr[:, :, E.PR_N] / (spb * L ** 2 * dz))
    T = {}
    for name, col in (("x", E.PR_VX2), ("y", E.PR_VY2), ("z", E.PR_VZ2)):
        T[name] = stats.batch_ratio(pr[:, :, col], pr[:, :, E.PR_N])
    Tmean = {c: (float(S[:, col].mean()), stats.blocking_error(S[:, col])[0])
             for c, col in (("x", E.S_TX), ("y", E.S_TY), ("z", E.S_TZ))}
    etot = np.concatenate(etot)
    C = st.C
    return dict(ph=ph, z=z, n=dens, n_err=dens_err, T=T, Tmean=Tmean, counts=pr[:, :, E.PR_N].sum(axis=0), prof=pr,
                etot=etot, e0=e0, n_coll=int(C[E.C_PP] + C[E.C_WALL] + C[E.C_PLATE]), n_pp=int(C[E.C_PP]),
                n_guard=int(C[E.C_GUARD_TC] + C[E.C_GUARD_STICK]), n_fix=int(C[E.C_PLATE_FIX]), cpu=cpu,
                T_init=Ti)


def microcanonical_T(z, E_above, N, r_p, g):
    """Exact T(z) of N dilute elastic spheres with fixed total energy in the box under gravity.

    One particle at height z leaves E_z = E_above - g (z - r_p) to itself and the others, whose
    density of states is E^(nu - 1) with nu = 2.5 (N - 1) (3/2 kinetic + 1 potential per particle);
    its kinetic energy k then has density k^(1/2) (E_z - k)^(nu - 1), so
    T(z) = (2/3) <k> = E_z / (nu + 3/2). Isothermal only for N -> inf: the relative gradient is
    -g/(T (2.5 N - 1)). ``E_above`` is the total energy minus N g r_p. (Excluded volume ignored.)"""
    nu = 2.5 * (N - 1)
    return (E_above - g * (np.asarray(z, dtype=float) - r_p)) / (nu + 1.5)


def gravity_checks(r, tol_drift, tol_slope, iso_p_min, min_counts, z_fit_min, n_coll_min=1e6, T_ref=None,
                   n_layers=8):
    """Temperature-profile, barometric and energy checks of a :func:`gravity_run` result
    (``T_ref`` overrides the temperature the barometric reference assumes; tests use it).

    Temperatures are compared in ``n_layers`` height layers of equal counts, per batch, by
    :func:`max_t_test` (Bonferroni over layers and components, so their correlations are harmless), with
    the exact finite-N (microcanonical) profile :func:`microcanonical_T`; the N -> inf isothermal
    profile is reported for information."""
    ph = r["ph"]
    Tm = float(np.mean([r["Tmean"][c][0] for c in "xyz"]))
    T_use = Tm if T_ref is None else T_ref
    ok = (r["counts"] >= min_counts)
    groups = layer_groups(r["counts"], min_counts, n_layers)
    T_mc = microcanonical_T(r["z"], r["e0"] - ph.N * ph.g * ph.r_p, ph.N, ph.r_p, ph.g)
    comps = [(E.PR_VX2,), (E.PR_VY2,), (E.PR_VZ2,)]
    F, k, dof, p, dev_mc = profile_test(r["prof"], T_mc, groups, comps)
    F_i, k_i, dof_i, p_iso, dev_iso = profile_test(r["prof"], np.full(r["z"].size, Tm), groups, comps)
    F_a, k_a, dof_a, p_an, dev_an = isotropy_test(r["prof"], groups)
    comp = max(abs(r["Tmean"][c][0] / Tm - 1.0) for c in "xyz")
    comp_err = max(r["Tmean"][c][1] for c in "xyz") / Tm
    lay = f"{len(groups)} layers of equal counts up to z = {r['z'][groups[-1][-1]]:.3g} m, {r['prof'].shape[0]} batches"
    grad = -ph.g / (Tm * (2.5 * ph.N - 1.0))
    fit = ok & (r["z"] >= z_fit_min) & (r["n"] > 0)
    vs = (4.0 / 3.0) * math.pi * ph.r_p ** 3
    s_raw, e_raw = log_slope(r["z"][fit], r["n"][fit], r["n_err"][fit])
    s_cs, e_cs = log_slope(r["z"][fit], r["n"][fit], r["n_err"][fit], correction=mu_ex_cs(r["n"][fit] * vs))
    ref = -ph.g / T_use
    phi_max = float(np.max(r["n"][fit]) * vs)
    drift = energy_drift(r["etot"], r["e0"])
    checks = [
        check("gravity: isotropic, p-value of T_z - T_xy = 0 in every layer (max-t, Bonferroni)", p_an, iso_p_min, op=">=",
              measured=F_a, reference=math.nan,
              note=f"max |t| = {F_a:.2f} over {k_a} quantities, {dof_a} dof; max |T_z/T_xy - 1| = {dev_an:.4f}; {lay}; start T_z/T_x = "
                   f"{r['T_init'][2] / r['T_init'][0]:g}, uniform velocities"),
        check("gravity: T_x,y,z(z) vs exact finite-N profile, p-value (max-t, Bonferroni)", p, iso_p_min, op=">=",
              measured=F, reference=math.nan,
              note=f"max |t| = {F:.2f} over {k} quantities, {dof} dof; microcanonical T(z) = (E - N g r_p - g (z - r_p))/(2.5 (N-1) + 1.5), "
                   f"relative gradient {grad:.3f} m-1; max |T_i/T(z) - 1| = {dev_mc:.4f}"),
        check("gravity: isothermal (N -> inf limit), p-value vs one T (max-t, Bonferroni)", p_iso, iso_p_min, op="info",
              measured=F_i, reference=math.nan,
              note=f"max |t| = {F_i:.2f} over {k_i} quantities, {dof_i} dof; max |T_i/T - 1| = {dev_iso:.4f}: N = {ph.N} is not isothermal "
                   f"(see the row above)"),
        check("gravity: bulk max |T_i/T - 1| (i = x, y, z)", comp, 4 * comp_err if comp_err > 0 else 0.0, op="<=",
              err=comp_err, note="tolerance: 4 standard errors"),
        check("gravity: barometric slope of ln n / (-g/T) - 1 (dilute)", s_raw / ref - 1, tol_slope, err=e_raw / abs(ref),
              measured=s_raw, reference=ref, unit="m-1",
              note=f"z >= {z_fit_min:g} m, phi <= {phi_max:.1e} in the fit range"),
        check("gravity: slope of ln n + beta mu_ex^CS / (-g/T) - 1", s_cs / ref - 1, tol_slope, err=e_cs / abs(ref),
              measured=s_cs, reference=ref, unit="m-1", note="local-density approximation with CS"),
        check("gravity: relative energy drift max |E/E0 - 1|", drift, tol_drift, op="<=",
              note=f"over {r['n_coll']:.3g} collisions ({r['n_pp']:.3g} pair)"),
        # the run stops at n_coll by construction, and t_c = v_stick = 0 switch the guards off: reported only
        check("gravity: collisions (energy drift measured over)", r["n_coll"], n_coll_min, op="info", unit="count"),
        check("gravity: guard events (guards off, t_c = v_stick = 0)", r["n_guard"], 0, op="info", unit="count"),
        check("gravity: centres found below the bottom (plate_fix)", r["n_fix"], 0, op="<=", unit="count",
              kind="bookkeeping"),
    ]
    return checks


def scene_gravity(cfg):
    import xarray as xr
    r = gravity_run(N=int(cfg["N"]), r_p=float(cfg["r_p"]), L=float(cfg["L"]), T0=float(cfg["T0"]),
                    anisotropy=float(cfg["anisotropy"]), t_warmup=float(cfg["t_warmup"]), n_coll=float(cfg["n_coll"]),
                    dt_sample=float(cfg["dt_sample"]), dz=float(cfg["dz"]), z_max=float(cfg["z_max"]),
                    n_batches=int(cfg["n_batches"]), seed=int(cfg.get("seed", 7)))
    checks = gravity_checks(r, float(cfg["tol_drift"]), float(cfg["tol_slope"]), float(cfg["iso_p_min"]),
                            float(cfg["min_counts"]), float(cfg["z_fit_min"]), n_coll_min=float(cfg["n_coll"]))
    ph = r["ph"]
    Tm = float(np.mean([r["Tmean"][c][0] for c in "xyz"]))
    ds = xr.Dataset(coords={"z": r["z"]})
    ds["n"] = ("z", r["n"])
    ds["n_err"] = ("z", r["n_err"])
    ds["counts"] = ("z", r["counts"])
    for c in "xyz":
        ds[f"T_{c}"] = ("z", r["T"][c][0])
        ds[f"T_{c}_err"] = ("z", r["T"][c][1])
    ok = (r["counts"] >= float(cfg["min_counts"])) & (r["n"] > 0)
    zf = r["z"][ok]
    # barometric reference normalised to the measured density in the fit range
    fit = ok & (r["z"] >= float(cfg["z_fit_min"]))
    w = r["n"][fit] / r["n_err"][fit]
    lnA = float(np.sum(w ** 2 * (np.log(r["n"][fit]) + ph.g * r["z"][fit] / Tm)) / np.sum(w ** 2))
    ds["n_barometric"] = ("z", np.where(ok, np.exp(lnA - ph.g * r["z"] / Tm), np.nan))
    ds["valid"] = ("z", ok.astype(np.int8))
    de = r["etot"] / r["e0"] - 1.0                      # the largest |dE/E| in each of <= 2000 blocks
    blocks = np.array_split(de, min(2000, de.size))
    ds["etot_rel"] = ("block", np.array([b[np.argmax(np.abs(b))] for b in blocks]))
    for k, u in (("n", "m-3"), ("n_err", "m-3"), ("n_barometric", "m-3"), ("counts", "1"), ("valid", "1"),
                 ("etot_rel", "1")):
        ds[k].attrs["units"] = u
    for c in "xyz":
        ds[f"T_{c}"].attrs["units"] = ds[f"T_{c}_err"].attrs["units"] = "m2 s-2"
    ds.attrs.update(T_mean=Tm, n_collisions=r["n_coll"], n_collisions_pp=r["n_pp"], cpu_time_s=r["cpu"],
                    z_plot_max=float(zf.max()) if zf.size else float(cfg["z_max"]), **{k: v for k, v in ph.as_dict().items()})
    return xr.merge([ds, checks_dataset(checks)])


# ============================================================================================
# scene 4: one ball on a sine plate
# ============================================================================================
def engine_impacts(z0, v0, r_p, a, f, g, n_bounces, L=1.0, per_flight=64, max_samples=None, health=None):
    """Run the engine for one ball (vx = vy = 0, centred) and record every plate impact.

    Returns (t, v_out, n_missed): impact times and take-off velocities, read from the particle's
    clock and velocity after each impact (samples every ``1/(per_flight f)`` stop the loop; an
    interval with two impacts loses one, counted in ``n_missed``, and ends the record)."""
    from . import run as R
    ph = Physics(N=1, r_p=r_p, L=L, e_p=1.0, e_w=1.0, drive="sine", f=f, a=a, g=g, boundary="box")
    dt = 1.0 / (per_flight * f)
    ctrl = RunControl(dt_sample=dt, seed=0, t_c=0.0, v_stick=0.0, progress_s=0.0)
    pos = np.array([[0.5 * L, 0.5 * L, z0]])
    vel = np.array([[0.0, 0.0, v0]])
    st = R.make_state(ph, ctrl, _NO_DIAG, pos=pos, vel=vel)
    ts, vs = [], []
    missed = 0
    last = 0
    max_samples = max_samples or int(50 * per_flight * (n_bounces + 10))
    k = 0
    while len(ts) < n_bounces and k < max_samples:
        R.advance_samples(st, 1)
        k += 1
        c = int(st.C[E.C_PLATE])
        if c == last + 1:
            ts.append(float(st.tp[0]))
            vs.append(float(st.vel[0, 2]))
        elif c > last + 1:
            missed += c - last
            break
        last = c
    if st.C[E.C_WALL] or st.C[E.C_GUARD_STICK] or st.C[E.C_PLATE_FIX]:
        raise RuntimeError(f"single-ball run hit a wall or a guard: C = {st.C.tolist()}")
    if health is not None:
        health["snap_max"], health["n_cap"] = engine_plate_health(st)
        health["t_end"] = float(st.now + st.t_offset)
    return np.array(ts), np.array(vs), missed


def exact_impacts(z0, v0, r_p, a, f, g, n_bounces, dps=50, steps_per_period=4000):
    """Impacts of the exact dynamics (free flight, elastic sine plate) to ``dps`` digits.

    Each next contact is bracketed on a grid (``steps_per_period`` per plate period; F'' is
    bounded by M = g + a w^2, so a dip between grid points is shallower than M h^2/8) and refined
    by mpmath's bisection-Anderson solver. Returns (t, v_out, ambiguous): ``ambiguous[k]`` is True
    when a grid point before the bracket came within the dip bound of a contact (a possible
    grazing contact the grid could have stepped over), so later bounces are not trusted."""
    import mpmath as mp
    with mp.workdps(dps):
        w = 2 * mp.pi * mp.mpf(f)
        a_, g_, r_ = mp.mpf(a), mp.mpf(g), mp.mpf(r_p)
        t = mp.mpf(0)
        h = mp.mpf(z0) - r_                         # height of the ball's bottom
        u = mp.mpf(v0)
        ts, vs, amb = [], [], []
        hstep = 1.0 / (f * (steps_per_period + math.sqrt(2.0) - 1.0))   # incommensurate with the period
        M = g + a * (2 * math.pi * f) ** 2
        dip = M * hstep ** 2 / 8.0
        wf, af, gf = 2 * math.pi * f, a, g
        for _ in range(n_bounces):
            tf, hf, uf = float(t), float(h), float(u)

            def F(d):
                return h + u * d - g_ * d ** 2 / 2 - a_ * mp.sin(w * (t + d))

            def Fgrid(d):
                return hf + uf * d - 0.5 * gf * d * d - af * np.sin(wf * (tf + d))

            def hidden_root(d_lo, f_lo, d_hi, f_hi):
                """Could F dip below 0 between two positive grid values? Resolve on a finer grid."""
                if min(f_lo, f_hi) >= dip:
                    return False
                sub = np.linspace(d_lo, d_hi, 1001)
                fs = Fgrid(sub)
                inner = (fs[1:-1] <= fs[:-2]) & (fs[1:-1] <= fs[2:])     # interior local minima
                return bool(np.any(fs[1:-1][inner] <= M * (sub[1] - sub[0]) ** 2 / 8.0))

            # grid search in double precision for the first + -> - sign change
            d0, f0 = 0.0, hf - af * math.sin(wf * tf)
            found = None
            ambiguous = False
            chunk = 4 * steps_per_period
            while found is None:
                d = d0 + hstep * np.arange(1, chunk + 1)
                Fd = Fgrid(d)
                neg = np.nonzero(Fd <= 0.0)[0]
                j = int(neg[0]) if neg.size else d.size
                dd = np.concatenate([[d0], d[:j]])
                ff = np.concatenate([[f0], Fd[:j]])
                for i in np.nonzero(np.minimum(ff[:-1], ff[1:]) < dip)[0]:
                    if i == 0 and d0 == 0.0:
                        continue                 # the take-off contact itself (F(0) = 0)
                    ambiguous |= hidden_root(dd[i], ff[i], dd[i + 1], ff[i + 1])
                if neg.size:
                    found = (float(dd[-1]), float(d[j]))
                else:
                    d0, f0 = float(d[-1]), float(Fd[-1])
            lo, hi = found
            lo_m, hi_m = mp.mpf(lo), mp.mpf(hi)
            if lo == 0.0:
                lo_m = mp.mpf(hstep) * mp.mpf("1e-6")   # just after the last contact (F(0) = 0)
                if F(lo_m) <= 0:
                    ambiguous = True
            if F(lo_m) > 0 and F(hi_m) < 0:
                d = mp.findroot(F, (lo_m, hi_m), solver="anderson")
            else:                                # double rounding put the bracket on the root
                d = mp.findroot(F, (lo_m + hi_m) / 2)
            t = t + d
            u_in = u - g_ * d
            V = a_ * w * mp.cos(w * t)
            u = 2 * V - u_in
            h = a_ * mp.sin(w * t)
            ts.append(t)
            vs.append(u)
            amb.append(ambiguous)
        return np.array([float(x) for x in ts]), np.array([float(x) for x in vs]), np.array(amb)


def plate_fixed_point(f=10.0, g=9.81, Gamma=0.5, r_p=1e-3, n_bounces=1000, L=1.0):
    """Engine started on the period-1 orbit: its impact times/velocities minus the exact ones."""
    a, t_star, v_out, trace = plate_period1(f, g, Gamma)
    # start at the top of the orbit, half a flight before the impact at t*: z = r + a + v^2/(2g)
    t_top = t_star - 0.5 / f            # < 0; start at t = 0 instead: the ball's state then
    s = -t_top                          # time since the top of the flight, at t = 0
    z_top = r_p + a + v_out ** 2 / (2 * g)
    z0 = z_top - 0.5 * g * s * s
    v0 = -g * s
    h = {}
    t, v, missed = engine_impacts(z0, v0, r_p, a, f, g, n_bounces, L=L, health=h)
    k = np.arange(t.size)
    t_ex = t_star + k / f
    return dict(Gamma=Gamma, a=a, f=f, t=t, v=v, t_exact=t_ex, v_exact=np.full(t.size, v_out), trace=trace,
                dt=t - t_ex, dv=v / v_out - 1.0, missed=missed, snap_max=h["snap_max"], n_cap=h["n_cap"],
                z_scale=_plate_scale(z_top, a, f, h["t_end"]))


def _plate_scale(z_top, a, f, t_end):
    """Largest term of the contact height: the flight's height, or the plate's a w t (the phase
    w t is rounded relative to its size, so sin(w t) carries eps w t)."""
    return max(abs(z_top) + a, a * 2.0 * math.pi * f * t_end)


def plate_compare(z0, v0, f=10.0, g=9.81, Gamma=3.0, r_p=1e-3, n_bounces=40, L=1.0, dps=50, rel_shadow=1e-15):
    """Engine vs exact impact map from the same start, plus an exact 'shadow' orbit started
    ``rel_shadow`` (relative) higher: its divergence is what round-off of that size becomes."""
    w = 2 * math.pi * f
    a = Gamma * g / w ** 2
    h = {}
    t_e, v_e, missed = engine_impacts(z0, v0, r_p, a, f, g, n_bounces, L=L, health=h)
    t_x, v_x, amb = exact_impacts(z0, v0, r_p, a, f, g, n_bounces, dps=dps)
    t_s, v_s, amb_s = exact_impacts(z0 * (1 + rel_shadow), v0, r_p, a, f, g, n_bounces, dps=dps)
    n = min(t_e.size, t_x.size)
    return dict(Gamma=Gamma, a=a, f=f, t_engine=t_e[:n], v_engine=v_e[:n], t_exact=t_x[:n], v_exact=v_x[:n],
                ambiguous=(amb[:n] | amb_s[:n]), err_t=np.abs(t_e[:n] - t_x[:n]), err_v=np.abs(v_e[:n] - v_x[:n]),
                shadow_t=np.abs(t_s[:n] - t_x[:n]), shadow_v=np.abs(v_s[:n] - v_x[:n]), missed=missed,
                snap_max=h["snap_max"], n_cap=h["n_cap"],
                z_scale=_plate_scale(max(z0 + max(v0, 0.0) ** 2 / (2 * g),
                                         r_p + float(np.max(v_e ** 2, initial=0.0)) / (2 * g)), a, f, h["t_end"]))


def plate_compare_checks(r, label, tol_t, factor, floor_t):
    """Engine agrees with the exact map while an orbit 1e-15 away does: err_t <= factor*shadow + floor
    at every bounce before the shadow (or the engine) diverges by tol_t."""
    def first(mask):
        return int(np.argmax(mask)) if np.any(mask) else int(mask.size)

    bad = np.cumsum(r["ambiguous"]).astype(bool)
    lim = factor * r["shadow_t"] + floor_t
    horizon = first((lim > tol_t) | bad)         # bounces over which the bound is informative
    agree = first(r["err_t"] > tol_t)
    ratio = float(np.max(r["err_t"][:horizon] / lim[:horizon])) if horizon else math.nan
    return [
        check(f"plate {label}: max engine impact-time error / ({factor:g} x shadow + {floor_t:g} s)", ratio, 1.0,
              op="<=", note=f"Gamma = {r['Gamma']:g}; over the first {horizon} bounces (bound below {tol_t:g} s)"),
        check(f"plate {label}: bounces the engine agrees with the exact map to {tol_t:g} s", agree, horizon, op=">=",
              unit="count", note=f"of {r['err_t'].size}; exact orbit 1e-15 away: {first(r['shadow_t'] > tol_t)}"),
    ]


def growth_factor(err, lo=1e-14, hi=1e-8):
    """Mean factor by which ``err`` grows per bounce while lo < err < hi (exp of a log-linear fit)."""
    err = np.asarray(err, dtype=float)
    k = np.nonzero((err > lo) & (err < hi))[0]
    if k.size < 3:
        return math.nan
    return float(math.exp(np.polyfit(k, np.log(err[k]), 1)[0]))


def hyperbolic_eigenvalue(Gamma):
    """|lambda| of the elastic period-1 orbit's Jacobian (trace 2 - 4 Gamma), Gamma > 1."""
    b = 2.0 * Gamma - 1.0
    return b + math.sqrt(b * b - 1.0)


def scene_plate(cfg):
    import xarray as xr
    f, g, r_p, L = float(cfg["f"]), float(cfg["g"]), float(cfg["r_p"]), float(cfg["L"])
    fp = plate_fixed_point(f=f, g=g, Gamma=float(cfg["Gamma_stable"]), r_p=r_p,
                           n_bounces=int(cfg["n_bounces_stable"]), L=L)
    checks = [
        check("plate period-1 (elliptic): max |t_k - t*_k| [s]", float(np.max(np.abs(fp["dt"]))),
              float(cfg["tol_fixed"]), op="<=", unit="s",
              note=f"Gamma = {fp['Gamma']:g}, trace {fp['trace']:g}, {fp['t'].size} bounces"),
        check("plate period-1 (elliptic): max |v_k/v* - 1|", float(np.max(np.abs(fp["dv"]))), float(cfg["tol_fixed"]),
              op="<=", note="v* = g/(2f)"),
        check("plate period-1 (elliptic): bounces recorded", fp["t"].size, int(cfg["n_bounces_stable"]), op=">=",
              unit="count"),
    ]
    checks += plate_contact_checks("plate period-1 (elliptic)", fp["snap_max"], fp["n_cap"], fp["z_scale"])
    cmp_runs = []
    # the unstable period-1 orbit (hyperbolic) and a generic chaotic start
    Gu = float(cfg["Gamma_unstable"])
    a_u, t_star, v_out, _ = plate_period1(f, g, Gu)
    s = 0.5 / f - t_star
    z_top = r_p + a_u + v_out ** 2 / (2 * g)
    starts = [("period-1 (hyperbolic)", Gu, z_top - 0.5 * g * s * s, -g * s)]
    for Gc in cfg["Gamma_chaotic"]:
        starts.append((f"chaotic Gamma={float(Gc):g}", float(Gc), r_p + float(cfg["h0_chaotic"]), 0.0))
    for label, G, z0, v0 in starts:
        r = plate_compare(z0, v0, f=f, g=g, Gamma=G, r_p=r_p, n_bounces=int(cfg["n_bounces_compare"]), L=L,
                          dps=int(cfg["dps"]))
        r["label"] = label
        cmp_runs.append(r)
        checks += plate_compare_checks(r, label, float(cfg["tol_t"]), float(cfg["shadow_factor"]),
                                       float(cfg["floor_t"]))
        checks += plate_contact_checks(f"plate {label}", r["snap_max"], r["n_cap"], r["z_scale"])
        if label.startswith("period-1"):
            lam = hyperbolic_eigenvalue(G)
            lam_md = growth_factor(r["err_t"])
            checks.append(check(f"plate {label}: error growth per bounce / |lambda| - 1", lam_md / lam - 1,
                                float(cfg["tol_growth"]), measured=lam_md, reference=lam,
                                note="lambda = 2 Gamma - 1 + sqrt((2 Gamma - 1)^2 - 1) of the linearised map; "
                                     "fit where 1e-14 s < error < 1e-8 s"))
    nb = max(r["err_t"].size for r in cmp_runs)
    ds = xr.Dataset(coords={"bounce_stable": np.arange(fp["t"].size), "case": [r["label"] for r in cmp_runs],
                            "bounce": np.arange(nb)})
    ds["fp_dt"] = ("bounce_stable", fp["dt"])
    ds["fp_dv"] = ("bounce_stable", fp["dv"])
    ds["fp_t"] = ("bounce_stable", fp["t"])
    ds["fp_v"] = ("bounce_stable", fp["v"])

    def pad(x):
        return np.concatenate([x, np.full(nb - x.size, np.nan)])

    for k in ("t_engine", "t_exact", "v_engine", "v_exact", "err_t", "err_v", "shadow_t", "shadow_v"):
        ds[k] = (("case", "bounce"), np.stack([pad(np.asarray(r[k], dtype=float)) for r in cmp_runs]))
    ds["ambiguous"] = (("case", "bounce"), np.stack([pad(r["ambiguous"].astype(float)) for r in cmp_runs]))
    ds["Gamma"] = ("case", np.array([r["Gamma"] for r in cmp_runs]))
    units = {"fp_dt": "s", "fp_dv": "1", "fp_t": "s", "fp_v": "m s-1", "t_engine": "s", "t_exact": "s",
             "v_engine": "m s-1", "v_exact": "m s-1", "err_t": "s", "err_v": "m s-1", "shadow_t": "s",
             "shadow_v": "m s-1", "ambiguous": "1", "Gamma": "1"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    ds.attrs.update(f=f, g=g, r_p=r_p, L=L, Gamma_stable=fp["Gamma"], a_stable=fp["a"], v_star=fp["v_exact"][0])
    return xr.merge([ds, checks_dataset(checks)])


# ============================================================================================
# speed on the standard system
# ============================================================================================
def scene_speed(cfg, periodic_bench):
    """Collisions per CPU second of the elastic periodic gas (``periodic_bench`` is
    scripts/bench_engine.py's ``periodic(N, phi, repeats, n_coll_target)``)."""
    import xarray as xr
    phis = [float(p) for p in cfg["phi"]]
    rows = [periodic_bench(int(cfg["N"]), p, int(cfg["repeats"]), float(cfg["n_coll"])) for p in phis]
    ds = xr.Dataset(coords={"phi": phis})
    ds["collisions_per_s"] = ("phi", np.array([r["collisions_per_s"] for r in rows]))
    ds["events_per_s"] = ("phi", np.array([r["events_per_s"] for r in rows]))
    ds["us_per_collision"] = ("phi", np.array([r["us_per_collision"] for r in rows]))
    ds["collisions_per_s"].attrs["units"] = ds["events_per_s"].attrs["units"] = "s-1"
    ds["us_per_collision"].attrs["units"] = "us"
    ref = float(cfg.get("reference_collisions_per_s", 3.7e5))
    ds.attrs.update(N=int(cfg["N"]), repeats=int(cfg["repeats"]), n_coll=float(cfg["n_coll"]),
                    reference_collisions_per_s=ref,
                    reference_note="best C event-driven code on this kind of machine (issue 8)")
    return ds


SCENES = {"elastic": scene_elastic, "haff": scene_haff, "gravity": scene_gravity, "plate": scene_plate}


# ============================================================================================
# report: table and figure
# ============================================================================================
def _fmt(x):
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if x == int(x) and abs(x) < 1e7:
        return f"{int(x)}"
    return f"{x:.3g}"


def validation_markdown(datasets: dict, speed=None) -> str:
    """VALIDATION.md from the stored checks of every scene (and the speed dataset)."""
    lines = ["# Engine validation against exact hard-sphere results", "",
             "Generated by `scripts/plot_validation.py` from `results/validation/*.nc` "
             "(rule `validation_report`); do not edit by hand.", "",
             "A check passes if |value| <= tolerance (`abs<=`), value <= tolerance (`<=`) or "
             "value >= tolerance (`>=`); `info` rows are reported, not judged. `err` is the statistical standard error of the value where one "
             "exists. Reduced units (sigma = m = T0 = 1) for the periodic scenes, SI otherwise.", ""]
    count = {"pass": 0, "FAIL": 0, "inconclusive": 0, "info": 0}
    for scene, ds in datasets.items():
        lines += [f"## {scene}", "", "| check | value | err | op | tolerance | measured | reference | result | note |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for c in read_checks(ds):
            result = status(c)
            count[result] += 1
            tol = "-" if result == "info" else _fmt(c["tolerance"])
            result = {"FAIL": "**FAIL**", "inconclusive": "inconclusive (err > tol/3)"}.get(result, result)
            lines.append(f"| {c['name']} | {_fmt(c['value'])} | {_fmt(c['err'])} | `{c['op']}` | {tol} | "
                         f"{_fmt(c['measured'])} | {_fmt(c['reference'])} | {result} | {c['note']} |")
        lines.append("")
    n_judged = count["pass"] + count["FAIL"] + count["inconclusive"]
    lines.insert(6, f"**{count['pass']} of {n_judged} checks pass, {count['FAIL']} fail, "
                    f"{count['inconclusive']} inconclusive** (statistical error above a third of the "
                    f"tolerance; more statistics needed); {count['info']} rows for information.")
    lines.insert(7, "")
    lines += ["## Notes on the references", "",
              "* Carnahan-Starling (CS) is itself an approximation: at phi = 0.3 its Z = 3.974 lies ~0.1-0.5 % "
              "below the simulated hard-sphere value, and Enskog's rate uses the same CS contact value chi. "
              "For equilibrium elastic spheres omega = 4 sqrt(pi) n sigma^2 g(sigma) sqrt(T) and "
              "Z = 1 + 4 phi g(sigma) hold exactly, so both checks measure the contact value against CS.",
              "* Finite N: T = 2K/(3N); fixed total momentum raises the mean relative speed by ~1/(2N).",
              "* Haff's law assumes a Maxwellian; the Sonine coefficient a2 of the homogeneous cooling state "
              "(van Noije & Ernst 1998) changes the cooling rate by 3 a2/16 (quoted per e_p in the table).",
              "* The barometric law is the dilute limit; the CS local-density version includes excluded volume.",
              "* Plate: the 'shadow' is an exact (50-digit) orbit started 1e-15 (relative) above the engine's start; "
              "its divergence is what round-off of that size becomes under the dynamics.", ""]
    if speed is not None:
        ref = float(speed.attrs.get("reference_collisions_per_s", 3.7e5))
        lines += ["## Speed on the standard system", "",
                  f"Elastic periodic gas, N = {int(speed.attrs['N'])}, median of {int(speed.attrs['repeats'])} "
                  f"repeats of ~{speed.attrs['n_coll']:.2g} collisions each, CPU time of the event loop (JIT excluded).",
                  "", "| phi | collisions / s | us / collision | vs. 3.7e5 coll/s (best C code, issue 8) |",
                  "|---|---|---|---|"]
        for i, phi in enumerate(speed["phi"].values):
            c = float(speed["collisions_per_s"].values[i])
            lines.append(f"| {phi:g} | {c:.3g} | {float(speed['us_per_collision'].values[i]):.3g} | {c / ref:.2f} x |")
        lines.append("")
    return "\n".join(lines) + "\n"


def plot_validation(datasets: dict):
    """One panel per scene: measured quantity against the exact curve."""
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(2, 2, figsize=(11, 8.5))
    # (a) elastic gas
    ax = axs[0, 0]
    if "elastic" in datasets:
        d = datasets["elastic"]
        p = np.linspace(1e-3, max(0.32, float(d.phi.max()) + 0.02), 200)
        ax.plot(p, z_cs(p), "k-", label="Z, Carnahan-Starling")
        ax.plot(p, enskog_rate(p) / number_density(p), "k--", label=r"$\omega_E/n$, Enskog-CS")
        ax.errorbar(d.phi, d.Z, yerr=d.Z_err, fmt="o", color="C0", label="Z from collision virial (MD)")
        n = number_density(d.phi.values)
        ax.errorbar(d.phi, d.rate / n, yerr=d.rate_rel_err * d.rate / n, fmt="s", color="C1",
                    label=r"collision rate / n (MD)")
        ax.set_xlabel(r"solid fraction $\phi$")
        ax.set_ylabel(r"$Z$,  $\omega/n$  (reduced units)")
        ax.set_title("(a) elastic periodic gas")
        ins = ax.inset_axes([0.09, 0.5, 0.36, 0.33])
        v = d.v.values
        ins.semilogy(v, d.v_pdf, ".", color="C2", ms=3)
        ins.semilogy(v, np.exp(-v ** 2 / 2) / math.sqrt(2 * math.pi), "k-", lw=0.8)
        ins.set_ylim(1e-6, 1)
        ins.set_xlabel(r"$v_i/\sqrt{T}$", fontsize=7)
        ins.tick_params(labelsize=6)
        ins.set_title(f"MB, phi = {float(d.phi[-1]):g}", fontsize=7)
        ax.legend(fontsize=7, loc="center right")
    # (b) Haff
    ax = axs[0, 1]
    if "haff" in datasets:
        d = datasets["haff"]
        for i, e in enumerate(d.e_p.values):
            t0 = float(d.t0[i])
            x = d.t.values[i] / t0
            ax.loglog(1 + x, d.T.values[i].mean(axis=0), ".", ms=3, color=f"C{i}", label=f"MD, $e_p$ = {e:g}")
        xx = np.logspace(0, math.log10(float((1 + d.t / d.t0).max())), 100)
        ax.loglog(xx, 1 / xx ** 2, "k-", lw=1, label=r"Haff: $(1 + t/t_0)^{-2}$")
        ax.set_xlabel(r"$1 + t/t_0$")
        ax.set_ylabel(r"$T/T_0$")
        ax.set_title(f"(b) homogeneous cooling, N = {d.attrs['N']}, phi = {d.attrs['phi']:g}, "
                     f"{d.attrs['n_runs']} runs each")
        ins = ax.inset_axes([0.12, 0.1, 0.42, 0.3])
        for i, e in enumerate(d.e_p.values):
            x = d.t.values[i] / float(d.t0[i])
            y, ye = 100 * d.dev_t.values[i], 100 * d.dev_t_err.values[i]
            ins.plot(x, y, "-", color=f"C{i}", lw=0.8)
            ins.fill_between(x, y - ye, y + ye, color=f"C{i}", alpha=0.25, lw=0)
        ins.axhline(0, color="k", lw=0.5)
        ins.set_xlabel(r"$t/t_0$", fontsize=7)
        ins.set_ylabel("dev. from Haff [%]", fontsize=7)
        ins.tick_params(labelsize=6)
        ax.legend(fontsize=7, loc="upper right")
    # (c) gravity
    ax = axs[1, 0]
    if "gravity" in datasets:
        d = datasets["gravity"]
        ok = d.valid.values.astype(bool)
        z = d.z.values[ok] * 100
        ax.semilogy(z, d.n.values[ok] / d.n.values[ok].max(), "o", ms=3, color="k", label="n(z)/n_max (MD)")
        ax.semilogy(z, d.n_barometric.values[ok] / d.n.values[ok].max(), "k-", lw=1,
                    label=r"barometric $e^{-gz/T}$")
        ax.set_xlabel("z [cm]")
        ax.set_ylabel("n / n_max")
        ax2 = ax.twinx()
        Tm = d.attrs["T_mean"]
        for c, col in zip("xyz", ("C0", "C1", "C3")):
            ax2.errorbar(z, d[f"T_{c}"].values[ok] / Tm, yerr=d[f"T_{c}_err"].values[ok] / Tm, fmt=".", ms=3,
                         color=col, label=f"$T_{c}(z)/T$")
        ax2.axhline(1, color="grey", lw=0.8)
        ax2.set_ylim(0.8, 1.2)
        ax2.set_ylabel(r"$T_i(z)/\bar T$")
        ax2.legend(fontsize=7, loc="upper right")
        drift = float(np.max(np.abs(d.etot_rel)))
        ax.set_title(f"(c) elastic gas on a static bottom: max |dE/E| = {drift:.1e}")
        ax.legend(fontsize=7, loc="lower left")
    # (d) plate
    ax = axs[1, 1]
    if "plate" in datasets:
        d = datasets["plate"]
        k = d.bounce_stable.values
        ax.semilogy(k, np.maximum(np.abs(d.fp_dt.values), 1e-17), ",", color="k",
                    label=fr"period-1, $\Gamma$ = {d.attrs['Gamma_stable']:g}: $|t_k - t^*_k|$")
        for i, case in enumerate(d.case.values):
            b = d.bounce.values
            ax.semilogy(b, np.maximum(d.err_t.values[i], 1e-17), "o-", ms=3, lw=0.8, color=f"C{i}",
                        label=f"{case}: |engine - exact|")
            ax.semilogy(b, np.maximum(d.shadow_t.values[i], 1e-17), ":", lw=1, color=f"C{i}",
                        label="exact orbit started 1e-15 away")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlabel("bounce k")
        ax.set_ylabel("impact-time difference [s]")
        ax.set_ylim(1e-17, 1)
        ax.set_title("(d) one ball on a sine plate vs the exact impact map")
        ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    return fig
