"""Fig. 4: T_xy and T_z vs N (theory lines on a dense N grid, MD symbols), log-log inset, T_xy's peak.

By hand: python scripts/plot_fig4.py [configfile=...]   (mocks rule ``fig4``, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    (sc,), (th,) = figures.open_all(snakemake.input.scenes), figures.open_all(snakemake.input.theory)
    d = figures.save_outputs(snakemake.output, figures.fig4_data(sc, th), figures.plot_fig4)
    log(f"fig4: T_xy peak at N = {float(d['N_peak_theory'])} (theory), {float(d['N_peak_md'])} (MD)")


if __name__ == "__main__":
    run(main, "fig4")
