"""Fig. 1: T_x(z), T_y(z), T_z(z) (solid, error bands) and their downward-moving versions (dashed).

Snakemake: inputs scenes=[fig1a, fig1b], theory=[...]; outputs pdf, png, data (sidecar netCDF).
Command line: python scripts/plot_fig1.py --scenes a.nc b.nc --theory ta.nc tb.nc --out fig1
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print):
    d = F.fig1_data(F.open_all(scenes), F.open_all(theories), plots["min_count_frac"], plots["max_rel_err"])
    F.save(d, pdf, png, data, F.plot_fig1)
    log(f"fig1: valid up to z = {d['z_max_valid'].values} m; theta = {d['theta_md'].values}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log)
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
