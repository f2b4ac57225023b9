"""Error against cost of F(theta; e_p) and G(theta) (eqs. 8, 10): closed form, fixed-order Gauss
rules and adaptive quadrature, all against the closed form in mpmath at 50 digits (itself checked
against mpmath quadrature of the reduced integrals). Times are medians of repeated timings.

Rule ``theory_accuracy`` (params.quick: fewer repeats). By hand: python scripts/theory_accuracy.py
[configfile=...]   (mocks the rule, scripts/_helpers.py)
"""
import time
import warnings

import numpy as np
import xarray as xr
from _helpers import run
from granular import theory
from granular.io import provenance, write_netcdf

THETAS = np.array([1e-6, 1e-4, 1e-2, 0.1, 0.3, 0.5, 0.75, 0.9, 0.99, 0.999999, 1.0, 1.01, 1.2, 1.5])
E_PS = (0.3, 0.9)


def methods():
    m = {"closed_form": lambda th, e: (float(theory.F(th, e)), float(theory.G(th)))}
    for n in (4, 8, 16, 32):
        m[f"gauss_legendre_1d_n{n}"] = (lambda n: lambda th, e: theory.FG_gauss_legendre(th, e, n))(n)
    for n in (8, 16, 32, 64):
        m[f"gauss_laguerre_2d_n{n}"] = (lambda n: lambda th, e: theory.FG_gauss_laguerre(th, e, n))(n)
    m["adaptive_quad_1d"] = lambda th, e: theory.FG_adaptive_1d(th, e)
    m["adaptive_quad_2d"] = lambda th, e: theory.FG_adaptive_2d(th, e)
    return m


def median_time(fn, args_list, repeats, min_time=0.05):
    """Median over ``repeats`` of the time per evaluation (each repeat loops until min_time)."""
    per = []
    for _ in range(repeats):
        k, t0 = 0, time.perf_counter()
        while True:
            for a in args_list:
                fn(*a)
            k += len(args_list)
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        per.append(dt / k)
    return float(np.median(per))


def main(snakemake, log):
    out = snakemake.output[0]
    repeats = 3 if snakemake.params.quick else 7
    log(f"theory_accuracy: {repeats} repeats -> {out}")
    warnings.simplefilter("ignore")
    ref = {(th, e): tuple(float(v) for v in theory.FG_mp(th, e)) for th in THETAS for e in E_PS}
    # the reference closed form against mpmath quadrature of the reduced 1-D integrals
    ref_check = max(abs(float(theory.FG_mp(th, e)[i] / theory.FG_mp_quad(th, e)[i]) - 1)
                    for th in (1e-6, 0.1, 0.5, 0.9, 1.2, 1.5) for e in E_PS for i in (0, 1))
    names, errF, errG, times = [], [], [], []
    for name, fn in methods().items():
        val = {k: fn(*k) for k in ref}   # (F, G) once per point: adaptive_quad_2d takes ~0.2 s a call
        eF = max(abs(val[k][0] / ref[k][0] - 1) for k in ref)
        eG = max(abs(val[k][1] / ref[k][1] - 1) for k in ref)
        args = [(th, 0.9) for th in THETAS]
        slow = name.startswith("adaptive_quad_2d")
        t = median_time(fn, args[::4] if slow else args, 3 if slow else repeats, min_time=0.0 if slow else 0.05)
        names.append(name), errF.append(eF), errG.append(eG), times.append(t)
    # the closed form is vectorised: cost per theta when called on 10^4 values at once
    big = np.geomspace(1e-6, 1.5, 10_000)
    t = median_time(lambda: (theory.F(big, 0.9), theory.G(big)), [()], repeats) / big.size
    names.append("closed_form_vectorised_1e4"), errF.append(errF[0]), errG.append(errG[0]), times.append(t)
    ds = xr.Dataset(
        {"max_rel_error": ("method", np.maximum(errF, errG)),
         "max_rel_error_F": ("method", np.array(errF)),
         "max_rel_error_G": ("method", np.array(errG)),
         "time_per_eval_s": ("method", np.array(times))},
        coords={"method": np.array(names, dtype=str)})
    ds["max_rel_error"].attrs.update(units="1", long_name="max relative error of F and G over the theta grid")
    ds["max_rel_error_F"].attrs.update(units="1", long_name="max relative error of F(theta; e_p)")
    ds["max_rel_error_G"].attrs.update(units="1", long_name="max relative error of G(theta)")
    ds["time_per_eval_s"].attrs.update(units="s", long_name="median time of one (F, G) evaluation at one theta")
    ds["method"].attrs.update(long_name="evaluation method of the collision integrals")
    ds.attrs.update(theta_grid=THETAS, e_p_values=np.array(E_PS), reference="closed form in mpmath, 50 digits",
                    reference_vs_mpmath_quadrature=ref_check, **provenance())
    write_netcdf(ds, out)
    print(f"reference check (mpmath closed form vs mpmath quadrature): {ref_check:.1e}")
    print(f"{'method':26s} {'max rel err F':>14s} {'max rel err G':>14s} {'time/eval [s]':>14s}")
    for n, f_, g_, t in zip(names, errF, errG, times):
        print(f"{n:26s} {f_:14.2e} {g_:14.2e} {t:14.2e}")
    log(f"wrote {out}")


if __name__ == "__main__":
    run(main, "theory_accuracy")           # the table is printed into the log
