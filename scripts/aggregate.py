"""Combine a scene's run files along its grid dims into results/scenes/<scene>.nc (rule ``aggregate``).

By hand: python scripts/aggregate.py [scene=fig4] [configfile=...]   (mocks the rule, scripts/_helpers.py)
"""
from _helpers import run
from granular.scenes import aggregate


def main(snakemake, log):
    p = snakemake.params
    aggregate(list(snakemake.input), p.coords, p.dims, snakemake.output[0], scene=p.scene,
              description=p.description, base=p.base, log=log)


if __name__ == "__main__":
    run(main, "aggregate", scene="fig4")
