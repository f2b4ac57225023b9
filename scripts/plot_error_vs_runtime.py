"""Work-precision figure: relative error of theta against CPU time (per scene, from the run files'
error traces) and the theory's F, G accuracy against evaluation time (results/theory/accuracy.nc).

Command line: python scripts/plot_error_vs_runtime.py --accuracy accuracy.nc --out fig \
                  --runs SCENE=run1.nc,run2.nc [SCENE=...]
"""
import argparse

from granular import errors as ER
from granular import figures as F
from granular.workflow import log_to


def main(scene_runs, accuracy, pdf, png, data, per_decade=ER.POINTS_PER_DECADE, log=print):
    paths = sorted({p for ps in scene_runs.values() for p in ps})
    runs = dict(zip(paths, F.open_all(paths)))
    (acc,) = F.open_all([accuracy])
    d = ER.error_vs_runtime_data(scene_runs, runs, acc, per_decade)
    F.save(d, pdf, png, data, ER.plot_error_vs_runtime)
    for s in d["scene"].values:
        e = d.sel(scene=s)
        log(f"{s}: {e['run_key'].item()} stop={e['stop_reason'].item()} "
            f"trace slope {float(e['trace_slope']):.2f}, final rel err {float(e['theta_rel_err'].max(skipna=True)):.2e}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.params.scene_runs, sm.input.accuracy, sm.output.pdf, sm.output.png, sm.output.data,
             sm.params.points_per_decade, log)
elif __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--accuracy", required=True)
    p.add_argument("--runs", nargs="+", required=True, help="SCENE=run.nc,run.nc")
    p.add_argument("--out", required=True, help="output stem: STEM.pdf, STEM.png, STEM.nc")
    a = p.parse_args()
    sr = {s: r.split(",") for s, r in (x.split("=", 1) for x in a.runs)}
    main(sr, a.accuracy, a.out + ".pdf", a.out + ".png", a.out + ".nc")
