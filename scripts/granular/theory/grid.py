"""The model on a cartesian parameter grid as an xarray dataset (the ``theory`` rule's netCDF file),
with units and long names, and its writer."""
from __future__ import annotations

import numpy as np

from ..params import (  # the parameters' names, units, defaults
    GRID_AXES,
    SPECS,
    ParameterError,
)
from .common import DRIVES, TheoryError, _model_args
from .solver import solve, theta_asymptote, theta_elastic, validate

# =============================================================================== grid output
GRID_PARAMS = GRID_AXES
_ATTRS = {   # (units, long_name); a parameter's from granular.params; every variable has units, a label "1"
    **{k: (SPECS[k].unit or "1", SPECS[k].help + (f" ({' | '.join(DRIVES)})" if k == "drive" else ""))
       for k in GRID_PARAMS},
    "T_xy": ("m2 s-2", "horizontal temperature T_xy (model, m = k = 1)"),
    "T_z": ("m2 s-2", "vertical temperature T_z (model, m = k = 1)"),
    "theta": ("1", "temperature ratio T_xy / T_z (model, eqs. 4, 5)"),
    "gamma": ("1", "gamma = sqrt(2 T_z / u^2), eq. (13)"),
    "psi": ("1", "psi(gamma) of eq. (13)"),
    "Q_in": ("W", "energy input rate at the plate, eq. (13) (m = 1 kg)"),
    "Q_pp": ("W", "particle-particle dissipation rate, eq. (10)"),
    "Q_w": ("W", "side-wall dissipation rate, eq. (12)"),
    "Q_z": ("W", "net vertical kinetic energy lost in particle collisions, eq. (8)"),
    "residual": ("1", "max relative residual of eqs. (4), (5)"),
    "converged": ("1", "1 if the solve converged (residual < 1e-9), else 0"),
    "theta_eq11": ("1", "T_xy / T_z for elastic side walls, eq. (11)"),
    "theta_asymptote": ("1", "asymptote 1 - (5/2)(1 - e_p), eq. (11a)"),
}


KINETIC_NAMES = ("T_xy", "T_z", "theta", "Q_in")   # also written with qin_model='kinetic'


VARIANT_NAMES = ("T_xy", "T_z", "theta", "Q_in", "Q_pp", "Q_w", "Q_z")   # written as <name>_variant


def theory_grid(psi_model="exact", models=("paper",), corrections=None, **lists):
    """Model predictions on the cartesian product of the given parameter lists (xarray.Dataset).

    Keyword lists: any of N, r_p, L, e_p, e_w, drive, f, a, g (scalars allowed); missing ones
    take the defaults of :class:`granular.params.Physics` when available. Every given parameter is
    a dimension. Points without a solution get NaN and converged = 0. If ``models`` holds more than
    'paper', <name>_variant variables (leading dimension ``variant``: paper, kinetic, corrected,
    paper+c1, paper+c1+c2, ... in CORRECTIONS order) are added; ``corrections`` as in solve."""
    import itertools

    import xarray as xr
    defaults = {k: SPECS[k].default for k in GRID_PARAMS}
    unknown = set(lists) - set(GRID_PARAMS)
    if unknown:
        raise ParameterError(sorted(unknown)[0], f"unknown grid parameter; choose from {GRID_PARAMS}")
    axes = {}
    for k in GRID_PARAMS:
        if k in lists:
            v = lists[k]
            v = list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v]
            if not v:
                raise ParameterError(k, "empty list")
            axes[k] = v
    dims = list(axes)
    shape = tuple(len(axes[k]) for k in dims)
    names = ("T_xy", "T_z", "theta", "gamma", "psi", "Q_in", "Q_pp", "Q_w", "Q_z", "residual")
    data = {k: np.full(shape, np.nan) for k in names + tuple(k + "_kinetic" for k in KINETIC_NAMES)}
    conv = np.zeros(shape, dtype=np.int8)
    for idx in itertools.product(*(range(n) for n in shape)):
        pt = dict(defaults)
        pt.update({k: axes[k][i] for k, i in zip(dims, idx)})
        validate(**pt, psi_model=psi_model)
        try:
            r = solve(**pt, psi_model=psi_model)
        except TheoryError:
            continue
        for k in names:
            data[k][idx] = getattr(r, k)
        conv[idx] = int(r.converged)
        rk = solve(**pt, psi_model=psi_model, qin_model="kinetic")
        for k in KINETIC_NAMES:
            data[k + "_kinetic"][idx] = getattr(rk, k)
    coords = {k: np.asarray(axes[k], dtype=object if k == "drive" else float) for k in dims}
    if "N" in coords:
        coords["N"] = coords["N"].astype(float)
    ds = xr.Dataset({k: (dims, v) for k, v in data.items()}, coords=coords)
    ds["converged"] = (dims, conv)
    if [m for m in models if m != "paper"]:
        from .. import corrections as corrected_model
        for m in models:
            _model_args(m, "paper", corrections if m == "corrected" else None)
        ds = corrected_model.add_variants(ds, axes, dims, defaults, psi_model, corrections)
    ep = np.asarray(axes.get("e_p", [defaults["e_p"]]), dtype=float)
    t11, _ = theta_elastic(ep)
    edim = ["e_p"] if "e_p" in dims else []
    ds["theta_eq11"] = (edim, t11 if edim else float(t11[0]))
    ds["theta_asymptote"] = (edim, theta_asymptote(ep) if edim else float(theta_asymptote(ep)[0]))
    if "drive" in ds.coords:
        ds = ds.assign_coords(drive=np.asarray(axes["drive"], dtype=str))
    for k in list(ds.variables):
        if k in _ATTRS:
            ds[k].attrs["units"], ds[k].attrs["long_name"] = _ATTRS[k]
        elif k.endswith("_kinetic") and k[:-8] in _ATTRS:
            u, ln = _ATTRS[k[:-8]]
            ds[k].attrs["units"], ds[k].attrs["long_name"] = u, ln + " (eq. 13 times sqrt(2): kinetic plate flux)"
    ds.attrs.update({"title": "van der Meer & Reimann model: eqs. (4), (5), (8)-(13)", "psi_model": psi_model,
                     "Conventions": "CF-1.8"})
    return ds
