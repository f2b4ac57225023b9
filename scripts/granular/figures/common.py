"""What every figure uses: opening the input files, picking theory values, axis limits that follow
the data, off-scale markers, and :func:`finish` / :func:`save`, which annotate the figure's data
and write it (netCDF sidecar) with the drawing (PDF, PNG)."""
from __future__ import annotations

import math

import numpy as np

from ..io import VARIABLES, annotate, provenance, write_netcdf
from ..params import GRID_AXES


T_UNITS = VARIABLES["T_z"][0]
PHYS_NUMBERS = tuple(k for k in GRID_AXES if k != "drive")   # the numeric physical parameters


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



def save_outputs(output, data, plot):
    """A figure rule's outputs (``output.pdf``, ``.png``, ``.data``: netCDF) from its data; returns the data."""
    save(data, output.pdf, output.png, output.data, plot)
    return data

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


def at_N(th_N, values, N):
    """Theory values on its N grid, interpolated in log N to the MD's N."""
    return np.interp(np.log(np.asarray(N, dtype=float)), np.log(np.asarray(th_N, dtype=float)), values)


def variant_series(th, variant):
    """{T_xy, T_z: values} of one theory variant (dim ``variant``), or None if the file has none."""
    if "T_xy_variant" not in th or "variant" not in th["T_xy_variant"].dims:
        return None
    names = [str(v) for v in th["variant"].values]
    if variant not in names:
        return None
    i = names.index(variant)
    return {v: th[f"{v}_variant"].isel(variant=i).values for v in ("T_xy", "T_z")}


def scene_name(path) -> str:
    from pathlib import Path
    return Path(path).stem
