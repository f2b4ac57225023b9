"""The validation figure (one panel per scene, measured vs exact) and VALIDATION.md (the table of
checks, generated from the stored results) from results/validation/*.nc.

Command line: python scripts/plot_validation.py results/validation/*.nc --out paper_figures/validation
              (speed.nc, if given, goes into the table's speed section)
"""
import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from granular import validation as V  # noqa: E402
from granular.figures import open_all  # noqa: E402
from granular.io import git_commit  # noqa: E402
from granular.workflow import log_to  # noqa: E402


def main(scene_files, speed_file, pdf, png, md, log=print):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    datasets = dict(zip([Path(p).stem for p in scene_files], open_all(scene_files)))
    speed = open_all([speed_file])[0] if speed_file else None
    fig = V.plot_validation(datasets)
    fig.savefig(pdf)
    fig.savefig(png, dpi=150)
    plt.close(fig)
    text = V.validation_markdown(datasets, speed)
    versions = {k: v for ds in datasets.values() for k, v in ds.attrs.items() if k.endswith("version")}
    text += (f"\nProvenance: git {git_commit()}; "
             + ", ".join(f"{k} {v}" for k, v in sorted(versions.items())) + "\n")
    Path(md).write_text(text)
    n = sum(len(V.read_checks(ds)) for ds in datasets.values())
    log(f"validation: {n} checks from {len(datasets)} scenes -> {pdf}, {md}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(list(sm.input.scenes), sm.input.speed[0] if len(sm.input.speed) else None,
             sm.output.pdf, sm.output.png, sm.output.md, log)
elif __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--out", required=True, help="output stem: STEM.pdf, STEM.png; VALIDATION.md next to it")
    a = ap.parse_args()
    scenes = [f for f in a.files if Path(f).stem != "speed"]
    speed = next((f for f in a.files if Path(f).stem == "speed"), None)
    main(scenes, speed, a.out + ".pdf", a.out + ".png", str(Path(a.out).parent / "VALIDATION.md"))
