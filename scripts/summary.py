"""Every MD point vs the model (results/summary.csv) and the paper's claims vs ours (COMPARISON.md).

Command line: python scripts/summary.py --scenes results/scenes/*.nc --figures results/figures/*.nc \
    --csv results/summary.csv --md paper_figures/COMPARISON.md
"""
import argparse
from pathlib import Path

from granular import summary as S
from granular.figures import open_all
from granular.io import provenance
from granular.workflow import log_to


def main(scenes, figures, csv, md, plots, log=print):
    sc = dict(zip([Path(p).stem for p in scenes], open_all(scenes)))
    figs = dict(zip([Path(p).stem for p in figures], open_all(figures)))
    df = S.table(sc, S.theory_point)
    S.write_csv(df, csv, provenance())
    text = S.comparison(df, figs, plots.get("n_sigma_agree", 3.0), plots.get("rel_tol_agree", 0.05), scenes=sc)
    Path(md).parent.mkdir(parents=True, exist_ok=True)
    Path(md).write_text(text)
    log(f"summary: {len(df)} MD points -> {csv}, {md}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.figures, sm.output.csv, sm.output.md, sm.params.plots, log)
elif __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenes", nargs="+", required=True)
    ap.add_argument("--figures", nargs="*", default=[])
    ap.add_argument("--csv", required=True)
    ap.add_argument("--md", required=True)
    a = ap.parse_args()
    main(a.scenes, a.figures, a.csv, a.md, {})
