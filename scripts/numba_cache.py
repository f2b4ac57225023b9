"""Compile the engine's Numba kernels once into NUMBA_CACHE_DIR (rule ``numba_cache``).

Later simulate jobs then only load the cache; ``granular.run.warm_jit`` holds a file lock while it
compiles, so even concurrent first compilations cannot race.
"""
import argparse
import json
import os
import time

from granular.workflow import log_to


def main(out, code_version, cache_dir, log=print):
    os.environ["NUMBA_CACHE_DIR"] = cache_dir
    t0 = time.time()
    from granular.run import warm_jit
    warm_jit()
    dt = time.time() - t0
    log(f"kernels compiled/loaded in {dt:.1f} s into {cache_dir}")
    with open(out, "w") as fh:
        json.dump({"code_version": code_version, "cache_dir": cache_dir, "seconds": round(dt, 2)}, fh)


if "snakemake" in globals():
    with log_to(snakemake.log[0]) as log:  # noqa: F821
        main(snakemake.output[0], snakemake.params.code_version, snakemake.params.cache_dir, log)  # noqa: F821
elif __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("--cache-dir", default=os.environ.get("NUMBA_CACHE_DIR", "results/numba_cache"))
    a = ap.parse_args()
    from granular.fingerprint import fingerprint
    main(a.out, fingerprint(__file__), os.path.abspath(a.cache_dir))
