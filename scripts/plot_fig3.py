"""Fig. 3: theta = T_xy/T_z vs e_p (MD for each N, eq. 11 solid, eq. 11a dashed); inset theta vs sigma.

By hand: python scripts/plot_fig3.py [configfile=...]   (mocks rule ``fig3``, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    (sc, inset), (th, th_inset) = figures.open_all(snakemake.input.scenes), figures.open_all(snakemake.input.theory)
    d = figures.save_outputs(snakemake.output, figures.fig3_data(sc, th, inset, th_inset), figures.plot_fig3)
    log(f"fig3: theta_md = {d['theta_md'].values.round(4).tolist()}")


if __name__ == "__main__":
    run(main, "fig3")
