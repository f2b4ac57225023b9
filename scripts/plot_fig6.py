"""Fig. 6 (beyond the paper): the model's fluxes checked one correction at a time (fig4 scene). For each
flux, the measured Q over the model's Q at each run's measured T_xy and T_z, for the printed model and
after each correction of granular.theory.CORRECTIONS is added in turn; and the models' T_xy, T_z
deviations from the MD.

Command line: python scripts/plot_fig6.py --scenes fig4.nc --theory fig4_theory.nc --out fig6
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print):
    from granular.theory import CORRECTIONS, fluxes
    (sc,), (th,) = F.open_all(scenes), F.open_all(theories)
    d = F.fig6_data(sc, th, fluxes, CORRECTIONS)
    F.save(d, pdf, png, data, F.plot_fig6)
    for q in F.FLUXES:
        log(f"fig6 {q} ratio, last step: {d[f'{q}_ratio'].isel(step=-1).values.round(3).tolist()}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log)
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
