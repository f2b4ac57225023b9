"""Combine a scene's run files into one dataset along the scene's grid dims (rule ``aggregate``).

Each run file (see :mod:`granular.io`) becomes one cell of the grid: its variables gain the grid
dims; its scalar attributes (counts, CPU time, stop reason, every parameter) become variables along
the grid, so a summary can use them; the per-run error trace is dropped. A grid given as a union
of sub-grids (e.g. fig3_inset: vary N, or vary r_p) gives a sparse hypercube: cells without a run
are NaN and ``has_run`` is False there. Runs whose profile bins differ (shared runs with merged
diagnostics) are outer-joined along ``z``.
"""
from __future__ import annotations

import numpy as np

from .io import VARIABLES, annotate, provenance
from .params import UNITS

# units of the parameters (granular.params; flags and labels have none) and the times that arrive
# as run-file attributes
ATTR_UNITS = {**UNITS, "sim_time_s": "s", "wall_time_s": "s", "cpu_time_s": "s"}
STRING_ATTRS = ("stop_reason", "drive", "boundary", "code_version", "git_commit")
PROVENANCE_ATTRS = ("git_commit", "code_version", "created", "Conventions")


def _units(name: str, from_attr: bool = False) -> str | None:
    base = name[:-4] if name.endswith("_err") else name
    base = base[5:] if base.startswith("diag_") else base
    if base in VARIABLES:
        return VARIABLES[base][0]
    if base in ATTR_UNITS:
        return ATTR_UNITS[base]
    if from_attr or base.startswith("n_") or base.startswith("steady"):
        return "1"  # counts, flags, ratios, sigmas: the dimensional attributes are in ATTR_UNITS
    return None


def run_as_cell(ds, coords: dict, dims: list, run_file: str = ""):
    """One run's dataset as a grid cell: attrs -> variables, trace dropped, grid dims added."""
    import xarray as xr

    ds = ds.drop_vars([v for v in ds.variables if str(v).startswith("trace")], errors="ignore")
    ds = ds.drop_dims([d for d in ds.dims if str(d).startswith("trace")], errors="ignore")
    data = {}
    for k, v in ds.attrs.items():
        if k in dims or k.startswith("version_") or k in ("created", "Conventions"):
            continue
        if k in STRING_ATTRS or isinstance(v, str):
            data[k] = xr.DataArray(np.array(str(v), dtype=object))
        elif np.ndim(v) == 0 and isinstance(v, (int, float, np.integer, np.floating, bool, np.bool_)):
            data[k] = xr.DataArray(float(v))
    for k in data:
        if data[k].dtype != object:
            data[k].attrs["units"] = _units(k, from_attr=True)
    cell = ds.assign(data).assign(run_file=xr.DataArray(np.array(run_file, dtype=object)),
                                  has_run=xr.DataArray(True))
    cell.attrs = {}
    return cell.expand_dims({d: [coords[d]] for d in dims})


def combine(datasets, coords_list, dims, run_files=None, scene: str = "", description: str = "", base=None):
    """Combine run datasets (aligned with ``coords_list``) into the scene dataset."""
    import xarray as xr

    run_files = run_files or [""] * len(datasets)
    cells = [run_as_cell(ds, c, dims, f) for ds, c, f in zip(datasets, coords_list, run_files)]
    if dims:
        out = xr.merge(cells, join="outer", compat="no_conflicts", combine_attrs="override")  # keeps units
    else:
        (out,) = cells
    for name in list(out.data_vars):
        if out[name].dtype == object:
            out[name] = out[name].where(out[name].notnull(), "").astype(str)
    out["has_run"] = out["has_run"].fillna(False).astype(bool)
    for d in dims:
        if d in ATTR_UNITS:
            out[d].attrs["units"] = ATTR_UNITS[d]
    from_attrs = {str(k) for ds in datasets for k in ds.attrs}
    for name in out.variables:
        u = _units(str(name), from_attr=str(name) in from_attrs and out[name].dtype.kind in "fiub")
        if u is not None:
            out[name].attrs.setdefault("units", u)
    out = annotate(out)
    first = datasets[0].attrs
    out.attrs = {
        "scene": scene,
        "description": description,
        "grid_dims": " ".join(dims),
        "n_runs": len(datasets),
        "run_code_versions": " ".join(sorted({str(d.attrs.get("code_version", "")) for d in datasets})),
        "run_git_commits": " ".join(sorted({str(d.attrs.get("git_commit", "")) for d in datasets})),
        **{k: first[k] for k in ("drive", "boundary") if k in first},
        **{f"base_{k}": v for k, v in (base or {}).items()},  # the scene's base physics
        **provenance(),
    }
    return out


def aggregate(run_files, coords_list, dims, out_path, scene="", description="", base=None, log=print):
    """Read the run files, combine them, write the scene file atomically."""
    import xarray as xr

    from .io import write_netcdf

    if len(run_files) != len(coords_list):
        raise ValueError(f"{len(run_files)} run files but {len(coords_list)} grid points")
    datasets = []
    for path in run_files:
        with xr.open_dataset(path) as ds:
            datasets.append(ds.load())
    out = combine(datasets, coords_list, list(dims), [str(p) for p in run_files], scene, description, base)
    log(f"scene {scene}: {len(run_files)} runs along {dims or '(no dims)'} -> {out_path}")
    write_netcdf(out, out_path)
    return out


def solid_fraction(ds):
    """Local solid fraction sigma = (4/3) pi r_p^3 max_z n(z) (paper, Fig. 3 inset)."""
    r_p = ds["r_p"] if "r_p" in ds.variables else ds.attrs["r_p"]
    return (4.0 / 3.0) * np.pi * r_p ** 3 * ds["n"].max("z")
