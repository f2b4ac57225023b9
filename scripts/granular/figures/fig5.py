"""Fig. 5 (beyond the paper): measured energy fluxes over the model's, at each run's measured
temperatures; :func:`flux_ratios` is shared with Fig. 6."""
from __future__ import annotations

import math

import numpy as np

from .common import PHYS_NUMBERS, axis_limits, finish, mark_off_scale


FLUXES = ("Q_in", "Q_pp", "Q_w", "Q_z")


def flux_ratios(scene, fluxes_fn, dim):
    """Measured Q / theory Q at the run's measured (T_xy_mean, T_z_mean), along ``dim``.

    ``fluxes_fn(T_xy, T_z, **physics) -> {Q_in, Q_pp, Q_w, Q_z}`` is the theory's eqs. (8)-(13).
    The error combines the measured flux's error with the theory's sensitivity to the measured
    temperatures' errors (finite differences), in quadrature.
    """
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
