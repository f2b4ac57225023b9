"""The data behind each figure, and the matplotlib drawing of it.

Each ``figN_data(...)`` takes opened scene/theory datasets and returns an ``xarray.Dataset`` of
exactly the plotted series (written as a sidecar netCDF next to the figure and tested);
``plot_figN(data, pdf, png)`` draws it. No snakemake import; the scripts ``plot_figN.py`` are thin.
"""
from __future__ import annotations

import math

import numpy as np

from .io import annotate, provenance, write_netcdf

T_UNITS = "m2 s-2"


# --------------------------------------------------------------------------- helpers
def open_all(paths):
    import xarray as xr
    out = []
    for p in paths:
        with xr.open_dataset(p) as ds:
            out.append(ds.load())
    return out


def squeeze_theory(th, keep=()):
    """Drop the theory grid's singleton dims (all but ``keep``)."""
    return th.squeeze([d for d in th.dims if th.sizes[d] == 1 and d not in keep])


def theory_at(th, **sel):
    """Theory dataset at the nearest grid values ``sel`` (dims not named and singleton squeezed)."""
    sel = {k: v for k, v in sel.items() if k in th.dims}
    return squeeze_theory(th.sel(sel, method="nearest") if sel else th)


def _theta_asymptote(e_p):
    return 1.0 - 2.5 * (1.0 - np.asarray(e_p, dtype=float))  # eq. (11a)


def finish(ds, fig: str, units: dict | None = None):
    for k, u in (units or {}).items():
        if k in ds.variables:
            ds[k].attrs["units"] = u
    ds = annotate(ds)
    for name in ds.variables:
        ds[name].attrs.setdefault("units", "1")
    ds.attrs.update({"figure": fig, **provenance()})
    return ds


def save(ds, pdf, png, data_path, plot):
    import matplotlib
    matplotlib.use("Agg")
    write_netcdf(ds, data_path)
    fig = plot(ds)
    fig.savefig(pdf)
    fig.savefig(png, dpi=150)
    import matplotlib.pyplot as plt
    plt.close(fig)


def valid_bins(run, min_count_frac, max_rel_err):
    """Profile bins that carry meaning: enough density and a T_z error below ``max_rel_err``."""
    n = run["n"]
    ok = n >= min_count_frac * n.max()
    rel = run["T_z_err"] / run["T_z"]
    return ok & (rel <= max_rel_err) & np.isfinite(run["T_z"])


# --------------------------------------------------------------------------- Fig. 1
def fig1_data(scenes, theories, min_count_frac=1e-3, max_rel_err=0.1):
    """T_i(z) and T_i_down(z) of fig1a and fig1b, masked to meaningful bins, + theory levels."""
    import xarray as xr

    panels = []
    for sc, th in zip(scenes, theories):
        keep = [v for v in ("n", "T_x", "T_y", "T_z", "T_x_down", "T_y_down", "T_z_down") if v in sc]
        keep += [v + "_err" for v in keep if v + "_err" in sc]
        d = sc[keep].squeeze(drop=True)
        mask = valid_bins(d, min_count_frac, max_rel_err)
        for v in keep:
            if v != "n" and v != "n_err":
                d[v] = d[v].where(mask)
        d["valid"] = mask
        t = squeeze_theory(th)
        d["theory_T_xy"] = float(t["T_xy"])
        d["theory_T_z"] = float(t["T_z"])
        d["theta_md"] = float(sc["theta"].squeeze())
        d["theta_md_err"] = float(sc["theta_err"].squeeze())
        d["z_max_valid"] = float(d["z"].where(mask).max())
        panels.append(d)
    out = xr.concat(panels, dim="panel", join="outer").assign_coords(panel=["a", "b"][: len(panels)])
    return finish(out, "fig1", {"theory_T_xy": T_UNITS, "theory_T_z": T_UNITS, "z_max_valid": "m"})


def plot_fig1(d):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, d.sizes["panel"], figsize=(7.0, 3.2), sharey=False)
    axes = np.atleast_1d(axes)
    colours = {"T_x": "tab:red", "T_y": "tab:blue", "T_z": "k"}
    for ax, p in zip(axes, d["panel"].values):
        e = d.sel(panel=p)
        z = e["z"].values * 1e3
        for v, c in colours.items():
            y, err = e[v].values, e[v + "_err"].values
            ax.plot(z, y, "-", color=c, label=f"${v}$")
            ax.fill_between(z, y - err, y + err, color=c, alpha=0.25, lw=0)
            if v + "_down" in e:
                ax.plot(z, e[v + "_down"].values, "--", color=c, lw=1)
        ax.axhline(float(e["theory_T_xy"]), color="0.5", lw=0.8, ls=":")
        ax.axhline(float(e["theory_T_z"]), color="0.5", lw=0.8, ls=":")
        zmax = float(e["z_max_valid"]) * 1e3
        if math.isfinite(zmax):
            ax.set_xlim(0, zmax)
        ax.set_xlabel("z [mm]")
        ax.set_ylabel(r"$T_i$ [m$^2$/s$^2$]")
        ax.set_title(f"({p})  $\\theta$ = {float(e['theta_md']):.3f}", fontsize=9)
    axes[0].legend(fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- Fig. 2
def _gauss(v, A, mu, s):
    return A * np.exp(-0.5 * ((v - mu) / s) ** 2) / (math.sqrt(2 * math.pi) * s)


def fit_gaussian(v, p):
    """Least-squares Gaussian (area, mean, width) of a density histogram; also its moments."""
    from scipy.optimize import curve_fit
    dv = float(v[1] - v[0])
    m0 = float(np.sum(p) * dv)
    mu = float(np.sum(v * p) * dv / m0)
    m2 = float(np.sum((v - mu) ** 2 * p) * dv / m0)
    m4 = float(np.sum((v - mu) ** 4 * p) * dv / m0)
    popt, pcov = curve_fit(_gauss, v, p, p0=(m0, mu, math.sqrt(m2)))
    return {"area": popt[0], "mean": popt[1], "width": abs(popt[2]),
            "width_err": float(np.sqrt(np.diag(pcov))[2]), "var": m2, "kurtosis": m4 / m2 ** 2}


def layer_temperature(sc, v, lo, hi):
    """Density-weighted T_v over the profile bins with centres in [lo, hi)."""
    sel = (sc["z"] >= lo) & (sc["z"] < hi)
    n = sc["n"].where(sel, 0.0).fillna(0.0)
    return float((n * sc[v].fillna(0.0)).sum() / n.sum())


def fig2_data(scene, theory):
    sc = scene.squeeze(drop=True)
    lo, hi = float(sc["diag_hist_z_lo"]), float(sc["diag_hist_z_hi"])
    out = sc[["hist_v_x", "hist_v_y", "hist_v_z"]].copy()
    v = sc["v"].values
    for c in ("x", "y", "z"):
        p = sc[f"hist_v_{c}"].values
        fit = fit_gaussian(v, p)
        out[f"fit_v_{c}"] = ("v", _gauss(v, fit["area"], fit["mean"], fit["width"]))
        out[f"width2_{c}"] = fit["width"] ** 2
        out[f"width2_{c}_err"] = 2 * fit["width"] * fit["width_err"]
        out[f"var_{c}"] = fit["var"]
        out[f"kurtosis_{c}"] = fit["kurtosis"]
        out[f"mean_{c}"] = fit["mean"]
        if "T_x" in sc:
            out[f"T_layer_{c}"] = layer_temperature(sc, f"T_{c}", lo, hi)
    t = squeeze_theory(theory)
    out["theory_T_xy"], out["theory_T_z"] = float(t["T_xy"]), float(t["T_z"])
    out.attrs.update({"hist_z_lo": lo, "hist_z_hi": hi})
    units = {f"{k}_{c}": T_UNITS for k in ("width2", "var", "T_layer") for c in "xyz"}
    units.update({f"width2_{c}_err": T_UNITS for c in "xyz"})
    units.update({f"fit_v_{c}": "s m-1" for c in "xyz"})
    units.update({f"mean_{c}": "m s-1" for c in "xyz"})
    units.update({"theory_T_xy": T_UNITS, "theory_T_z": T_UNITS})
    return finish(out, "fig2", units)


def plot_fig2(d):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4.5, 3.4))
    v = d["v"].values
    style = {"x": ("o", "tab:red", "full"), "y": ("s", "tab:blue", "full"), "z": ("o", "k", "none")}
    lines = []
    for c, (m, col, fill) in style.items():
        ax.plot(v, d[f"hist_v_{c}"], m, color=col, fillstyle=fill, ms=3, label=f"$v_{c}$")
        ax.plot(v, d[f"fit_v_{c}"], "-", color=col, lw=1)
        Tl = float(d[f"T_layer_{c}"]) if f"T_layer_{c}" in d else float("nan")
        lines.append(f"$v_{c}$: $s^2$={float(d[f'width2_{c}']):.3g}, $T_{c}$={Tl:.3g}, "
                     f"$\\kappa$={float(d[f'kurtosis_{c}']):.2f}")
    ax.set_yscale("log")
    ax.set_ylim(bottom=max(1e-4, float(d['hist_v_z'].where(d['hist_v_z'] > 0).min())))
    ax.set_xlabel("v [m/s]")
    ax.set_ylabel("P(v) [s/m]")
    ax.text(0.02, 0.02, "\n".join(lines), transform=ax.transAxes, fontsize=6, va="bottom")
    ax.legend(fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- Fig. 3
def fig3_data(scene, theory, inset=None, inset_theory=None):
    import xarray as xr
    sc = scene
    out = xr.Dataset()
    out["theta_md"] = sc["theta"].transpose("e_p", "N")
    out["theta_md_err"] = sc["theta_err"].transpose("e_p", "N")
    out["f_md"] = sc["f"].transpose("e_p", "N") if "f" in sc else np.nan
    out["T_z_md"] = sc["T_z_mean"].transpose("e_p", "N")
    th = squeeze_theory(theory, keep=("e_p",))
    if "N" in th.dims:
        th = th.isel(N=0)
    ep = th["e_p"].rename(e_p="e_p_theory").values
    out = out.assign_coords(e_p_theory=ep)
    out["theta_eq11"] = ("e_p_theory", th["theta_eq11"].values)
    out["theta_asymptote"] = ("e_p_theory", _theta_asymptote(ep))
    out["theta_eq11_at_md"] = ("e_p", np.interp(sc["e_p"].values, ep, th["theta_eq11"].values))
    if inset is not None:
        from .scenes import solid_fraction
        base_N, base_rp = int(inset.attrs["base_N"]), float(inset.attrs["base_r_p"])
        sig = solid_fraction(inset)
        for name, dim, fixed in (("vary_N", "N", {"r_p": base_rp}), ("vary_rp", "r_p", {"N": base_N})):
            s = inset.sel(fixed, method="nearest")
            ok = s["has_run"].values.astype(bool)
            coord = f"{name}_{dim}"
            out = out.assign_coords({coord: s[dim].values[ok]})
            out[f"{name}_sigma"] = (coord, sig.sel(fixed, method="nearest").values[ok])
            out[f"{name}_theta"] = (coord, s["theta"].values[ok])
            out[f"{name}_theta_err"] = (coord, s["theta_err"].values[ok])
        e_in = float(inset.attrs.get("base_e_p", 0.9))
        out["inset_theta_eq11"] = float(np.interp(e_in, ep, th["theta_eq11"].values))
    return finish(out, "fig3", {"f_md": "Hz", "T_z_md": T_UNITS, "vary_rp_r_p": "m"})


def plot_fig3(d):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    ax.plot(d["e_p_theory"], d["theta_eq11"], "k-", label="eq. (11)")
    ax.plot(d["e_p_theory"], d["theta_asymptote"], "k--", label="eq. (11a)")
    for N, m, c in zip(d["N"].values, ("*", "o", "^", "s"), ("tab:red", "tab:blue", "tab:green", "tab:orange")):
        s = d.sel(N=N)
        ax.errorbar(s["e_p"], s["theta_md"], yerr=s["theta_md_err"], fmt=m, color=c, ms=5, label=f"MD N={N}")
    ax.set_xlabel("$e_p$")
    ax.set_ylabel(r"$T_{xy}/T_z$")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, frameon=False, loc="lower right")
    if "vary_N_sigma" in d:
        ins = ax.inset_axes([0.12, 0.55, 0.38, 0.38])
        ins.errorbar(d["vary_N_sigma"], d["vary_N_theta"], yerr=d["vary_N_theta_err"], fmt="D",
                     mfc="none", color="tab:blue", ms=3, label="vary N")
        ins.errorbar(d["vary_rp_sigma"], d["vary_rp_theta"], yerr=d["vary_rp_theta_err"], fmt="s",
                     mfc="none", color="tab:red", ms=3, label="vary $r_p$")
        ins.axhline(float(d["inset_theta_eq11"]), color="k", lw=0.8)
        ins.set_xlabel(r"$\sigma$", fontsize=7)
        ins.set_ylabel(r"$\theta$", fontsize=7)
        ins.tick_params(labelsize=6)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- Fig. 4
def fig4_data(scene, theory):
    import xarray as xr
    sc = scene
    th = squeeze_theory(theory, keep=("N",))
    out = xr.Dataset()
    for v in ("T_xy_mean", "T_z_mean"):
        out[v.replace("_mean", "_md")] = sc[v]
        out[v.replace("_mean", "_md_err")] = sc[v + "_err"]
    Nt = th["N"].values
    out = out.assign_coords(N_theory=Nt)
    out["T_xy_theory"] = ("N_theory", th["T_xy"].values)
    out["T_z_theory"] = ("N_theory", th["T_z"].values)
    ok = np.isfinite(th["T_xy"].values)
    i = int(np.nanargmax(np.where(ok, th["T_xy"].values, -np.inf)))
    out["N_peak_theory"] = float(Nt[i])
    out["T_xy_peak_theory"] = float(th["T_xy"].values[i])
    j = int(np.nanargmax(sc["T_xy_mean"].values))
    out["N_peak_md"] = float(sc["N"].values[j])
    logN = np.log(Nt.astype(float))
    for v in ("T_xy", "T_z"):
        out[f"{v}_theory_at_md"] = ("N", np.interp(np.log(sc["N"].values.astype(float)), logN, th[v].values))
    names = ["T_xy_md", "T_xy_md_err", "T_z_md", "T_z_md_err", "T_xy_theory", "T_z_theory",
             "T_xy_peak_theory", "T_xy_theory_at_md", "T_z_theory_at_md"]
    if "T_z_kinetic" in th:      # the same model with eq. (13) times sqrt(2) (see theory.py)
        for v in ("T_xy", "T_z"):
            out[f"{v}_kinetic_theory"] = ("N_theory", th[f"{v}_kinetic"].values)
            out[f"{v}_kinetic_theory_at_md"] = ("N", np.interp(np.log(sc["N"].values.astype(float)), logN,
                                                               th[f"{v}_kinetic"].values))
            names += [f"{v}_kinetic_theory", f"{v}_kinetic_theory_at_md"]
    units = {k: T_UNITS for k in names}
    return finish(out, "fig4", units)


def plot_fig4(d):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4.5, 3.6))
    ax.plot(d["N_theory"], d["T_xy_theory"], "-", color="tab:blue", label=r"$T_{xy}$ theory")
    ax.plot(d["N_theory"], d["T_z_theory"], "-", color="tab:red", label=r"$T_z$ theory")
    if "T_z_kinetic_theory" in d:
        ax.plot(d["N_theory"], d["T_xy_kinetic_theory"], ":", color="tab:blue", lw=1)
        ax.plot(d["N_theory"], d["T_z_kinetic_theory"], ":", color="tab:red", lw=1,
                label=r"theory, eq. (13)$\times\sqrt{2}$")
    ax.errorbar(d["N"], d["T_xy_md"], yerr=d["T_xy_md_err"], fmt="o", color="tab:blue", ms=4, label=r"$T_{xy}$ MD")
    ax.errorbar(d["N"], d["T_z_md"], yerr=d["T_z_md_err"], fmt="s", color="tab:red", ms=4, label=r"$T_z$ MD")
    ax.axvline(float(d["N_peak_theory"]), color="tab:blue", lw=0.6, ls=":")
    ax.plot([float(d["N_peak_theory"])], [float(d["T_xy_peak_theory"])], "v", color="tab:blue", ms=6)
    ax.set_xlabel("N")
    ax.set_ylabel(r"$T$ [m$^2$/s$^2$]")
    ax.legend(fontsize=7, frameon=False, loc="upper right")
    ins = ax.inset_axes([0.45, 0.35, 0.3, 0.3])
    ins.loglog(d["N_theory"], d["T_xy_theory"], "-", color="tab:blue")
    ins.loglog(d["N_theory"], d["T_z_theory"], "-", color="tab:red")
    if "T_z_kinetic_theory" in d:
        ins.loglog(d["N_theory"], d["T_xy_kinetic_theory"], ":", color="tab:blue", lw=0.8)
        ins.loglog(d["N_theory"], d["T_z_kinetic_theory"], ":", color="tab:red", lw=0.8)
    ins.loglog(d["N"], d["T_xy_md"], "o", color="tab:blue", ms=2)
    ins.loglog(d["N"], d["T_z_md"], "s", color="tab:red", ms=2)
    ins.tick_params(labelsize=6)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- Fig. 5
FLUXES = ("Q_in", "Q_pp", "Q_w", "Q_z")


def flux_ratios(scene, fluxes_fn, dim):
    """Measured Q / theory Q at the run's measured (T_xy_mean, T_z_mean), along ``dim``.

    ``fluxes_fn(T_xy, T_z, **physics) -> {Q_in, Q_pp, Q_w, Q_z}`` is the theory's eqs. (8)-(13).
    The error combines the measured flux's error with the theory's sensitivity to the measured
    temperatures' errors (finite differences), in quadrature.
    """
    import xarray as xr
    st = scene.stack(point=list(scene["theta"].dims))
    rows = []
    phys_names = ("N", "r_p", "L", "e_p", "e_w", "f", "a", "g")
    for k in range(st.sizes["point"]):
        p = st.isel(point=k)
        if not bool(p["has_run"]):
            continue
        phys = {n: float(p[n]) for n in phys_names if n in p.variables}
        phys["N"] = int(phys["N"])
        phys["drive"] = str(scene.attrs.get("drive", "sine"))
        Txy, Tz = float(p["T_xy_mean"]), float(p["T_z_mean"])
        dTxy, dTz = float(p["T_xy_mean_err"]), float(p["T_z_mean_err"])
        q0 = fluxes_fn(Txy, Tz, **phys)
        qx = fluxes_fn(Txy + dTxy, Tz, **phys)
        qz = fluxes_fn(Txy, Tz + dTz, **phys)
        row = {"x": float(p[dim]), "N": phys["N"], "e_p": phys["e_p"]}
        for q in FLUXES:
            th = float(q0[q])
            meas, merr = float(p[q]), float(p[q + "_err"])
            if th == 0.0:
                row[q], row[q + "_err"] = (np.nan, np.nan)
                continue
            r = meas / th
            dth = math.hypot(float(qx[q]) - th, float(qz[q]) - th)
            row[q] = r
            row[q + "_err"] = abs(r) * math.hypot(merr / meas if meas else 0.0, dth / th)
        rows.append(row)
    return rows


def fig5_data(scenes, names, fluxes_fn):
    import xarray as xr
    out = xr.Dataset()
    for sc, name in zip(scenes, names):
        dim = "e_p" if "e_p" in sc["theta"].dims else "N"
        rows = flux_ratios(sc, fluxes_fn, dim)
        idx = f"{name}_point"
        out = out.assign_coords({idx: np.arange(len(rows))})
        out[f"{name}_x"] = (idx, [r["x"] for r in rows])
        out[f"{name}_x"].attrs["long_name"] = dim
        out[f"{name}_N"] = (idx, [r["N"] for r in rows])
        out[f"{name}_e_p"] = (idx, [r["e_p"] for r in rows])
        for q in FLUXES:
            out[f"{name}_{q}_ratio"] = (idx, [r[q] for r in rows])
            out[f"{name}_{q}_ratio_err"] = (idx, [r[q + "_err"] for r in rows])
    return finish(out, "fig5")


def plot_fig5(d):
    import matplotlib.pyplot as plt
    names = sorted({str(v).rsplit("_point", 1)[0] for v in d.coords if str(v).endswith("_point")})
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.2), squeeze=False)
    markers = {"Q_in": "o", "Q_pp": "s", "Q_w": "^", "Q_z": "D"}
    for ax, name in zip(axes[0], names):
        x = d[f"{name}_x"].values
        Ns = d[f"{name}_N"].values
        for q, m in markers.items():
            y, e = d[f"{name}_{q}_ratio"].values, d[f"{name}_{q}_ratio_err"].values
            if not np.isfinite(y).any():
                continue
            for N in np.unique(Ns) if d[f"{name}_x"].attrs.get("long_name") == "e_p" else [None]:
                sel = Ns == N if N is not None else np.ones_like(x, bool)
                lab = q if N is None else f"{q} N={N}"
                ax.errorbar(x[sel], y[sel], yerr=e[sel], fmt=m, ms=3, label=lab, mfc="none" if N == Ns.min() else None)
        ax.axhline(1.0, color="k", lw=0.8)
        xl = d[f"{name}_x"].attrs.get("long_name", "x")
        ax.set_xlabel("$e_p$" if xl == "e_p" else "N")
        if xl == "N":
            ax.set_xscale("log")
        ax.set_ylabel("measured / theory")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=5, frameon=False, ncol=2)
    fig.tight_layout()
    return fig


def scene_name(path) -> str:
    from pathlib import Path
    return Path(path).stem
