# A scene's runs combined along its grid dims (results/scenes/<scene>.nc), and the model on the
# scene's theory grid (results/theory/<scene>.nc).


rule aggregate:
    """Combine a scene's run files along its grid dims into one dataset."""
    input:
        lambda w: [f"{RESULTS}/runs/{key}.nc" for key in PLAN.scene_runs(w.scene)],
    output:
        scene_file("{scene}"),
    params:
        scene=lambda w: w.scene,
        dims=lambda w: PLAN.scenes[w.scene].dims,
        coords=lambda w: [c for c, _ in PLAN.scenes[w.scene].points],
        description=lambda w: PLAN.scenes[w.scene].description,
        base=lambda w: PLAN.scenes[w.scene].base,
        code_version=code_version("aggregate.py"),
    log:
        logs(f"aggregate/{{scene}}"),
    benchmark:
        benchmarks(f"aggregate/{{scene}}")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/aggregate.py"


rule theory:
    """The model on the scene's theory grid: as printed (eqs. 4, 5, 8-13) and the scene's other models."""
    output:
        theory_file("{scene}"),
    params:
        scene=lambda w: w.scene,
        grid=lambda w: PLAN.scenes[w.scene].theory_grid,
        models=lambda w: PLAN.scenes[w.scene].theory_models,
        corrections=lambda w: PLAN.scenes[w.scene].theory_corrections,
        code_version=code_version("theory.py"),
    log:
        logs(f"theory/{{scene}}"),
    benchmark:
        benchmarks(f"theory/{{scene}}")
    priority: 50  # needs no engine: fills the second core while numba_cache compiles
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/theory.py"
