"""The data behind each figure, and the matplotlib drawing of it.

Each ``figN_data(...)`` takes opened scene/theory datasets and returns an ``xarray.Dataset`` of
exactly the plotted series (written as a sidecar netCDF next to the figure and tested);
``plot_figN(data, pdf, png)`` draws it. No snakemake import; the scripts ``plot_figN.py`` are thin.
"""
from __future__ import annotations

import math

import numpy as np

from .io import VARIABLES, annotate, provenance, write_netcdf
from .params import GRID_AXES, UNITS

T_UNITS = VARIABLES["T_z"][0]
PHYS_NUMBERS = tuple(k for k in GRID_AXES if k != "drive")   # the numeric physical parameters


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


def axis_limits(values, errors=None, max_err=math.inf, include=(), pad=0.05):
    """(lo, hi) covering value +- error of every point with error <= ``max_err`` (NaNs skipped) and
    the numbers in ``include``, widened by ``pad`` of the span on each side. Points with a larger
    error do not stretch the axis (they are clipped or drawn at the edge)."""
    v = np.ravel(np.asarray(values, dtype=float))
    e = np.zeros_like(v) if errors is None else np.nan_to_num(np.ravel(np.asarray(errors, dtype=float)))
    ok = np.isfinite(v) & (np.abs(e) <= max_err)
    pts = np.concatenate([v[ok] - np.abs(e[ok]), v[ok] + np.abs(e[ok]), np.asarray(include, dtype=float)])
    if pts.size == 0:
        return None
    lo, hi = float(pts.min()), float(pts.max())
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - pad * span, hi + pad * span


OFF_SCALE_MARKERS = (r"$\uparrow$", r"$\downarrow$")  # above, below the axis


def mark_off_scale(ax, x, y, lo, hi, color=None, ms=8):
    """Draw points whose value lies outside (lo, hi) as arrows at the axis edge; returns their count."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = 0
    for sel, edge, m in ((y > hi, hi, OFF_SCALE_MARKERS[0]), (y < lo, lo, OFF_SCALE_MARKERS[1])):
        sel = sel & np.isfinite(y)
        if sel.any():
            ax.plot(x[sel], np.full(sel.sum(), edge), ls="", marker=m, color=color, ms=ms, clip_on=False)
            n += int(sel.sum())
    return n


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
    return finish(out, "fig3", {"f_md": UNITS["f"], "T_z_md": T_UNITS, "vary_rp_r_p": UNITS["r_p"]})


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
    corr = variant_series(th, "corrected")
    if corr is not None:         # the corrected model (theory variants, granular.theory.CORRECTIONS)
        for v in ("T_xy", "T_z"):
            out[f"{v}_corrected_theory"] = ("N_theory", corr[v])
            out[f"{v}_corrected_theory_at_md"] = ("N", np.interp(np.log(sc["N"].values.astype(float)), logN, corr[v]))
            names += [f"{v}_corrected_theory", f"{v}_corrected_theory_at_md"]
    units = {k: T_UNITS for k in names}
    return finish(out, "fig4", units)


def variant_series(th, variant):
    """{T_xy, T_z: values} of one theory variant (dim ``variant``), or None if the file has none."""
    if "T_xy_variant" not in th or "variant" not in th["T_xy_variant"].dims:
        return None
    names = [str(v) for v in th["variant"].values]
    if variant not in names:
        return None
    i = names.index(variant)
    return {v: th[f"{v}_variant"].isel(variant=i).values for v in ("T_xy", "T_z")}


def fig4_limits(d):
    """Main-axis limits of Fig. 4: N from 0 to the last MD point, T over the MD points (the theory
    at N < 5 would otherwise set the range; the inset shows it all)."""
    N = d["N"].values.astype(float)
    xlim = (0.0, 1.05 * float(np.nanmax(N)))
    vals = np.concatenate([d["T_xy_md"].values, d["T_z_md"].values])
    errs = np.concatenate([d["T_xy_md_err"].values, d["T_z_md_err"].values])
    lo, hi = axis_limits(vals, errs, include=(0.0,), pad=0.08)
    return xlim, (0.0, hi)


def plot_fig4(d):
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    fig, ax = plt.subplots(figsize=(4.8, 3.8))
    models = [("", "-", 1.5, "model as printed")]
    if "T_z_kinetic_theory" in d:
        models.append(("_kinetic", ":", 1.0, r"eq. (13)$\times\sqrt{2}$"))
    if "T_z_corrected_theory" in d:
        models.append(("_corrected", "--", 1.2, "corrected model"))
    for sfx, ls, lw, _ in models:
        ax.plot(d["N_theory"], d[f"T_xy{sfx}_theory"], ls, color="tab:blue", lw=lw)
        ax.plot(d["N_theory"], d[f"T_z{sfx}_theory"], ls, color="tab:red", lw=lw)
    ax.errorbar(d["N"], d["T_xy_md"], yerr=d["T_xy_md_err"], fmt="o", color="tab:blue", ms=4)
    ax.errorbar(d["N"], d["T_z_md"], yerr=d["T_z_md_err"], fmt="s", color="tab:red", ms=4)
    ax.axvline(float(d["N_peak_theory"]), color="tab:blue", lw=0.6, ls=":")
    ax.plot([float(d["N_peak_theory"])], [float(d["T_xy_peak_theory"])], "v", color="tab:blue", ms=6)
    xlim, ylim = fig4_limits(d)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("N")
    ax.set_ylabel(r"$T$ [m$^2$/s$^2$]")
    handles = [Line2D([], [], ls=ls, lw=lw, color="0.3", label=lab) for _, ls, lw, lab in models]
    handles += [Line2D([], [], ls="", marker="o", color="tab:blue", ms=4, label=r"$T_{xy}$ MD"),
                Line2D([], [], ls="", marker="s", color="tab:red", ms=4, label=r"$T_z$ MD")]
    ax.legend(handles=handles, fontsize=6.5, frameon=False, loc="upper right")
    ins = ax.inset_axes([0.38, 0.42, 0.3, 0.3])
    for sfx, ls, lw, _ in models:
        ins.loglog(d["N_theory"], d[f"T_xy{sfx}_theory"], ls, color="tab:blue", lw=0.8 * lw)
        ins.loglog(d["N_theory"], d[f"T_z{sfx}_theory"], ls, color="tab:red", lw=0.8 * lw)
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
    for k in range(st.sizes["point"]):
        p = st.isel(point=k)
        if not bool(p["has_run"]):
            continue
        phys = {n: float(p[n]) for n in PHYS_NUMBERS if n in p.variables}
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


FIG5_MAX_ERR = 0.25  # a ratio known worse than +-0.25 does not set the y-axis


def plot_fig5(d):
    import matplotlib.pyplot as plt
    names = sorted({str(v).rsplit("_point", 1)[0] for v in d.coords if str(v).endswith("_point")})
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.2), squeeze=False)
    markers = {"Q_in": "o", "Q_pp": "s", "Q_w": "^", "Q_z": "D"}
    for ax, name in zip(axes[0], names):
        x = d[f"{name}_x"].values
        Ns = d[f"{name}_N"].values
        drawn = []  # (x, y, err, colour) of every drawn series
        for q, m in markers.items():
            y, e = d[f"{name}_{q}_ratio"].values, d[f"{name}_{q}_ratio_err"].values
            if not np.isfinite(y).any():
                continue
            for N in np.unique(Ns) if d[f"{name}_x"].attrs.get("long_name") == "e_p" else [None]:
                sel = Ns == N if N is not None else np.ones_like(x, bool)
                lab = q if N is None else f"{q} N={N}"
                eb = ax.errorbar(x[sel], y[sel], yerr=e[sel], fmt=m, ms=3, label=lab, mfc="none" if N == Ns.min() else None)
                drawn.append((x[sel], y[sel], e[sel], eb[0].get_color()))
        ax.axhline(1.0, color="k", lw=0.8)
        xl = d[f"{name}_x"].attrs.get("long_name", "x")
        ax.set_xlabel("$e_p$" if xl == "e_p" else "N")
        if xl == "N":
            ax.set_xscale("log")
        ax.set_ylabel("measured / theory")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=5, frameon=False, ncol=2)
        if drawn:
            ys = np.concatenate([t[1] for t in drawn])
            es = np.concatenate([t[2] for t in drawn])
            lim = axis_limits(ys, es, max_err=FIG5_MAX_ERR, include=(1.0,))
            if lim is not None:
                lo, hi = lim
                ax.set_ylim(lo, hi)
                n_off = sum(mark_off_scale(ax, xs, ys_, lo, hi, color=c) for xs, ys_, _, c in drawn)
                ok = np.isfinite(ys)
                n_clip = int(np.sum(ok & ((ys - es < lo) | (ys + es > hi)))) - n_off
                notes = []
                if n_clip > 0:
                    notes.append(f"{n_clip} error bar(s) clipped")
                if n_off > 0:
                    notes.append(f"{n_off} point(s) off scale (arrows)")
                if notes:
                    ax.set_title(f"{name} ({'; '.join(notes)})", fontsize=8)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- Fig. 6 (beyond the paper)
def ablation_steps(corrections):
    """[(step name, fluxes kwargs)]: the printed model, then each correction added in turn
    (``corrections`` in ablation order, e.g. granular.theory.CORRECTIONS)."""
    names = list(corrections)
    steps = [("paper", {"model": "paper"})]
    for k in range(1, len(names) + 1):
        steps.append(("paper+" + "+".join(names[:k]), {"model": "corrected", "corrections": names[:k]}))
    return steps


def _at_N(th_N, values, N):
    """Theory values on its N grid, log-interpolated to the MD N (as fig4's ``_at_md``)."""
    return np.interp(np.log(np.asarray(N, dtype=float)), np.log(np.asarray(th_N, dtype=float)), values)


def temperature_deviations(scene, theory, models=("paper", "kinetic", "corrected")):
    """model / MD - 1 for T_xy and T_z at the scene's N, per model: {model: {T_xy: (dev, err), ...}}.

    Models come from the theory variants (``T_xy_variant``); without them, 'paper' is ``T_xy`` and
    'kinetic' ``T_xy_kinetic``. The error is the MD's standard error propagated (the theory is exact)."""
    th = squeeze_theory(theory, keep=("N",))
    N = scene["N"].values
    out = {}
    for m in models:
        series = variant_series(th, m)
        if series is None:
            sfx = {"paper": "", "kinetic": "_kinetic"}.get(m)
            if sfx is None or f"T_z{sfx}" not in th:
                continue
            series = {v: th[f"{v}{sfx}"].values for v in ("T_xy", "T_z")}
        out[m] = {}
        for v in ("T_xy", "T_z"):
            md, err = scene[f"{v}_mean"].values, scene[f"{v}_mean_err"].values
            model = _at_N(th["N"].values, series[v], N)
            out[m][v] = (model / md - 1.0, model / md * err / md)
    return out


def fig6_data(scene, theory, fluxes_fn, corrections):
    """MD flux / model flux (at the measured temperatures) for each ablation step, vs N, and the
    models' T_xy, T_z deviations from the MD. ``fluxes_fn`` is granular.theory.fluxes (with
    ``model=`` and ``corrections=``), ``corrections`` granular.theory.CORRECTIONS."""
    import functools

    import xarray as xr
    sc = scene.isel(N=np.flatnonzero(scene["has_run"].values.astype(bool))) if "has_run" in scene else scene
    steps = ablation_steps(corrections)
    out = xr.Dataset(coords={"N": sc["N"].values, "step": [n for n, _ in steps]})
    ratios = {q: np.full((len(steps), sc.sizes["N"]), np.nan) for q in FLUXES}
    errs = {q: np.full((len(steps), sc.sizes["N"]), np.nan) for q in FLUXES}
    for i, (_, kw) in enumerate(steps):
        for j, row in enumerate(flux_ratios(sc, functools.partial(fluxes_fn, **kw), "N")):
            for q in FLUXES:
                ratios[q][i, j], errs[q][i, j] = row[q], row[q + "_err"]
    for q in FLUXES:
        out[f"{q}_ratio"] = (("step", "N"), ratios[q])
        out[f"{q}_ratio_err"] = (("step", "N"), errs[q])
    desc = dict(corrections)
    out["step_added"] = ("step", ["(as printed)"] + [desc[n] for n in list(corrections)])
    dev = temperature_deviations(sc, theory)
    if dev:
        out = out.assign_coords(model=list(dev))
        for v in ("T_xy", "T_z"):
            out[f"{v}_dev"] = (("model", "N"), np.array([dev[m][v][0] for m in dev]))
            out[f"{v}_dev_err"] = (("model", "N"), np.array([dev[m][v][1] for m in dev]))
    return finish(out, "fig6")


FIG6_DEV_CAP = 40.0  # per cent: larger T deviations are drawn as arrows at the edge


def _step_label(step):
    return "printed" if step == "paper" else "+" + step.rsplit("+", 1)[1]


def plot_fig6(d):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3, figsize=(9.6, 5.6))
    steps = [str(s) for s in d["step"].values]
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(steps)))
    N = d["N"].values.astype(float)
    for ax, q in zip(axes.flat, FLUXES):
        for k, (st, c) in enumerate(zip(steps, colours)):
            y, e = d[f"{q}_ratio"].values[k], d[f"{q}_ratio_err"].values[k]
            if not np.isfinite(y).any():
                continue
            ax.errorbar(N * (1 + 0.03 * (k - (len(steps) - 1) / 2)), y, yerr=e, fmt="o-", color=c, ms=3, lw=0.8,
                        label=_step_label(st))
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_title(f"{q}: MD / model", fontsize=9)
        ax.set_xlabel("N")
        lim = axis_limits(d[f"{q}_ratio"].values, d[f"{q}_ratio_err"].values, max_err=FIG5_MAX_ERR, include=(1.0,))
        if lim is not None:
            ax.set_ylim(*lim)
            for k, c in enumerate(colours):
                mark_off_scale(ax, N, d[f"{q}_ratio"].values[k], lim[0], lim[1], color=c)
    axes.flat[0].legend(fontsize=6, frameon=False)
    ax = axes.flat[4]
    n_off = 0
    if "T_xy_dev" in d:
        styles = {"paper": ("o", "-"), "kinetic": ("^", ":"), "corrected": ("s", "--")}
        for m in [str(v) for v in d["model"].values]:
            mk, ls = styles.get(m, ("x", "-."))
            for v, c in (("T_xy", "tab:blue"), ("T_z", "tab:red")):
                ax.errorbar(N, 100 * d[f"{v}_dev"].sel(model=m), yerr=100 * d[f"{v}_dev_err"].sel(model=m),
                            fmt=mk + ls, color=c, ms=3, lw=0.8, mfc="none" if m != "corrected" else None,
                            label=f"{v} {m}")
        ax.axhspan(-5, 5, color="0.9", lw=0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.legend(fontsize=5.5, frameon=False, ncol=2)
        # the Knudsen points (model off by up to ~150 %) would flatten the rest: arrows at the edge
        ys = 100 * np.concatenate([d[f"{v}_dev"].values.ravel() for v in ("T_xy", "T_z")])
        es = 100 * np.concatenate([d[f"{v}_dev_err"].values.ravel() for v in ("T_xy", "T_z")])
        keep = np.abs(ys) <= FIG6_DEV_CAP
        lim = axis_limits(np.where(keep, ys, np.nan), es, include=(-5.0, 5.0))
        if lim is not None:
            ax.set_ylim(*lim)
            for m in [str(v) for v in d["model"].values]:
                for v, c in (("T_xy", "tab:blue"), ("T_z", "tab:red")):
                    n_off += mark_off_scale(ax, N, 100 * d[f"{v}_dev"].sel(model=m).values, lim[0], lim[1], color=c)
    ax.set_xscale("log")
    ax.set_xlabel("N")
    ax.set_title("model / MD - 1 [%]" + (f" ({n_off} off scale: arrows)" if n_off else ""), fontsize=9)
    ax = axes.flat[5]
    ax.axis("off")
    import textwrap
    lines = [textwrap.fill(f"{_step_label(st)}: {str(a)}", 60, subsequent_indent="    ")
             for st, a in zip(steps, d["step_added"].values)]
    ax.text(0.0, 1.0, "ablation (each step adds one correction)\n" + "\n".join(lines), va="top", fontsize=6,
            transform=ax.transAxes, wrap=True)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- validity map (beyond the paper)
VALIDITY_MODELS = ("paper", "kinetic", "corrected")
VALIDITY_DIMS = PHYS_NUMBERS


def validity_data(scenes, theories, names, models=VALIDITY_MODELS):
    """model / MD - 1 of T_xy and T_z at every run of every (held-out) scene, for each model.

    Dims: ``point`` (all scenes' runs, in order) x ``model``. Per point: its scene, parameters, the
    MD temperatures, and the pair collisions per plate collision (below ~2: Knudsen regime)."""
    import xarray as xr
    rows = []
    for sc, th, name in zip(scenes, theories, names):
        st = sc.stack(point=list(sc["theta"].dims)) if sc["theta"].dims else sc.expand_dims(point=[0])
        for k in range(st.sizes["point"]):
            p = st.isel(point=k)
            if "has_run" in p and not bool(p["has_run"]):
                continue
            coords = {n: float(p[n]) for n in VALIDITY_DIMS if n in p.variables}
            t = theory_at(th, **{n: v for n, v in coords.items() if n in th.dims})
            row = {"scene": name, "drive": str(sc.attrs.get("drive", "")), **coords}
            for v in ("T_xy", "T_z"):
                row[f"{v}_md"] = float(p[f"{v}_mean"])
                row[f"{v}_md_err"] = float(p[f"{v}_mean_err"])
            n_pp = float(p["n_collisions_pp"]) if "n_collisions_pp" in p else np.nan
            n_pl = float(p["n_collisions_plate"]) if "n_collisions_plate" in p else np.nan
            row["pp_per_plate"] = 2.0 * n_pp / n_pl if n_pl else np.nan  # two particles per pair collision
            for m in models:
                series = variant_series(t, m) if "variant" in t.dims else None
                if series is None:
                    sfx = {"paper": "", "kinetic": "_kinetic"}.get(m)
                    series = {v: t[f"{v}{sfx}"].values for v in ("T_xy", "T_z")} if sfx is not None and f"T_z{sfx}" in t else None
                for v in ("T_xy", "T_z"):
                    model = float(np.squeeze(series[v])) if series is not None else np.nan
                    md, err = row[f"{v}_md"], row[f"{v}_md_err"]
                    row[f"{m}_{v}_dev"] = model / md - 1.0
                    row[f"{m}_{v}_dev_err"] = abs(model / md) * err / md
            rows.append(row)
    out = xr.Dataset(coords={"point": np.arange(len(rows)), "model": list(models)})
    out["scene"] = ("point", [r["scene"] for r in rows])
    out["drive"] = ("point", [r["drive"] for r in rows])
    for n in VALIDITY_DIMS:
        if any(n in r for r in rows):
            out[n] = ("point", [r.get(n, np.nan) for r in rows])
    for v in ("T_xy", "T_z"):
        out[f"{v}_md"] = ("point", [r[f"{v}_md"] for r in rows])
        out[f"{v}_md_err"] = ("point", [r[f"{v}_md_err"] for r in rows])
        for s in ("dev", "dev_err"):
            out[f"{v}_{s}"] = (("model", "point"), [[r[f"{m}_{v}_{s}"] for r in rows] for m in models])
    out["pp_per_plate"] = ("point", [r["pp_per_plate"] for r in rows])
    out["pp_per_plate"].attrs["long_name"] = "pair collisions of a particle per plate collision (2 n_pp / n_plate)"
    units = {"T_xy_md": T_UNITS, "T_z_md": T_UNITS, "T_xy_md_err": T_UNITS, "T_z_md_err": T_UNITS,
             **{k: UNITS[k] for k in VALIDITY_DIMS}}
    return finish(out, "validity", units)


KNUDSEN_PP_PER_PLATE = 2.0  # fewer pair collisions per particle and plate collision: Knudsen regime


def plot_validity(d, tol=0.05):
    import matplotlib.pyplot as plt
    scenes = list(dict.fromkeys(str(s) for s in d["scene"].values))
    models = [str(m) for m in d["model"].values]
    fig, axes = plt.subplots(2, 1, figsize=(max(5.0, 0.28 * d.sizes["point"] + 2.0), 5.6), sharex=True,
                             layout="constrained")
    x = np.arange(d.sizes["point"])
    width = 0.8 / max(len(models), 1)
    styles = {"paper": ("o", "tab:gray"), "kinetic": ("^", "tab:orange"), "corrected": ("s", "tab:green")}
    knudsen = d["pp_per_plate"].values < KNUDSEN_PP_PER_PLATE
    for ax, v in zip(axes, ("T_xy", "T_z")):
        ax.axhspan(-100 * tol, 100 * tol, color="0.92", lw=0)
        ax.axhline(0.0, color="k", lw=0.6)
        for k, m in enumerate(models):
            mk, c = styles.get(m, ("x", "k"))
            y = 100 * d[f"{v}_dev"].sel(model=m).values
            if not np.isfinite(y).any():
                continue
            ax.errorbar(x + (k - (len(models) - 1) / 2) * width, y, yerr=100 * d[f"{v}_dev_err"].sel(model=m).values,
                        fmt=mk, color=c, ms=4, label=m)
        ys = 100 * d[f"{v}_dev"].values
        lim = axis_limits(np.where(np.abs(ys) <= FIG6_DEV_CAP, ys, np.nan), 100 * d[f"{v}_dev_err"].values,
                          include=(-100 * tol, 100 * tol))
        if lim is not None:
            ax.set_ylim(*lim)
            for k, m in enumerate(models):
                mark_off_scale(ax, x + (k - (len(models) - 1) / 2) * width, ys[k], lim[0], lim[1],
                               color=styles.get(m, ("x", "k"))[1])
        for i in np.flatnonzero(knudsen):
            ax.axvspan(i - 0.5, i + 0.5, color="tab:purple", alpha=0.12, lw=0)
        start = 0
        for s in scenes:
            n = int(np.sum(d["scene"].values == s))
            if start:
                ax.axvline(start - 0.5, color="0.4", lw=0.6)
            if v == "T_xy":
                ax.text(start + n / 2 - 0.5, 1.0, s.replace("validity_", ""), transform=ax.get_xaxis_transform(),
                        ha="center", va="bottom", fontsize=6)
            start += n
        ax.set_ylabel(f"{v}: model / MD - 1 [%]", fontsize=8)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, frameon=False, ncol=len(models), loc="outside upper center")
    axes[1].set_xticks(x)
    axes[1].set_xticklabels([f"{int(n)}" for n in d["N"].values], fontsize=6)
    axes[1].set_xlabel("N (per scene; shaded: Knudsen, a particle has < 2 pair collisions per plate collision)",
                       fontsize=7)
    return fig


def scene_name(path) -> str:
    from pathlib import Path
    return Path(path).stem
