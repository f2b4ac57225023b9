"""Validity map (beyond the paper): each model's T_xy and T_z deviation from the MD at every point of
the held-out scenes (validity_*), with the Knudsen points (few pair collisions between plate hits) marked.

By hand: python scripts/plot_validity.py [configfile=...]   (mocks rule ``validity``, scripts/_helpers.py)
"""
from _helpers import run
from granular import figures


def main(snakemake, log):
    scenes = snakemake.input.scenes
    names = [figures.scene_name(p) for p in scenes]
    d = figures.save_outputs(snakemake.output,
                    figures.validity_data(figures.open_all(scenes), figures.open_all(snakemake.input.theory), names),
                    figures.plot_validity)
    if snakemake.output.get("md"):
        from granular.io import write_text
        from granular.summary import validity_markdown
        write_text(validity_markdown(d, snakemake.params.plots["rel_tol_agree"]), snakemake.output.md)
    for m in d["model"].values:
        log(f"validity {m}: T_xy dev {d['T_xy_dev'].sel(model=m).values.round(3).tolist()}, "
            f"T_z dev {d['T_z_dev'].sel(model=m).values.round(3).tolist()}")


if __name__ == "__main__":
    run(main, "validity")
