"""Fig. 2: velocity distributions in a layer, their Gaussian fits, widths and kurtoses."""
from __future__ import annotations

import math

import numpy as np

from .common import T_UNITS, finish, squeeze_theory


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
