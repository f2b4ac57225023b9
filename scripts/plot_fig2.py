"""Fig. 2: v_x, v_y, v_z distributions in the layer, Gaussian fits, widths vs layer T_i and kurtosis.

By hand: python scripts/plot_fig2.py [configfile=...]   (mocks rule ``fig2``, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    (sc,), (th,) = figures.open_all(snakemake.input.scenes), figures.open_all(snakemake.input.theory)
    d = figures.save_outputs(snakemake.output, figures.fig2_data(sc, th), figures.plot_fig2)
    for c in "xyz":
        log(f"v_{c}: fitted width^2 {float(d[f'width2_{c}']):.4g}, layer T {float(d.get(f'T_layer_{c}', float('nan'))):.4g},"
            f" kurtosis {float(d[f'kurtosis_{c}']):.3f}")


if __name__ == "__main__":
    run(main, "fig2")
