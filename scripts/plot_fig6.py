"""Fig. 6 (beyond the paper): the model's fluxes checked one correction at a time (fig4 scene). For each
flux, the measured Q over the model's Q at each run's measured T_xy and T_z, for the printed model and
after each correction of granular.theory.CORRECTIONS is added in turn; and the models' T_xy, T_z
deviations from the MD.

By hand: python scripts/plot_fig6.py [configfile=...]   (mocks rule ``fig6``, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    from granular.theory import CORRECTIONS, fluxes
    (sc,), (th,) = figures.open_all(snakemake.input.scenes), figures.open_all(snakemake.input.theory)
    d = figures.save_outputs(snakemake.output, figures.fig6_data(sc, th, fluxes, CORRECTIONS), figures.plot_fig6)
    for q in figures.FLUXES:
        log(f"fig6 {q} ratio, last step: {d[f'{q}_ratio'].isel(step=-1).values.round(3).tolist()}")


if __name__ == "__main__":
    run(main, "fig6")
