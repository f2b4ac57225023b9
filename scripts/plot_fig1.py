"""Fig. 1: T_x(z), T_y(z), T_z(z) (solid, error bands) and their downward-moving versions (dashed).

Rule ``fig1``: inputs scenes=[fig1a, fig1b], theory=[...]; outputs pdf, png, data (sidecar netCDF).
By hand: python scripts/plot_fig1.py [configfile=...]   (mocks the rule, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    plots = snakemake.params.plots
    d = figures.fig1_data(figures.open_all(snakemake.input.scenes), figures.open_all(snakemake.input.theory),
                          plots["min_count_frac"], plots["max_rel_err"])
    figures.save_outputs(snakemake.output, d, figures.plot_fig1)
    log(f"fig1: valid up to z = {d['z_max_valid'].values} m; theta = {d['theta_md'].values}")


if __name__ == "__main__":
    run(main, "fig1")
