# Reproduction of van der Meer & Reimann, "Temperature Anisotropy in a Driven Granular Gas".
#
#   config.yaml --(grid expansion, granular/workflow.py)--> PLAN: one run per unique physics point
#   rules/simulate.smk   numba_cache, simulate   results/runs/<family>/<point>.nc (one job per point)
#   rules/scenes.smk     aggregate               results/scenes/<scene>.nc (a scene's runs, xarray)
#                        theory                  results/theory/<scene>.nc (the model on its grid)
#   rules/figures.smk    fig1 .. fig6            paper_figures/<fig>.pdf|png (`snakemake -j2 fig3`)
#                        validity                the held-out scenes' map (not part of `all`)
#                        summary                 results/summary.csv, paper_figures/COMPARISON.md
#   rules/validation.smk validation              the engine against exact results, VALIDATION.md
#   rules/precision.smk  error_vs_runtime, cost_table   work-precision figure, COST.md
#   rules/stability.smk  stability               stiff and extreme cases, STABILITY.md
#   rules/common.smk     helpers: code fingerprints, log/benchmark paths, file names, precision jobs
import os
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

sys.path.insert(0, str(Path(workflow.basedir) / "scripts"))
from granular import workflow as wf  # noqa: E402  (pure Python: grid expansion, run merging, names)
from granular.fingerprint import fingerprint, function_fingerprint, source_fingerprint  # noqa: E402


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

# the workflow's settings have their defaults in the schema (validate() fills them in); the
# physics, control and diagnostics defaults live in granular.params (the schema describes them)
RESULTS = config["paths"]["results"]
FIGURES = config["paths"]["figures"]
PLOTS = dict(sorted(config["plots"].items()))  # params compare as text: not in the config file's order

# One Numba cache for all jobs (inherited by every job's process); the numba_cache rule fills it
# once, before any simulation, and the engine holds a file lock while compiling.
NUMBA_CACHE = os.path.abspath(f"{RESULTS}/numba_cache")
os.environ.update(NUMBA_CACHE_DIR=NUMBA_CACHE)


include: "rules/common.smk"  # code_version, logs, benchmarks, scene_file, theory_file, run_of, ...


try:
    PLAN = wf.plan(config, match_frequency=_match_frequency())
except wf.ConfigError as e:
    raise WorkflowError(f"Invalid config: {e}")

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


include: "rules/simulate.smk"  # numba_cache, simulate
include: "rules/scenes.smk"  # aggregate, theory
include: "rules/figures.smk"  # fig1 .. fig6, validity (not in all), summary
include: "rules/validation.smk"  # the engine against exact results
include: "rules/stability.smk"  # stiff and extreme cases
include: "rules/precision.smk"  # error against run time, cost table (of all the above)


rule all:
    default_target: True
    input:
        expand(f"{FIGURES}/{{fig}}.{{ext}}", fig=FIGS, ext=["pdf", "png"]),
        [scene_file(s) for s in SCENES],
        [theory_file(s) for s in SCENES],
        f"{RESULTS}/summary.csv",
        f"{FIGURES}/COMPARISON.md",
        VALIDATION_OUTPUTS,
        f"{FIGURES}/error_vs_runtime.pdf",
        f"{FIGURES}/error_vs_runtime.png",
        f"{FIGURES}/COST.md",
        STABILITY_OUTPUTS,
        f"{RESULTS}/numba_cache/warm.json",
