"""Compare two results trees: are the outputs of two versions of the code the same?

    python scripts/compare_results.py results_a results_b [--ignore-new]

Every netCDF file present in both trees must have the same data variables, equal value for value
(NaN equals NaN), every PNG must be byte-identical and every CSV row equal (# comments aside). Left out, because they measure the machine and not the physics: variables that hold clocks
or speeds (names with cpu, wall, per_s, us_per, time_per), provenance variables (code_version,
git_commit), all attributes, and the work-precision figure (error_vs_runtime.*: CPU time is its
axis and picks its representative runs). Files or variables found on one side only are listed;
with --ignore-new, those only in the second tree (what a newer version adds) are not differences.
Exit code 0: the same; 1: differences (listed); 2: bad arguments.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


CLOCKS = ("cpu", "wall", "per_s", "us_per", "time_per")
PROVENANCE = ("code_version", "git_commit")
TIMED_FILES = ("error_vs_runtime",)


def _clock(name: str) -> bool:
    return any(c in name for c in CLOCKS) or name in PROVENANCE


def _csv_rows(path: Path) -> list:
    """A CSV's rows without # comments and without clock or provenance columns."""
    import csv
    rows = list(csv.reader(x for x in path.read_text().splitlines() if not x.startswith("#")))
    keep = [i for i, h in enumerate(rows[0] if rows else []) if not _clock(h)]
    return [[r[i] for i in keep if i < len(r)] for r in rows]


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
    def files(root):
        return {p.relative_to(root) for p in root.rglob("*") if p.suffix in (".nc", ".png", ".csv")
                and "numba_cache" not in p.parts and "benchmarks" not in p.parts and p.stem not in TIMED_FILES}
    files_a, files_b = files(a), files(b)
    diffs += [f"{rel}: only in the first tree" for rel in sorted(files_a - files_b)]
    if not ignore_new:
        diffs += [f"{rel}: only in the second tree" for rel in sorted(files_b - files_a)]
    for rel in sorted(files_a & files_b):
        n += 1
        if rel.suffix == ".png":
            if (a / rel).read_bytes() != (b / rel).read_bytes():
                diffs.append(f"{rel}: the PNGs differ")
        elif rel.suffix == ".csv":
            if _csv_rows(a / rel) != _csv_rows(b / rel):
                diffs.append(f"{rel}: the CSV rows differ")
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
