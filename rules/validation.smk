# Engine validation against exact hard-sphere results, included by the Snakefile.
#
#   validation_scene   results/validation/{elastic,haff,gravity,plate}.nc   (granular.validation)
#   validation_speed   results/validation/speed.nc     (collisions/s, N = 32000; scripts/bench_engine.py)
#   validation_report  paper_figures/validation.pdf|png, paper_figures/VALIDATION.md
#   validation         the target: all of the above (also part of `all`)
#
# Settings and tolerances: the `validation:` section of config.yaml (schema-checked). Uses RESULTS,
# FIGURES and code_version() (rules/common.smk).

VALIDATION = config.get("validation", {})
VALIDATION_SCENES = [s for s in ("elastic", "haff", "gravity", "plate") if s in VALIDATION]
VALIDATION_VERSION = fingerprint("validation")  # the module and what it imports
VALIDATION_DIR = f"{RESULTS}/validation"

# what the `validation` target (and `all`) builds: nothing without a validation section
VALIDATION_OUTPUTS = (
    [f"{FIGURES}/validation.pdf", f"{FIGURES}/validation.png", f"{FIGURES}/VALIDATION.md"]
    if VALIDATION_SCENES or "speed" in VALIDATION
    else []
)


localrules:
    validation,


rule validation:
    """Target: every validation scene, the speed benchmark, the figure and VALIDATION.md."""
    input:
        VALIDATION_OUTPUTS,


rule validation_scene:
    """One validation scene against its exact reference (checks stored in the file)."""
    output:
        f"{VALIDATION_DIR}/{{vscene}}.nc",
    wildcard_constraints:
        vscene="|".join(VALIDATION_SCENES) if VALIDATION_SCENES else "^$",
    params:
        scene=lambda w: w.vscene,
        settings=lambda w: dict(sorted(VALIDATION[w.vscene].items())),  # key order must not rerun
        code_version=code_version("validate.py"),
        validation_version=VALIDATION_VERSION,
    log:
        logs(f"validation/{{vscene}}"),
    benchmark:
        benchmarks(f"validation/{{vscene}}")
    group:
        "validation"  # cluster only (profiles/slurm)
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/validate.py"


rule validation_speed:
    """Collisions per CPU second on the standard system. threads: 2, so under -j2 the benchmark
    has the machine to itself."""
    output:
        f"{VALIDATION_DIR}/speed.nc",
    params:
        scene="speed",
        settings=dict(sorted(VALIDATION.get("speed", {}).items())),
        code_version=code_version("validate.py"),
        validation_version=VALIDATION_VERSION,
    log:
        logs("validation/speed"),
    benchmark:
        benchmarks("validation/speed")
    threads: 2
    resources:
        mem_mb=1500,  # ~2 x the measured peak (483-508 MB: the N = 32000 state)
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/validate.py"


rule validation_report:
    """The validation figure (one panel per scene) and VALIDATION.md, generated from the results."""
    input:
        scenes=[f"{VALIDATION_DIR}/{s}.nc" for s in VALIDATION_SCENES],
        speed=[f"{VALIDATION_DIR}/speed.nc"] if "speed" in VALIDATION else [],
    output:
        pdf=report(f"{FIGURES}/validation.pdf", caption="../scripts/report/validation.rst", category="Validation"),
        png=report(f"{FIGURES}/validation.png", caption="../scripts/report/validation.rst", category="Validation"),
        md=report(f"{FIGURES}/VALIDATION.md", category="Validation"),
    params:
        code_version=code_version("plot_validation.py"),
    log:
        logs("validation/report"),
    benchmark:
        benchmarks("validation/report")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/plot_validation.py"
