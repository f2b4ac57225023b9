"""The elastic scene: a periodic elastic gas against Maxwell-Boltzmann and Enskog-CS.

Elastic spheres in a periodic cube (g = 0) at solid fraction phi, reduced units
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
"""
from __future__ import annotations

import math

import numpy as np

from .. import engine
from .. import stats
from ..params import RunControl
from .common import NO_DIAG, check, checks_dataset, periodic_physics
from .references import chi_cs, enskog_rate, z_cs
from .significance import ks_normal


def elastic_gas(phi, N=2000, coll_per_particle=1000.0, warmup_per_particle=20.0, n_snapshots=20,
                seed=1, chi_ref=None):
    """Run one elastic periodic gas; return the measured rate, Z, KS statistics (a dict).

    ``chi_ref`` overrides the contact value of the references (tests: chi = 1 must be rejected)."""
    from .. import run
    ph = periodic_physics(N, phi)
    omega = float(enskog_rate(phi))
    dt = 1.0 / omega                              # ~one collision per particle per sample
    ctrl = RunControl(dt_sample=dt, seed=seed, T0=1.0, t_c=0.0, progress_s=0.0)
    st = run.make_state(ph, ctrl, NO_DIAG, T0=1.0)
    run.advance_samples(st, max(1, int(round(warmup_per_particle))))
    n_tot = max(n_snapshots, int(round(coll_per_particle)))
    per = max(1, n_tot // n_snapshots)
    S_parts, snaps, cpu = [], [], 0.0
    C0 = st.C.copy()
    for _ in range(n_snapshots):
        S, _, _, c = run.advance_samples(st, per)
        cpu += c
        S_parts.append(S.copy())
        snaps.append(st.vel.copy())              # g = 0: velocities are current between events
    S = np.concatenate(S_parts)
    t = S.shape[0] * dt
    T_series = (S[:, engine.S_TX] + S[:, engine.S_TY] + S[:, engine.S_TZ]) / 3.0
    T = float(T_series.mean())
    npp = S[:, engine.S_NPP]
    vir = S[:, engine.S_VIR]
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
                coll_per_s=float((dC[engine.C_PP]) / cpu) if cpu > 0 else math.nan,
                n_guard=int(dC[engine.C_GUARD_TC]))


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
