"""Run one engine-validation scene (granular.validation) and write results/validation/<scene>.nc.

Rules ``validation_scene`` (params.scene: elastic | haff | gravity | plate) and ``validation_speed``
(scene speed); params.settings is that scene's section of ``validation:`` in the config.

By hand: python scripts/validate.py [vscene=haff] [configfile=...]   (mocks rule ``validation_scene``;
the speed scene's rule is ``validation_speed``)
"""
from _helpers import run
from granular import validation
from granular.io import provenance, write_netcdf


def main(snakemake, log):
    from granular.run import warm_jit
    warm_jit()
    scene, settings = snakemake.params.scene, dict(snakemake.params.settings)
    log(f"validation scene {scene}: {settings}")
    if scene == "speed":
        ds = validation.scene_speed(settings)
        for phi, c in zip(ds["phi"].values, ds["collisions_per_s"].values):
            log(f"  N = {ds.attrs['N']}, phi = {phi:g}: {c:.4g} collisions/s")
    else:
        ds = validation.SCENES[scene](settings)
        for c in validation.read_checks(ds):
            log(f"  {validation.status(c)}  {c['name']}: {c['value']:.4g} ({c['op']} {c['tolerance']:g})")
    ds.attrs.update(scene=scene, **provenance(), engine_version=snakemake.params.code_version,
                    validation_version=snakemake.params.validation_version)
    write_netcdf(ds, snakemake.output[0])


if __name__ == "__main__":
    run(main, "validation_scene", vscene="haff")
