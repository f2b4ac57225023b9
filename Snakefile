# Reproduction of van der Meer & Reimann, "Temperature Anisotropy in a Driven Granular Gas".
#
#   config.yaml --(grid expansion, granular/workflow.py)--> one run per unique physics point
#   simulate   results/runs/<drive>/<point>.nc       (event-driven MD, one job per point)
#   aggregate  results/scenes/<scene>.nc             (xarray: a scene's runs along its grid dims)
#   theory     results/theory/<scene>.nc             (the paper's model on the scene's grid)
#   fig1..5    paper_figures/<fig>.pdf|png           (terminal targets: `snakemake -j2 fig3`)
#   summary    results/summary.csv, paper_figures/COMPARISON.md
import os
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

sys.path.insert(0, str(Path(workflow.basedir) / "scripts"))
from granular import workflow as wf  # noqa: E402  (pure Python: grid expansion, run merging, names)
from granular.fingerprint import fingerprint  # noqa: E402


def code_version(script):
    """A rule's code fingerprint: its script and every granular module that script imports, as
    normalised syntax trees (comments, docstrings and formatting do not count). Passed as a param,
    so an edited function reruns exactly the rules whose code imports it; the profiles drop
    Snakemake's own `code` trigger, which reruns on any edit of a script file."""
    return fingerprint(Path(workflow.basedir) / "scripts" / script)


# A --configfile replaces config.yaml; it is never merged into it (the scenes would mix). That is
# what --replace-workflow-config asks for, but Snakemake 9.27 does not pass that flag on to cluster
# jobs, which then re-read config.yaml under the given file and compute other params (seen with
# profiles/slurm). Skipping the directive when a config file is given acts the same in every process.
if not workflow.overwrite_configfiles:

    configfile: "config.yaml"


try:
    validate(config, "scripts/schemas/config.schema.yaml")
except WorkflowError:  # one line naming the key, instead of Snakemake's dump of the whole schema
    raise WorkflowError(wf.schema_error(config, Path(workflow.basedir) / "scripts/schemas/config.schema.yaml"))

RESULTS = config.get("paths", {}).get("results", "results")
FIGURES = config.get("paths", {}).get("figures", "paper_figures")
PLOTS = {"min_count_frac": 1e-3, "max_rel_err": 0.1, "n_sigma_agree": 3.0, "rel_tol_agree": 0.05}
PLOTS.update(config.get("plots", {}))

# One Numba cache for all jobs (inherited by every job's process); the numba_cache rule fills it
# once, before any simulation, and the engine holds a file lock while compiling.
NUMBA_CACHE = os.path.abspath(f"{RESULTS}/numba_cache")
os.environ.update(NUMBA_CACHE_DIR=NUMBA_CACHE)


include: "rules/common.smk"  # _match_frequency, scene_file, theory_file, run_of, figure_rule_io


try:
    PLAN = wf.plan(config, match_frequency=_match_frequency())
except wf.ConfigError as e:
    raise WorkflowError(f"Invalid config: {e}")

ENGINE_VERSION = code_version("simulate.py")
SCENES = [s for s, sc in PLAN.scenes.items() if not sc.held_out]  # `all` and the summary
VALIDITY_SCENES = [s for s, sc in PLAN.scenes.items() if sc.held_out]  # target `validity` only
FIGURE_SCENES = {  # which scenes each figure plots; a figure is built if all its scenes exist
    "fig1": ["fig1a", "fig1b"],
    "fig2": ["fig2"],
    "fig3": ["fig3", "fig3_inset"],
    "fig4": ["fig4"],
    "fig5": ["fig3", "fig4"],
    "fig6": ["fig4"],  # beyond the paper: the flux ablation of the corrected model
}
FIGS = [fig for fig, need in FIGURE_SCENES.items() if all(s in SCENES for s in need)]
MISSING_SCENES = {fig: [s for s in need if s not in SCENES] for fig, need in FIGURE_SCENES.items()
                  if fig not in FIGS}
VALIDITY_FIGS = ["validity"] if VALIDITY_SCENES else []
FIGURE_SCENES["validity"] = VALIDITY_SCENES
for _fig, _missing in MISSING_SCENES.items():
    _stale = [p for p in (f"{FIGURES}/{_fig}.png", f"{FIGURES}/{_fig}.pdf") if os.path.exists(p)]
    logger.warning(f"{_fig} is left out of `all`: the config has no scene {', '.join(_missing)}"
                   + (f" ({', '.join(_stale)} left from an earlier run)" if _stale else ""))


wildcard_constraints:
    scene="|".join(PLAN.scenes) if PLAN.scenes else "^$",
    family="[A-Za-z-]+",
    point="[^/]+",


localrules:
    all,


rule all:
    default_target: True
    input:
        expand(f"{FIGURES}/{{fig}}.{{ext}}", fig=FIGS, ext=["pdf", "png"]),
        [scene_file(s) for s in SCENES],
        [theory_file(s) for s in SCENES],
        f"{RESULTS}/summary.csv",
        f"{FIGURES}/COMPARISON.md",
        lambda w: VALIDATION_OUTPUTS,  # rules/validation.smk (included below)
        f"{FIGURES}/error_vs_runtime.pdf",  # rules/errors.smk (included below)
        f"{FIGURES}/error_vs_runtime.png",
        f"{FIGURES}/COST.md",
        lambda w: STABILITY_OUTPUTS,  # rules/stability.smk (included below)
        f"{RESULTS}/numba_cache/warm.json",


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
        f"{RESULTS}/logs/numba_cache.log",
    benchmark:
        f"{RESULTS}/benchmarks/numba_cache.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "envs/environment.yaml"
    script:
        "scripts/numba_cache.py"


rule simulate:
    """One event-driven MD run: the physics point named by the path, the scenes' merged needs."""
    output:
        f"{RESULTS}/runs/{{family}}/{{point}}.nc",
    params:
        physics=lambda w: run_of(w).physics,
        control=lambda w: run_of(w).control,
        diagnostics=lambda w: run_of(w).diagnostics,
        code_version=ENGINE_VERSION,
    log:
        f"{RESULTS}/logs/simulate/{{family}}/{{point}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/simulate/{{family}}/{{point}}.tsv"
    group:
        "simulate"  # cluster only: profiles/slurm submits several runs per SLURM job
    threads: 1
    resources:
        mem_mb=1000,
        runtime=lambda w: wf.runtime_minutes(run_of(w).control),
    conda:
        "envs/environment.yaml"
    script:
        "scripts/simulate.py"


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
        f"{RESULTS}/logs/aggregate/{{scene}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/aggregate/{{scene}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "envs/environment.yaml"
    script:
        "scripts/aggregate.py"


rule theory:
    """The paper's model (eqs. 4, 5, 8-13) on the scene's theory grid."""
    output:
        theory_file("{scene}"),
    params:
        scene=lambda w: w.scene,
        grid=lambda w: PLAN.scenes[w.scene].theory_grid,
        models=lambda w: PLAN.scenes[w.scene].theory_models,
        code_version=code_version("theory.py"),
    log:
        f"{RESULTS}/logs/theory/{{scene}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/theory/{{scene}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "envs/environment.yaml"
    script:
        "scripts/theory.py"


# `snakemake -j2 validity` (the figure rule of the validity map, not part of `all`) runs the
# held-out scenes of `validity_scenes:` and their theory.
for _fig in FIGS + VALIDITY_FIGS:

    rule:
        name:
            _fig
        input:
            **figure_rule_io(_fig),
        output:
            pdf=report(f"{FIGURES}/{_fig}.pdf", caption=f"scripts/report/{_fig}.rst", category="Figures"),
            png=report(f"{FIGURES}/{_fig}.png", caption=f"scripts/report/{_fig}.rst", category="Figures"),
            data=f"{RESULTS}/figures/{_fig}.nc",
            **({"md": report(f"{FIGURES}/VALIDITY.md", category="Summary")} if _fig == "validity" else {}),
        params:
            fig=_fig,
            plots=PLOTS,
            code_version=code_version(f"plot_{_fig}.py"),
        log:
            f"{RESULTS}/logs/{_fig}.log",
        benchmark:
            f"{RESULTS}/benchmarks/{_fig}.tsv"
        threads: 1
        resources:
            mem_mb=1000,
            runtime=10,
        conda:
            "envs/environment.yaml"
        script:
            "scripts/plot_{params.fig}.py"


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
        f"{RESULTS}/logs/summary.log",
    benchmark:
        f"{RESULTS}/benchmarks/summary.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    conda:
        "envs/environment.yaml"
    script:
        "scripts/summary.py"


include: "rules/validation.smk"
include: "rules/errors.smk"
include: "rules/stability.smk"
