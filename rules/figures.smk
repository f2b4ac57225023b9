# One rule per figure (paper_figures/<fig>.pdf|png, results/figures/<fig>.nc; terminal targets),
# the figures whose scenes the config lacks (they fail by name), and the summary
# (results/summary.csv, paper_figures/COMPARISON.md).


# `snakemake -j2 validity` (the figure rule of the validity map, not part of `all`) runs the
# held-out scenes of `validity_scenes:` and their theory.
for _fig in FIGS + VALIDITY_FIGS:

    rule:
        name:
            _fig
        input:
            **figure_rule_io(_fig),
        output:
            pdf=report(f"{FIGURES}/{_fig}.pdf", caption=f"../scripts/report/{_fig}.rst", category="Figures"),
            png=report(f"{FIGURES}/{_fig}.png", caption=f"../scripts/report/{_fig}.rst", category="Figures"),
            data=f"{RESULTS}/figures/{_fig}.nc",
            **({"md": report(f"{FIGURES}/VALIDITY.md", category="Summary")} if _fig == "validity" else {}),
        params:
            fig=_fig,
            plots=PLOTS,
            code_version=code_version(f"plot_{_fig}.py"),
        log:
            logs(_fig),
        benchmark:
            benchmarks(_fig)
        threads: 1
        resources:
            mem_mb=1000,
            runtime=10,
        conda:
            "../envs/environment.yaml"
        script:
            "../scripts/plot_{params.fig}.py"


for _fig, _missing in MISSING_SCENES.items():

    rule:
        """Asked for by name while its scenes are missing: fail with a message that names them."""
        name:
            _fig
        input:
            lambda w, fig=_fig, missing=_missing: wf.missing_scenes_error(fig, missing, SCENES),
        output:
            f"{FIGURES}/{_fig}.pdf",
            f"{FIGURES}/{_fig}.png",
        localrule: True
        shell:
            "false"


rule summary:
    """Every MD point against the theory: results/summary.csv and paper_figures/COMPARISON.md."""
    input:
        scenes=[scene_file(s) for s in SCENES],
        theory=[theory_file(s) for s in SCENES],
        figures=[f"{RESULTS}/figures/{fig}.nc" for fig in FIGS],
    output:
        csv=report(f"{RESULTS}/summary.csv", category="Summary"),
        md=report(f"{FIGURES}/COMPARISON.md", category="Summary"),
    params:
        scenes=SCENES,
        figures=FIGS,
        plots=PLOTS,
        code_version=code_version("summary.py"),
    log:
        logs("summary"),
    benchmark:
        benchmarks("summary")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/summary.py"
