"""Render paper_figures/STABILITY.md from results/stability/summary.nc (rule ``render_stability``;
also STABILITY_LONG.md from results/stability/long/summary.nc).

By hand: python scripts/render_stability.py [configfile=...]   (mocks the rule, scripts/_helpers.py)
"""
from _helpers import run
from granular.io import write_text
from granular.stability.report import render_markdown


def main(snakemake, log):
    import xarray as xr
    with xr.open_dataset(snakemake.input[0]) as ds:
        text = render_markdown(ds.load(), source=snakemake.input[0])
    write_text(text, snakemake.output[0])
    log(f"{snakemake.output[0]}: {text.count(chr(10))} lines")


if __name__ == "__main__":
    run(main, "render_stability")
