"""Fig. 4: T_xy and T_z against N, MD and the models (as printed, kinetic, corrected)."""
from __future__ import annotations

import numpy as np

from .common import T_UNITS, at_N, axis_limits, finish, squeeze_theory, variant_series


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
    for v in ("T_xy", "T_z"):
        out[f"{v}_theory_at_md"] = ("N", at_N(Nt, th[v].values, sc["N"].values))
    names = ["T_xy_md", "T_xy_md_err", "T_z_md", "T_z_md_err", "T_xy_theory", "T_z_theory",
             "T_xy_peak_theory", "T_xy_theory_at_md", "T_z_theory_at_md"]
    if "T_z_kinetic" in th:      # the same model with eq. (13) times sqrt(2) (granular.theory)
        for v in ("T_xy", "T_z"):
            out[f"{v}_kinetic_theory"] = ("N_theory", th[f"{v}_kinetic"].values)
            out[f"{v}_kinetic_theory_at_md"] = ("N", at_N(Nt, th[f"{v}_kinetic"].values, sc["N"].values))
            names += [f"{v}_kinetic_theory", f"{v}_kinetic_theory_at_md"]
    corr = variant_series(th, "corrected")
    if corr is not None:         # the corrected model (theory variants, granular.theory.CORRECTIONS)
        for v in ("T_xy", "T_z"):
            out[f"{v}_corrected_theory"] = ("N_theory", corr[v])
            out[f"{v}_corrected_theory_at_md"] = ("N", at_N(Nt, corr[v], sc["N"].values))
            names += [f"{v}_corrected_theory", f"{v}_corrected_theory_at_md"]
    units = {k: T_UNITS for k in names}
    return finish(out, "fig4", units)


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
