"""Compile the engine's Numba kernels once into NUMBA_CACHE_DIR (rule ``numba_cache``).

Later simulate jobs then only load the cache; ``granular.run.warm_jit`` holds a file lock while it
compiles, so even concurrent first compilations cannot race.

By hand: python scripts/numba_cache.py [configfile=...]   (mocks the rule, scripts/_helpers.py)
"""
import json
import os
import time

from _helpers import run


def main(snakemake, log):
    cache_dir = snakemake.params.cache_dir
    os.environ["NUMBA_CACHE_DIR"] = cache_dir
    t0 = time.time()
    from granular.run import warm_jit
    warm_jit()
    dt = time.time() - t0
    log(f"kernels compiled/loaded in {dt:.1f} s into {cache_dir}")
    with open(snakemake.output[0], "w") as fh:
        json.dump({"code_version": snakemake.params.code_version, "cache_dir": cache_dir, "seconds": round(dt, 2)}, fh)


if __name__ == "__main__":
    run(main, "numba_cache")
