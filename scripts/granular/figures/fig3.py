"""Fig. 3: theta against e_p (MD, eq. 11, eq. 11a), and the inset theta against the solid fraction."""
from __future__ import annotations

import numpy as np

from ..params import UNITS
from .common import T_UNITS, _theta_asymptote, finish, squeeze_theory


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
        from ..scenes import solid_fraction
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
