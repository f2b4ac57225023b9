"""Every MD point vs the model (results/summary.csv) and the paper's claims vs ours (COMPARISON.md).

By hand: python scripts/summary.py [configfile=...]   (mocks rule ``summary``, scripts/_helpers.py)
"""
from pathlib import Path

from _helpers import run
from granular import summary
from granular.figures import open_all
from granular.io import provenance, write_text


def main(snakemake, log):
    scenes, figures, plots = snakemake.input.scenes, snakemake.input.figures, snakemake.params.plots
    csv, md = snakemake.output.csv, snakemake.output.md
    sc = dict(zip([Path(p).stem for p in scenes], open_all(scenes)))
    figs = dict(zip([Path(p).stem for p in figures], open_all(figures)))
    df = summary.table(sc, summary.theory_point)
    summary.write_csv(df, csv, provenance())
    text = summary.comparison(df, figs, plots["n_sigma_agree"], plots["rel_tol_agree"], scenes=sc)
    write_text(text, md)
    log(f"summary: {len(df)} MD points -> {csv}, {md}")


if __name__ == "__main__":
    run(main, "summary")
