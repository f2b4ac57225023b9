"""Compare two results trees: are the outputs of two versions of the code the same?

    python scripts/compare_results.py results_a results_b [--ignore-new]

Every netCDF file present in both trees must have the same data variables, equal value for value
(NaN equals NaN); variables that hold clocks (a name with "cpu" or "wall") and all attributes
(provenance, timings) are left out. Every PNG must be byte-identical. Files or variables found on
one side only are listed; with --ignore-new, variables and files only in the second tree (what a
newer version adds) do not count as differences. Exit code 0: the same; 1: differences (listed).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _clock(name: str) -> bool:
    return "cpu" in name or "wall" in name


def compare_netcdf(a: Path, b: Path, ignore_new=False) -> list[str]:
    """The differences between the data variables of two netCDF files (empty: equal)."""
    import numpy as np
    import xarray as xr
    out = []
    with xr.open_dataset(a) as da, xr.open_dataset(b) as db:
        va = {k for k in da.data_vars if not _clock(k)}
        vb = {k for k in db.data_vars if not _clock(k)}
        out += [f"{a.name}: variable {k} only in the first tree" for k in sorted(va - vb)]
        if not ignore_new:
            out += [f"{a.name}: variable {k} only in the second tree" for k in sorted(vb - va)]
        for k in sorted(va & vb):
            x, y = da[k].values, db[k].values
            if x.shape != y.shape:
                out.append(f"{a.name}: {k} has shape {x.shape} against {y.shape}")
            elif x.dtype.kind in "fc" and y.dtype.kind in "fc":
                if not np.array_equal(x, y, equal_nan=True):
                    bad = ~((x == y) | (np.isnan(x) & np.isnan(y)))
                    out.append(f"{a.name}: {k} differs in {int(bad.sum())} of {x.size} values")
            elif not np.array_equal(x, y):
                out.append(f"{a.name}: {k} differs")
    return out


def compare_trees(a, b, ignore_new=False) -> tuple[list[str], int]:
    """(differences, number of files compared) between results trees ``a`` and ``b``."""
    a, b = Path(a), Path(b)
    diffs, n = [], 0
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.suffix in (".nc", ".png") and "numba_cache" not in p.parts}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.suffix in (".nc", ".png") and "numba_cache" not in p.parts}
    diffs += [f"{rel}: only in the first tree" for rel in sorted(files_a - files_b)]
    if not ignore_new:
        diffs += [f"{rel}: only in the second tree" for rel in sorted(files_b - files_a)]
    for rel in sorted(files_a & files_b):
        n += 1
        if rel.suffix == ".png":
            if (a / rel).read_bytes() != (b / rel).read_bytes():
                diffs.append(f"{rel}: the PNGs differ")
        else:
            diffs += [f"{rel.parent}/{d}" for d in compare_netcdf(a / rel, b / rel, ignore_new)]
    return diffs, n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="the first results tree (e.g. of the older commit)")
    ap.add_argument("b", help="the second results tree")
    ap.add_argument("--ignore-new", action="store_true",
                    help="variables and files only in the second tree are not differences")
    args = ap.parse_args(argv)
    for d in (args.a, args.b):
        if not Path(d).is_dir():
            print(f"error: {d} is not a folder", file=sys.stderr)
            return 2
    diffs, n = compare_trees(args.a, args.b, args.ignore_new)
    print("\n".join(diffs) if diffs else f"the same: {n} files (netCDF data values, PNG bytes)")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
