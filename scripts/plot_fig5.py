"""Fig. 5 (beyond the paper): measured energy fluxes over the theory's eqs. (8)-(13) evaluated at each
run's measured T_xy and T_z, vs e_p (fig3 scene) and vs N (fig4 scene).

Command line: python scripts/plot_fig5.py --scenes fig3.nc fig4.nc --theory t3.nc t4.nc --out fig5
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print):
    from granular.theory import fluxes
    names = [F.scene_name(p) for p in scenes]
    d = F.fig5_data(F.open_all(scenes), names, fluxes)
    F.save(d, pdf, png, data, F.plot_fig5)
    for n in names:
        log(f"fig5 {n}: Q_in ratio {d[f'{n}_Q_in_ratio'].values.round(3).tolist()}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log)
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
