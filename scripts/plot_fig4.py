"""Fig. 4: T_xy and T_z vs N (theory lines on a dense N grid, MD symbols), log-log inset, T_xy's peak.

Command line: python scripts/plot_fig4.py --scenes fig4.nc --theory fig4_theory.nc --out fig4
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print):
    (sc,), (th,) = F.open_all(scenes), F.open_all(theories)
    d = F.fig4_data(sc, th)
    F.save(d, pdf, png, data, F.plot_fig4)
    log(f"fig4: T_xy peak at N = {float(d['N_peak_theory'])} (theory), {float(d['N_peak_md'])} (MD)")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log)
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
