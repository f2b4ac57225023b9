# Helper functions of the Snakefile (kept apart from the rules, as `snakemake --lint` asks once
# the workflow has more than one file). Included by the Snakefile before PLAN is computed; they
# use the Snakefile's globals (config, RESULTS, PLAN, FIGURE_SCENES, wf) when called.


def code_version(script):
    """A rule's code fingerprint: its script and every granular module that script imports, as
    normalised syntax trees (comments, docstrings and formatting do not count). Passed as a param,
    so an edited function reruns exactly the rules whose code imports it; the profiles drop
    Snakemake's own `code` trigger, which reruns on any edit of a script file."""
    return fingerprint(Path(workflow.basedir) / "scripts" / script)


def stability_case_version(case):
    """A case reruns when the code it exercises changes: its own function and what that uses
    (granular.fingerprint.function_fingerprint), the runner, and, for the bad-input cases, the
    command line they run (scripts/simulate.py)."""
    fn = _stab.CASES[case]["fn"]
    parts = [function_fingerprint(fn.__module__, fn.__name__),
             source_fingerprint(Path(workflow.basedir) / "scripts/stability.py")]
    parts += [function_fingerprint(_stab.__name__, name, exclude=("CASES",)) for name in STAB_RUNNER]
    if _stab.CASES[case]["group"] == "input":
        parts.append(code_version("simulate.py"))
    return "-".join(parts)


def logs(name):
    """The log file of a job: results/logs/<name>.log."""
    return f"{RESULTS}/logs/{name}.log"


def benchmarks(name):
    """The benchmark file of a job: results/benchmarks/<name>.tsv (read by the cost table)."""
    return f"{RESULTS}/benchmarks/{name}.tsv"


def _match_frequency():
    """granular.theory.match_frequency, or None (dry runs before the theory exists)."""
    scenes = {**config["scenes"], **(config.get("validity_scenes") or {})}
    if not any("match_frequency" in sc for sc in scenes.values()):
        return None
    try:
        from granular.theory import match_frequency
    except ImportError as e:
        logger.warning(f"granular.theory not importable ({e}); match_frequency scenes use ref_f")
        return None
    return wf.cached(match_frequency, f"{RESULTS}/.cache/match_frequency.json", wf.theory_version())


def scene_file(scene):
    return f"{RESULTS}/scenes/{scene}.nc"


def theory_file(scene):
    return f"{RESULTS}/theory/{scene}.nc"


def run_of(w):
    key = f"{w.family}/{w.point}"
    if key not in PLAN.runs:
        raise WorkflowError(f"no scene of the config needs the run {key}")
    return PLAN.runs[key]


def figure_rule_io(fig):
    """Inputs of a figure rule: its scenes' aggregates and theory files."""
    need = FIGURE_SCENES[fig]
    return {"scenes": [scene_file(s) for s in need], "theory": [theory_file(s) for s in need]}


# rules/precision.smk (work-precision figure, cost table): its config section and its jobs' files
PRECISION = config["precision"]  # defaults: the schema


def _run_file(key):
    return f"{RESULTS}/runs/{key}.nc"


def error_scene_runs():
    """scene -> its run files (every scene of the plan; the figure picks a representative run)."""
    return {s: [_run_file(k) for k in PLAN.scene_runs(s)] for s in sorted(SCENES)}  # sorted: params stable
