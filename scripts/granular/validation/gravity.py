"""The gravity scene: an elastic gas on a static bottom against the exact equilibrium profiles.

Elastic gas on a static elastic bottom in the box (e_p = e_w = 1, a = 0, g > 0).
Equilibrium: isothermal (T_x = T_y = T_z = T at all heights), density barometric
n ~ exp(-g z/T) in the dilute limit; with excluded volume (local-density approximation with
the CS equation of state) ln n + beta mu_ex(phi(z)) is linear in z with slope -g/T exactly,
where beta mu_ex = (8 phi - 9 phi^2 + 3 phi^3)/(1 - phi)^3. The run starts from anisotropic,
uniform (non-Maxwellian) velocities, so isotropy must be produced by the pair collisions.
Energy: the total (kinetic + potential) must not drift by more than 1e-10 relative.
"""
from __future__ import annotations

import math

import numpy as np

from .. import engine
from .. import stats
from ..params import Diagnostics, Physics, RunControl
from .common import check, checks_dataset
from .references import mu_ex_cs
from .significance import energy_drift, isotropy_test, layer_groups, log_slope, profile_test


def gravity_run(N=60, r_p=0.5e-3, L=3.0e-2, T0=0.3, g=9.81, anisotropy=2.0, t_warmup=60.0, n_coll=1.0e6,
                dt_sample=2e-3, dz=2.5e-3, z_max=0.2, n_batches=64, seed=7):
    """Run the elastic box; return the profiles (batch means) and the energy series."""
    from .. import run
    ph = Physics(N=N, r_p=r_p, L=L, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=g, boundary="box")
    diag = Diagnostics(profiles=True, dz=dz, z_min=0.0, z_max=z_max, hist=False, budget=False)
    ctrl = RunControl(dt_sample=dt_sample, seed=seed, T0=T0, t_c=0.0, v_stick=0.0, progress_s=0.0)
    rng = np.random.default_rng(seed)
    # uniform (non-Maxwellian), anisotropic: T_z = anisotropy * T_x = anisotropy * T_y
    Ti = np.array([1.0, 1.0, anisotropy]) * 3.0 * T0 / (2.0 + anisotropy)
    vel = rng.uniform(-1.0, 1.0, size=(N, 3)) * np.sqrt(3.0 * Ti)
    st = run.make_state(ph, ctrl, diag, T0=T0, vel=vel)
    e0 = float(0.5 * (st.vel ** 2).sum() + g * st.pos[:, 2].sum())
    etot = []
    n_w = max(1, int(round(t_warmup / dt_sample)))
    S, _, _, _ = run.advance_samples(st, n_w)
    etot.append(S[:, engine.S_ETOT].copy())
    run.rebase(st, ph)
    n_warm_coll = int(st.C[engine.C_PP] + st.C[engine.C_WALL] + st.C[engine.C_PLATE])
    # sampling: batches until n_coll collisions (warm-up included in the energy series)
    rate = n_warm_coll / (n_w * dt_sample)
    n_samp = max(n_batches, int(math.ceil(1.1 * (n_coll - n_warm_coll) / max(rate, 1e-300) / dt_sample)))
    spb = max(1, n_samp // n_batches)
    profs, S_all, cpu = [], [], 0.0
    for _ in range(n_batches):
        S, prof, _, c = run.advance_samples(st, spb)
        run.rebase(st, ph)
        cpu += c
        profs.append(prof.copy())
        S_all.append(S.copy())
        etot.append(S[:, engine.S_ETOT].copy())
    S = np.concatenate(S_all)
    pr = np.stack(profs)
    z = diag.z_min + (np.arange(diag.n_zbins) + 0.5) * diag.dz
    dens, dens_err = stats.batch_mean(pr[:, :, engine.PR_N] / (spb * L ** 2 * dz))
    T = {}
    for name, col in (("x", engine.PR_VX2), ("y", engine.PR_VY2), ("z", engine.PR_VZ2)):
        T[name] = stats.batch_ratio(pr[:, :, col], pr[:, :, engine.PR_N])
    Tmean = {c: (float(S[:, col].mean()), stats.blocking_error(S[:, col])[0])
             for c, col in (("x", engine.S_TX), ("y", engine.S_TY), ("z", engine.S_TZ))}
    etot = np.concatenate(etot)
    C = st.C
    return dict(ph=ph, z=z, n=dens, n_err=dens_err, T=T, Tmean=Tmean, counts=pr[:, :, engine.PR_N].sum(axis=0), prof=pr,
                etot=etot, e0=e0, n_coll=int(C[engine.C_PP] + C[engine.C_WALL] + C[engine.C_PLATE]),
                n_pp=int(C[engine.C_PP]),
                n_guard=int(C[engine.C_GUARD_TC] + C[engine.C_GUARD_STICK]), n_fix=int(C[engine.C_PLATE_FIX]), cpu=cpu,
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
    comps = [(engine.PR_VX2,), (engine.PR_VY2,), (engine.PR_VZ2,)]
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
