"""Combine a scene's run files along its grid dims into results/scenes/<scene>.nc (rule ``aggregate``).

Command line: python scripts/aggregate.py OUT.nc --dims N e_p --point run1.nc N=20 e_p=0.9 ...
"""
import argparse

from granular.scenes import aggregate
from granular.workflow import log_to


def _cli():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("--scene", default="")
    ap.add_argument("--dims", nargs="*", default=[])
    ap.add_argument("--point", nargs="+", action="append", default=[],
                    metavar=("RUN.nc", "DIM=VALUE"), help="a run file and its grid coordinates")
    a = ap.parse_args()
    files, coords = [], []
    for run, *kv in a.point:
        files.append(run)
        c = dict(x.split("=", 1) for x in kv)
        coords.append({k: (float(v) if k != "drive" else v) for k, v in c.items()})
    aggregate(files, coords, a.dims, a.out, scene=a.scene)


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        aggregate(list(sm.input), sm.params.coords, sm.params.dims, sm.output[0],
                  scene=sm.params.scene, description=sm.params.description, base=sm.params.base,
                  log=log)
elif __name__ == "__main__":
    _cli()
