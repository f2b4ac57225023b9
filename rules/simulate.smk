# The simulations: the engine's JIT cache, then one event-driven MD run per unique physics point
# (results/runs/<family>/<point>.nc). Uses PLAN, run_of, code_version, logs, benchmarks.


rule numba_cache:
    """Compile the engine's Numba kernels into NUMBA_CACHE_DIR (part of `all`). No job depends on
    it: every simulation compiles or loads the kernels itself under the engine's file lock, so two
    jobs never race, and a job depending on this one would be hidden by Snakemake whenever this
    rule reruns for changed params (then only this job is planned; seen with Snakemake 9.27)."""
    output:
        f"{RESULTS}/numba_cache/warm.json",
    params:
        code_version=code_version("numba_cache.py"),
        cache_dir=NUMBA_CACHE,
    log:
        logs("numba_cache"),
    benchmark:
        benchmarks("numba_cache")
    priority: 100  # first: the one compile in a fresh clone, while the other core runs theory
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/numba_cache.py"


rule simulate:
    """One event-driven MD run: the physics point named by the path, the scenes' merged needs."""
    output:
        f"{RESULTS}/runs/{{family}}/{{point}}.nc",
    params:
        physics=lambda w: run_of(w).physics,
        control=lambda w: run_of(w).control,
        diagnostics=lambda w: run_of(w).diagnostics,
        code_version=code_version("simulate.py"),
    log:
        logs(f"simulate/{{family}}/{{point}}"),
    benchmark:
        benchmarks(f"simulate/{{family}}/{{point}}")
    group:
        "simulate"  # cluster only: profiles/slurm submits several runs per SLURM job
    threads: 1
    resources:
        mem_mb=1000,  # the default: 3.4 x the measured peak (COST.json: 294 MB; 639 MB while the profiles held theta to 2 ms)
        runtime=lambda w: wf.runtime_minutes(run_of(w).control),
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/simulate.py"
