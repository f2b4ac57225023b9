"""The validity map (beyond the paper): every model's T_xy, T_z against the MD at every run of the
held-out scenes, with the Knudsen points marked."""
from __future__ import annotations

import numpy as np

from ..params import UNITS
from .common import PHYS_NUMBERS, T_UNITS, axis_limits, finish, mark_off_scale, theory_at, variant_series
from .fig6 import FIG6_DEV_CAP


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
