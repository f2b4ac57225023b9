"""Render paper_figures/STABILITY.md from results/stability/summary.nc (rule ``render_stability``).

Command line: python scripts/render_stability.py SUMMARY.nc OUT.md
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from granular.stability.report import render_markdown  # noqa: E402
from granular.io import write_text  # noqa: E402
from granular.workflow import log_to  # noqa: E402


def render(summary, out, log=print):
    import xarray as xr
    with xr.open_dataset(summary) as ds:
        text = render_markdown(ds.load())
    write_text(text, out)
    log(f"{out}: {text.count(chr(10))} lines")


if "snakemake" in globals():
    with log_to(snakemake.log[0]) as log:  # noqa: F821
        render(snakemake.input[0], snakemake.output[0], log)  # noqa: F821
elif __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("summary")
    ap.add_argument("out")
    a = ap.parse_args()
    render(a.summary, a.out)
