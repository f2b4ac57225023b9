# Helpers of rules/errors.smk (plain Python on the workflow's PLAN; no rules here).
ERRORS = {"theory_accuracy_quick": False, "points_per_decade": 8}
ERRORS.update(config.get("errors", {}))


def _run_file(key):
    return f"{RESULTS}/runs/{key}.nc"


def error_scene_runs():
    """scene -> its run files (every scene of the plan; the figure picks a representative run)."""
    return {s: [_run_file(k) for k in PLAN.scene_runs(s)] for s in sorted(SCENES)}  # sorted: params stable


def cost_jobs():
    """Every job of the plan with its rule and benchmark file, and the jobs of each figure's cone."""
    B = f"{RESULTS}/benchmarks"
    jobs = {"numba_cache": {"rule": "numba_cache", "benchmark": f"{B}/numba_cache.tsv"}}
    runs = sorted({k for s in SCENES for k in PLAN.scene_runs(s)})  # not the held-out (validity) runs
    for key in runs:
        jobs[f"simulate/{key}"] = {"rule": "simulate", "benchmark": f"{B}/simulate/{key}.tsv"}
    for s in SCENES:
        jobs[f"aggregate/{s}"] = {"rule": "aggregate", "benchmark": f"{B}/aggregate/{s}.tsv"}
        jobs[f"theory/{s}"] = {"rule": "theory", "benchmark": f"{B}/theory/{s}.tsv"}
    for name in FIGS + ["summary", "theory_accuracy", "error_vs_runtime"]:
        jobs[name] = {"rule": name, "benchmark": f"{B}/{name}.tsv"}
    def scene_cone(scenes):
        runs = sorted({k for s in scenes for k in PLAN.scene_runs(s)})
        return (["numba_cache"] + [f"simulate/{k}" for k in runs]
                + [f"{r}/{s}" for s in scenes for r in ("aggregate", "theory")])

    groups = {fig: scene_cone(FIGURE_SCENES[fig]) + [fig] for fig in FIGS}
    groups["summary"] = scene_cone(SCENES) + FIGS + ["summary"]
    groups["error_vs_runtime"] = scene_cone([]) + [f"simulate/{k}" for k in runs] + [
        "theory_accuracy", "error_vs_runtime"]
    groups["all"] = list(jobs)
    # sorted keys: the params do not change when the config's sections are merely reordered
    return dict(sorted(jobs.items())), {g: sorted(ids) for g, ids in sorted(groups.items())}
