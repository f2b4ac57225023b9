"""The validation figure (one panel per scene, measured vs exact) and VALIDATION.md (the table of
checks, generated from the stored results) from results/validation/*.nc (rule ``validation_report``).

By hand: python scripts/plot_validation.py [configfile=...]   (mocks the rule, scripts/_helpers.py)
"""
from pathlib import Path

from _helpers import run
from granular import validation
from granular.figures import open_all
from granular.io import git_commit, write_text


def main(snakemake, log):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    scene_files, out = list(snakemake.input.scenes), snakemake.output
    datasets = dict(zip([Path(p).stem for p in scene_files], open_all(scene_files)))
    speed = open_all([snakemake.input.speed[0]])[0] if len(snakemake.input.speed) else None
    fig = validation.plot_validation(datasets)
    fig.savefig(out.pdf)
    fig.savefig(out.png, dpi=150)
    plt.close(fig)
    text = validation.validation_markdown(datasets, speed)
    versions = {k: v for ds in datasets.values() for k, v in ds.attrs.items() if k.endswith("version")}
    text += (f"\nProvenance: git {git_commit()}; "
             + ", ".join(f"{k} {v}" for k, v in sorted(versions.items())) + "\n")
    write_text(text, out.md)
    n = sum(len(validation.read_checks(ds)) for ds in datasets.values())
    log(f"validation: {n} checks from {len(datasets)} scenes -> {out.pdf}, {out.md}")


if __name__ == "__main__":
    run(main, "validation_report")
