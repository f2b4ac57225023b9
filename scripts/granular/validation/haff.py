"""The haff scene: homogeneous cooling of an inelastic periodic gas against Haff's law.

Homogeneous cooling (periodic, inelastic e_p, no driving, TC guard off). Elastic
equilibration first (so the pair structure is the equilibrium one), then a fresh state with
e_p from the same positions and velocities, T0 = 1. Haff: T(t) = T0/(1 + t/t0)^2,
t0 = 6/[(1 - e_p^2) omega_E(0)]; per collision: T = T0 exp[-(1 - e_p^2) tau/3], tau = 2 N_pp/N
collisions per particle. Both assume a Maxwellian; the homogeneous cooling state has the
Sonine coefficient a2 = 16 (1-e)(1-2e^2)/[81 - 17e + 30 e^2 (1-e)] (van Noije & Ernst 1998,
d = 3), which changes the cooling rate by (1 + 3 a2/16) and the collision rate by
(1 - a2/16): -0.27 % and +0.09 % at e = 0.9 (see :func:`sonine_a2`), far below the 2 %
tolerance. The check is made only while the gas is homogeneous: the kinetic energy of the
coarse-grained flow field (4^3 cells) must stay below 3x its value for uncorrelated velocities.
"""
from __future__ import annotations

import math

import numpy as np

from .. import engine
from ..params import RunControl
from .common import NO_DIAG, check, checks_dataset, periodic_physics
from .references import enskog_rate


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


def haff_run(e_p, N=2000, phi=0.05, T_end=0.2, n_samples=200, warmup_per_particle=20.0, seed=1,
             flow_cells=4, n_flow=20):
    """Cool a homogeneous gas from T0 = 1 until Haff's law predicts T_end; per-sample series."""
    from .. import run
    ph_el = periodic_physics(N, phi, 1.0)
    omega0 = float(enskog_rate(phi))
    st = run.make_state(ph_el, RunControl(dt_sample=1.0 / omega0, seed=seed, T0=1.0, t_c=0.0), NO_DIAG, T0=1.0)
    run.advance_samples(st, max(1, int(round(warmup_per_particle))))      # equilibrium structure
    st.synchronise()
    pos = np.mod(st.pos.copy(), ph_el.L)
    vel = st.vel.copy()
    vel *= math.sqrt(3.0 * N / (vel ** 2).sum())     # T0 = 1 exactly (round-off only)
    t0 = 6.0 / ((1.0 - e_p ** 2) * omega0)
    t_end = t0 * (1.0 / math.sqrt(T_end) - 1.0)
    dt = t_end / n_samples
    ph = periodic_physics(N, phi, e_p)
    st = run.make_state(ph, RunControl(dt_sample=dt, seed=seed, t_c=0.0, progress_s=0.0), NO_DIAG,
                        pos=pos, vel=vel)
    S_parts, flow_t, flow = [], [0.0], [flow_energy_ratio(pos, vel, ph.L, flow_cells)]
    per = max(1, n_samples // n_flow)
    done = 0
    while done < n_samples:
        n = min(per, n_samples - done)
        S, _, _, _ = run.advance_samples(st, n)
        S_parts.append(S.copy())
        done += n
        st.synchronise()
        flow_t.append(done * dt)
        flow.append(flow_energy_ratio(st.pos, st.vel, ph.L, flow_cells))
    S = np.concatenate(S_parts)
    t = dt * np.arange(1, S.shape[0] + 1)
    T = (S[:, engine.S_TX] + S[:, engine.S_TY] + S[:, engine.S_TZ]) / 3.0
    tau = 2.0 * np.cumsum(S[:, engine.S_NPP]) / N
    return dict(e_p=e_p, t=t, T=T, tau=tau, omega0=omega0, t0=t0, flow_t=np.array(flow_t),
                flow=np.array(flow), n_guard=int(st.C[engine.C_GUARD_TC]), n_pp=int(st.C[engine.C_PP]))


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
