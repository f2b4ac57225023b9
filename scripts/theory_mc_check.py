"""Large Monte Carlo check of the prefactors of eqs. (8) and (10) (granular.theory.mc_collision_fluxes).

  python scripts/theory_mc_check.py --out results/theory/mc_check.nc [--samples 2e8] [--seed 1]

Writes, for several (theta, e_p), the ratios MC / paper of Q_z, Q_pp and Q_z/Q_pp with their
1-sigma errors and the deviation in units of sigma; prints a table.
"""
import argparse
import sys
import time

import numpy as np
import xarray as xr
from granular import theory
from granular.io import write_netcdf

CASES = [(1.0, 0.5), (0.796, 0.9), (0.5, 0.9), (0.2, 0.3), (0.05, 0.0), (1e-3, 0.5), (1.3, 0.7), (0.9, 0.99)]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--samples", type=float, default=2e8, help="pairs per case")
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args(argv)
    rows = []
    for k, (th, e) in enumerate(CASES):
        t0 = time.time()
        r = theory.mc_collision_fluxes(th, e, int(a.samples), seed=a.seed + k)
        r["cpu_s"] = time.time() - t0
        rows.append(r)
        print(f"theta={th:<6g} e_p={e:<5g} Q_z: {r['ratio_Qz']:.5f} +- {r['ratio_Qz_err']:.5f}   "
              f"Q_pp: {r['ratio_Qpp']:.5f} +- {r['ratio_Qpp_err']:.5f}   "
              f"Q_z/Q_pp: {r['ratio_Qz_over_Qpp']:.5f} +- {r['ratio_Qz_over_Qpp_err']:.5f}   ({r['cpu_s']:.0f} s)",
              flush=True)
    keys = ("ratio_Qz", "ratio_Qz_err", "ratio_Qpp", "ratio_Qpp_err", "ratio_Qz_over_Qpp", "ratio_Qz_over_Qpp_err")
    ds = xr.Dataset({k: ("case", np.array([r[k] for r in rows])) for k in keys},
                    coords={"case": np.arange(len(rows)), "theta": ("case", [c[0] for c in CASES]),
                            "e_p": ("case", [c[1] for c in CASES])})
    for k in ("Qz", "Qpp", "Qz_over_Qpp"):
        ds[f"dev_sigma_{k}"] = (ds[f"ratio_{k}"] - 1) / ds[f"ratio_{k}_err"]
        ds[f"dev_sigma_{k}"].attrs.update(units="1", long_name=f"(ratio_{k} - 1) / error")
    for k in keys:
        what = k.replace("ratio_", "").replace("_err", "")
        ds[k].attrs.update(units="1", long_name=f"Monte Carlo / eqs. (8), (10): {what}" + (" (1-sigma)" if k.endswith("_err") else ""))
    ds["theta"].attrs.update(units="1", long_name="T_xy / T_z")
    ds["e_p"].attrs.update(units="1", long_name="particle-particle restitution coefficient")
    ds["case"].attrs.update(long_name="case index")
    ds.attrs.update(samples_per_case=int(a.samples), seed=a.seed, Conventions="CF-1.8")
    write_netcdf(ds, a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
