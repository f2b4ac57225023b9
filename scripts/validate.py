"""Run one engine-validation scene (granular.validation) and write results/validation/<scene>.nc.

From Snakemake (rules ``validation_scene`` / ``validation_speed``): ``snakemake.params.scene``
(elastic | haff | gravity | plate | speed) and ``snakemake.params.settings`` (that scene's
section of ``validation:`` in config.yaml, plain values); output ``snakemake.output[0]``.

Command line: python scripts/validate.py SCENE --config config.yaml --out results/validation/SCENE.nc
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from granular import validation as V  # noqa: E402
from granular.io import provenance, write_netcdf  # noqa: E402
from granular.workflow import log_to  # noqa: E402


def main(scene, settings, out, versions=None, log=print):
    from granular.run import warm_jit
    warm_jit()
    log(f"validation scene {scene}: {settings}")
    if scene == "speed":
        ds = V.scene_speed(settings)
        for phi, c in zip(ds["phi"].values, ds["collisions_per_s"].values):
            log(f"  N = {ds.attrs['N']}, phi = {phi:g}: {c:.4g} collisions/s")
    else:
        ds = V.SCENES[scene](settings)
        for c in V.read_checks(ds):
            log(f"  {V.status(c)}  {c['name']}: {c['value']:.4g} ({c['op']} {c['tolerance']:g})")
    ds.attrs.update(scene=scene, **provenance(), **(versions or {}))
    write_netcdf(ds, out)


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.params.scene, dict(sm.params.settings), sm.output[0],
             {"engine_version": sm.params.code_version, "validation_version": sm.params.validation_version}, log)
elif __name__ == "__main__":
    import yaml
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", choices=sorted(V.SCENES) + ["speed"])
    ap.add_argument("--config", default="config.yaml")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    main(a.scene, yaml.safe_load(open(a.config))["validation"][a.scene], a.out)
