# Error against run time: the theory's accuracy table, the work-precision figure and the
# cost table. Included by the Snakefile (uses PLAN, RESULTS, FIGURES, FIGS, FIGURE_SCENES).
#
#   theory_accuracy   results/theory/accuracy.nc          F, G error and time per method
#   error_vs_runtime  paper_figures/error_vs_runtime.*    (terminal target) + results/figures/error_vs_runtime.nc
#                     paper_figures/ERROR_VS_RUNTIME.md   theta's error x sqrt(job CPU s) per scene
#   cost_table        paper_figures/COST.md, COST.json    (terminal target; COST.json: the measured
#                                                         peaks the rules' resources are set from)
# Helpers (rules/common.smk): PRECISION (the config's `precision` section), error_scene_runs.


rule theory_accuracy:
    """Accuracy and cost of F and G (eqs. 8, 10) per evaluation method (scripts/theory_accuracy.py)."""
    output:
        f"{RESULTS}/theory/accuracy.nc",
    params:
        quick=bool(PRECISION["theory_accuracy_quick"]),
        code_version=code_version("theory_accuracy.py"),
    log:
        logs("theory_accuracy"),
    benchmark:
        benchmarks("theory_accuracy")
    priority: 50  # needs no engine (see rule theory)
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/theory_accuracy.py"


rule error_vs_runtime:
    """Work-precision figure: theta's relative error vs CPU time per scene; F, G error vs time per method."""
    input:
        runs=sorted({p for ps in error_scene_runs().values() for p in ps}),
        accuracy=rules.theory_accuracy.output[0],
        # the side-by-side measurement against an older tree (scripts/bench_precision.py, not a rule)
        before=[p for p in [f"{FIGURES}/PRECISION.json"] if os.path.exists(p)],
    output:
        pdf=report(f"{FIGURES}/error_vs_runtime.pdf", caption="../scripts/report/error_vs_runtime.rst",
                   category="Figures"),
        png=report(f"{FIGURES}/error_vs_runtime.png", caption="../scripts/report/error_vs_runtime.rst",
                   category="Figures"),
        data=f"{RESULTS}/figures/error_vs_runtime.nc",
        md=report(f"{FIGURES}/ERROR_VS_RUNTIME.md", category="Cost"),
    params:
        scene_runs=error_scene_runs(),
        points_per_decade=int(PRECISION["points_per_decade"]),
        code_version=code_version("plot_error_vs_runtime.py"),
    log:
        logs("error_vs_runtime"),
    benchmark:
        benchmarks("error_vs_runtime")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/plot_error_vs_runtime.py"


rule cost_table:
    """CPU time and peak memory per rule and per figure from the benchmark files (runs last)."""
    input:
        figures=expand(f"{FIGURES}/{{fig}}.pdf", fig=FIGS + ["error_vs_runtime"]),
        summary=f"{RESULTS}/summary.csv",
        other=VALIDATION_OUTPUTS + STABILITY_OUTPUTS,  # in the cone of `all`, so in the table
        numba_cache=rules.numba_cache.output[0],  # no job depends on it (rules/simulate.smk)
        runs=sorted({f"{RESULTS}/runs/{k}.nc" for s in SCENES for k in PLAN.scene_runs(s)}),  # cost breakdown
    output:
        md=report(f"{FIGURES}/COST.md", caption="../scripts/report/cost.rst", category="Cost"),
        data=f"{FIGURES}/COST.json",
    params:
        # each target's cone (and `all`: the cone of every input) is read from Snakemake's metadata
        targets={**{fig: [f"{FIGURES}/{fig}.pdf"] for fig in FIGS + ["error_vs_runtime"]},
                 "summary": [f"{RESULTS}/summary.csv"]},
        metadata=".snakemake/metadata",
        logs=logs("").removesuffix(".log"),
        benchmarks=benchmarks("").removesuffix(".tsv"),
        code_version=code_version("cost_table.py"),
    log:
        logs("cost_table"),
    benchmark:
        benchmarks("cost_table")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/cost_table.py"
