"""Fig. 1: temperature profiles T_i(z) (all and downward-moving particles) of scenes fig1a, fig1b."""
from __future__ import annotations

import math

import numpy as np

from .common import T_UNITS, finish, squeeze_theory


def valid_bins(run, min_count_frac, max_rel_err):
    """Profile bins that carry meaning: enough density and a T_z error below ``max_rel_err``."""
    n = run["n"]
    ok = n >= min_count_frac * n.max()
    rel = run["T_z_err"] / run["T_z"]
    return ok & (rel <= max_rel_err) & np.isfinite(run["T_z"])


def fig1_data(scenes, theories, min_count_frac, max_rel_err):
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
