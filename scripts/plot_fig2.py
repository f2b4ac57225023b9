"""Fig. 2: v_x, v_y, v_z distributions in the layer, Gaussian fits, widths vs layer T_i and kurtosis.

Command line: python scripts/plot_fig2.py --scenes fig2.nc --theory fig2_theory.nc --out fig2
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print):
    (sc,), (th,) = F.open_all(scenes), F.open_all(theories)
    d = F.fig2_data(sc, th)
    F.save(d, pdf, png, data, F.plot_fig2)
    for c in "xyz":
        log(f"v_{c}: fitted width^2 {float(d[f'width2_{c}']):.4g}, layer T {float(d.get(f'T_layer_{c}', float('nan'))):.4g},"
            f" kurtosis {float(d[f'kurtosis_{c}']):.3f}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log)
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
