"""Fig. 5 (beyond the paper): measured energy fluxes over the theory's eqs. (8)-(13) evaluated at each
run's measured T_xy and T_z, vs e_p (fig3 scene) and vs N (fig4 scene).

By hand: python scripts/plot_fig5.py [configfile=...]   (mocks rule ``fig5``, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    from granular.theory import fluxes
    names = [figures.scene_name(p) for p in snakemake.input.scenes]
    d = figures.save_outputs(snakemake.output, figures.fig5_data(figures.open_all(snakemake.input.scenes), names, fluxes),
                    figures.plot_fig5)
    for n in names:
        log(f"fig5 {n}: Q_in ratio {d[f'{n}_Q_in_ratio'].values.round(3).tolist()}")


if __name__ == "__main__":
    run(main, "fig5")
