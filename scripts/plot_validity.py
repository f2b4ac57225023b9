"""Validity map (beyond the paper): each model's T_xy and T_z deviation from the MD at every point of
the held-out scenes (validity_*), with the Knudsen points (few pair collisions between plate hits) marked.

Command line: python scripts/plot_validity.py --scenes validity_a.nc ... --theory ta.nc ... --out validity
"""
from granular import figures as F
from granular.workflow import cli_figure_args, log_to


def main(scenes, theories, pdf, png, data, plots, log=print, md=None):
    names = [F.scene_name(p) for p in scenes]
    d = F.validity_data(F.open_all(scenes), F.open_all(theories), names)
    F.save(d, pdf, png, data, F.plot_validity)
    if md:
        from granular.io import write_text
        from granular.summary import validity_markdown
        write_text(validity_markdown(d, plots.get("rel_tol_agree", 0.05)), md)
    for m in d["model"].values:
        log(f"validity {m}: T_xy dev {d['T_xy_dev'].sel(model=m).values.round(3).tolist()}, "
            f"T_z dev {d['T_z_dev'].sel(model=m).values.round(3).tolist()}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.input.scenes, sm.input.theory, sm.output.pdf, sm.output.png, sm.output.data, sm.params.plots, log,
             md=sm.output.get("md"))
elif __name__ == "__main__":
    main(**cli_figure_args(__doc__))
