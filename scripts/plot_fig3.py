"""Fig. 3: theta = T_xy/T_z vs e_p (MD for each N, eq. 11 solid, eq. 11a dashed); inset theta vs sigma.

Command line: python scripts/plot_fig3.py --scenes fig3.nc fig3_inset.nc --theory t3.nc t3i.nc --out fig3
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print):
    (sc, inset), (th, th_inset) = F.open_all(scenes), F.open_all(theories)
    d = F.fig3_data(sc, th, inset, th_inset)
    F.save(d, pdf, png, data, F.plot_fig3)
    log(f"fig3: theta_md = {d['theta_md'].values.round(4).tolist()}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log)
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
