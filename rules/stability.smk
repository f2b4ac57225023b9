# Numerical-stability suite: stiff and extreme cases that must never hang and never silently lie.
# One job per case (each under its own wall-clock guard, granular/stability/runner.py), then
# results/stability/summary.nc and paper_figures/STABILITY.md.
# Config: the top-level `stability:` section (level quick|full, optional case list).
from granular.stability import runner as _stab  # noqa: E402  (pure Python; the cases import the engine lazily)

STAB = config.get("stability") or {}
STAB_LEVEL = STAB["level"] if STAB else "quick"  # validate() fills `level` in; no section: nothing runs
STAB_CASES = list(STAB.get("cases") or _stab.case_names())
_unknown_cases = [c for c in STAB_CASES if c not in _stab.CASES]
if _unknown_cases:
    raise WorkflowError(f"Invalid config: stability.cases: unknown case(s) {_unknown_cases}; "
                        f"known: {_stab.case_names()}")
# `long` cases need a long run for their full-level claim: inside `all` they run at level quick,
# and the target `stability_long` runs them at `level` (results/stability/long/, STABILITY_LONG.md)
STAB_LONG = list(STAB.get("long") or [])
try:
    STAB_CASE_LEVEL = _stab.case_levels(STAB_CASES, STAB_LEVEL, STAB_LONG)
except ValueError as e:
    raise WorkflowError(f"Invalid config: {e}")
STAB_WALL = {c: float(STAB.get("wall_s") or _stab.CASES[c]["wall"][STAB_CASE_LEVEL[c]]) for c in STAB_CASES}
STAB_WALL_LONG = {c: float(STAB.get("wall_s") or _stab.CASES[c]["wall"][STAB_LEVEL]) for c in STAB_LONG}
STABILITY_VERSION = fingerprint(Path(workflow.basedir) / "scripts/stability.py")  # summary, report


STAB_RUNNER = ("run_case", "write_case")  # granular.stability.runner functions every case job runs
# what the `stability` target (and `all`) builds: nothing without a stability section
# (the summary too: in a fresh clone the committed STABILITY.md exists, and only a missing input
# of it makes Snakemake rebuild the cases)
STABILITY_OUTPUTS = [f"{FIGURES}/STABILITY.md", f"{RESULTS}/stability/summary.nc"] if "stability" in config else []


wildcard_constraints:
    stab_case="|".join(STAB_CASES) if STAB_CASES else "^$",
    stab_long="|".join(STAB_LONG) if STAB_LONG else "^$",


localrules:
    stability,
    stability_long,


rule stability:
    """Target: the whole stability suite and its report."""
    input:
        f"{FIGURES}/STABILITY.md",


rule stability_case:
    """One stability case, run in a child process under a wall-clock guard."""
    output:
        f"{RESULTS}/stability/cases/{{stab_case}}.nc",
    params:
        case=lambda w: w.stab_case,
        level=lambda w: STAB_CASE_LEVEL[w.stab_case],
        wall_s=lambda w: STAB_WALL[w.stab_case],
        code_version=lambda w: stability_case_version(w.stab_case),
    log:
        logs(f"stability/{{stab_case}}"),
    benchmark:
        benchmarks(f"stability/{{stab_case}}")
    group:
        "stability"  # cluster only (profiles/slurm)
    threads: 1
    resources:
        mem_mb=1000,
        runtime=lambda w: int(STAB_WALL[w.stab_case] // 60) + 5,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/stability.py"


rule stability_summary:
    """All cases, one row each: results/stability/summary.nc."""
    input:
        expand(f"{RESULTS}/stability/cases/{{stab_case}}.nc", stab_case=STAB_CASES),
    output:
        f"{RESULTS}/stability/summary.nc",
    params:
        cases=STAB_CASES,
        stability_version=STABILITY_VERSION,
    log:
        logs("stability/summary"),
    benchmark:
        benchmarks("stability/summary")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/stability.py"


rule render_stability:
    """paper_figures/STABILITY.md, generated from the summary."""
    input:
        f"{RESULTS}/stability/summary.nc",
    output:
        report(f"{FIGURES}/STABILITY.md", category="Summary"),
    params:
        code_version=code_version("render_stability.py"),
    log:
        logs("stability/render"),
    benchmark:
        benchmarks("stability/render")
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/environment.yaml"
    script:
        "../scripts/render_stability.py"


rule stability_long:
    """Target (not in `all`): the `long` cases at the full level, paper_figures/STABILITY_LONG.md
    (and their summary: a fresh clone has the committed report, see STABILITY_OUTPUTS)."""
    input:
        [f"{FIGURES}/STABILITY_LONG.md", f"{RESULTS}/stability/long/summary.nc"] if STAB_LONG else [],


use rule stability_case as stability_long_case with:
    output:
        f"{RESULTS}/stability/long/{{stab_long}}.nc",
    params:
        case=lambda w: w.stab_long,
        level=STAB_LEVEL,
        wall_s=lambda w: STAB_WALL_LONG[w.stab_long],
        code_version=lambda w: stability_case_version(w.stab_long),
    log:
        logs(f"stability/long/{{stab_long}}"),
    benchmark:
        benchmarks(f"stability/long/{{stab_long}}")
    resources:
        mem_mb=1000,
        runtime=lambda w: int(STAB_WALL_LONG[w.stab_long] // 60) + 5,


use rule stability_summary as stability_long_summary with:
    input:
        expand(f"{RESULTS}/stability/long/{{stab_long}}.nc", stab_long=STAB_LONG),
    output:
        f"{RESULTS}/stability/long/summary.nc",
    params:
        cases=STAB_LONG,
        stability_version=STABILITY_VERSION,
    log:
        logs("stability/long/summary"),
    benchmark:
        benchmarks("stability/long/summary")


use rule render_stability as render_stability_long with:
    input:
        f"{RESULTS}/stability/long/summary.nc",
    output:
        report(f"{FIGURES}/STABILITY_LONG.md", category="Summary"),
    log:
        logs("stability/long/render"),
    benchmark:
        benchmarks("stability/long/render")
