"""Work-precision figure: relative error of theta against CPU time (per scene, from the run files'
error traces) and the theory's F, G accuracy against evaluation time (results/theory/accuracy.nc);
ERROR_VS_RUNTIME.md: theta's error x sqrt(job CPU s) per scene, beside bench_precision's
side-by-side measurement against an older tree (PRECISION.json) where it has one.

By hand: python scripts/plot_error_vs_runtime.py [configfile=...]   (mocks rule ``error_vs_runtime``)
"""
import json
from pathlib import Path

from _helpers import run
from granular.io import write_text
from granular import precision
from granular import figures


def main(snakemake, log):
    scene_runs, out = snakemake.params.scene_runs, snakemake.output
    paths = sorted({p for ps in scene_runs.values() for p in ps})
    runs = dict(zip(paths, figures.open_all(paths)))
    (acc,) = figures.open_all([snakemake.input.accuracy])
    d = precision.error_vs_runtime_data(scene_runs, runs, acc, snakemake.params.points_per_decade)
    figures.save(d, out.pdf, out.png, out.data, precision.plot_error_vs_runtime)
    before = json.loads(Path(snakemake.input.before[0]).read_text()) if snakemake.input.before else {}
    write_text(precision.merit_markdown(d, before, before_note=f" ({snakemake.input.before[0]})" if before else ""),
               out.md)
    for s in d["scene"].values:
        e = d.sel(scene=s)
        log(f"{s}: {e['run_key'].item()} stop={e['stop_reason'].item()} "
            f"trace slope {float(e['trace_slope']):.2f}, final rel err {float(e['theta_rel_err'].max(skipna=True)):.2e}")


if __name__ == "__main__":
    run(main, "error_vs_runtime")
