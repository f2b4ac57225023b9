"""Error against cost: the work-precision figure and the cost table. No snakemake import.

* :func:`error_vs_runtime_data` reads the per-batch error trace of run files (``trace_cpu_time``,
  ``trace_theta_rel_err``, ``trace_sim_time``; written by :mod:`granular.run`) and the theory's
  accuracy table (``scripts/theory_accuracy.py``: dims ``method``; ``max_rel_error``,
  ``max_rel_error_F``, ``max_rel_error_G``, ``time_per_eval_s``), and returns exactly the plotted
  series; :func:`plot_error_vs_runtime` draws them.
* :func:`read_benchmark` / :func:`cost_tables` / :func:`cost_markdown` turn Snakemake's benchmark
  files (TSV: ``s``, ``h:m:s``, ``max_rss``, ..., ``cpu_time``) and each job's own CPU count (the
  :func:`job_cost_line` at the end of its log) into CPU time and peak memory per rule and per
  figure (summed over the jobs of its dependency cone).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .io import annotate, provenance
from .params import UNITS

POINTS_PER_DECADE = 8      # the trace has one point per batch (linear in time): thinned for log axes
FIRST_BATCH = 32           # = granular.run.MIN_BATCHES: before it the running error is not trusted
                           # (the run never stops on target there); the figure starts at that batch


# --------------------------------------------------------------------------- traces
def thin_log(t, per_decade: int = POINTS_PER_DECADE):
    """Indices of the positive, finite ``t`` (increasing) that are closest to log-spaced targets,
    always keeping the last point. ``per_decade`` targets per decade; duplicates removed."""
    t = np.asarray(t, dtype=float)
    ok = np.flatnonzero(np.isfinite(t) & (t > 0))
    if ok.size == 0:
        return ok
    lo, hi = math.log10(t[ok[0]]), math.log10(t[ok[-1]])
    n = max(2, int(math.ceil((hi - lo) * per_decade)) + 1)
    targets = np.logspace(lo, hi, n)
    pos = np.searchsorted(t[ok], targets).clip(0, ok.size - 1)
    prev = (pos - 1).clip(0)
    nearer = np.abs(np.log(t[ok][prev]) - np.log(targets)) < np.abs(np.log(t[ok][pos]) - np.log(targets))
    idx = np.unique(np.where(nearer, prev, pos))
    return ok[np.union1d(idx, [ok.size - 1])]


def trace_of(run, first: int = FIRST_BATCH):
    """(cpu s, relative error of theta, simulated s) of a run's trace from batch ``first`` on (all
    of it if shorter), where all are usable."""
    cpu = np.asarray(run["trace_cpu_time"].values, dtype=float)
    rel = np.asarray(run["trace_theta_rel_err"].values, dtype=float)
    sim = np.asarray(run["trace_sim_time"].values, dtype=float)
    ok = np.isfinite(cpu) & (cpu > 0) & np.isfinite(rel) & (rel > 0)
    if cpu.size > first:
        ok[: first - 1] = False
    return cpu[ok], rel[ok], sim[ok]


def loglog_slope(x, y, last_decades: float = 1.0):
    """Least-squares slope of log y against log x over the last ``last_decades`` of x (nan if < 3
    points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size == 0:
        return math.nan
    sel = x >= x[-1] / 10 ** last_decades
    if sel.sum() < 3:
        return math.nan
    return float(np.polyfit(np.log(x[sel]), np.log(y[sel]), 1)[0])


def representative(runs: dict):
    """The median-cost run of a scene (by ``cpu_time_s``; ties broken by name)."""
    keys = sorted(runs, key=lambda k: (float(runs[k].attrs.get("cpu_time_s", 0.0)), k))
    return keys[(len(keys) - 1) // 2]


def error_vs_runtime_data(scene_runs: dict, runs: dict, accuracy, per_decade: int = POINTS_PER_DECADE):
    """The plotted series of the work-precision figure.

    ``scene_runs``: scene -> list of run keys; ``runs``: run key -> opened run dataset;
    ``accuracy``: the theory-accuracy dataset. Returns an ``xarray.Dataset`` with
    (a) per scene the thinned trace of its representative run (dims ``scene``, ``point``; NaN
    padded), its key, stop reason, target, the fitted log-log slope of its trace, and every run's
    final (CPU time, relative error) (dims ``run``); the 1/sqrt(t) reference line through the
    representative runs' geometric-mean end point; (b) per theory method the max relative error of
    F, G and the time per evaluation.
    """
    import xarray as xr

    scenes = [s for s in scene_runs if scene_runs[s]]
    reps, traces = [], []
    for s in scenes:
        k = representative({key: runs[key] for key in scene_runs[s]})
        cpu, rel, sim = trace_of(runs[k])
        i = thin_log(cpu, per_decade)
        reps.append(k)
        traces.append((cpu[i], rel[i], sim[i], loglog_slope(cpu, rel), runs[k]))
    npt = max([t[0].size for t in traces] + [1])

    def pad(a):
        return np.concatenate([a, np.full(npt - a.size, np.nan)])

    ds = xr.Dataset(coords={"scene": np.array(scenes, dtype=str), "point": np.arange(npt)})
    ds["cpu_time"] = (("scene", "point"), np.array([pad(t[0]) for t in traces]).reshape(len(scenes), npt))
    ds["theta_rel_err"] = (("scene", "point"), np.array([pad(t[1]) for t in traces]).reshape(len(scenes), npt))
    ds["sim_time"] = (("scene", "point"), np.array([pad(t[2]) for t in traces]).reshape(len(scenes), npt))
    ds["run_key"] = ("scene", np.array(reps, dtype=str))
    ds["stop_reason"] = ("scene", np.array([str(t[4].attrs.get("stop_reason", "")) for t in traces], dtype=str))
    ds["target_rel_err"] = ("scene", np.array([float(t[4].attrs.get("target_rel_err", 0.0)) for t in traces]))
    ds["trace_slope"] = ("scene", np.array([t[3] for t in traces], dtype=float))
    # every run's end point, per scene (a shared run appears under each scene using it)
    rs, rk, rc, rr, rj = [], [], [], [], []
    for s in scenes:
        for key in scene_runs[s]:
            r = runs[key]
            rs.append(s), rk.append(key)
            rc.append(float(r.attrs["cpu_time_s"]))
            rr.append(abs(float(r["theta_err"]) / float(r["theta"])))
            rj.append(job_cpu_s(r.attrs))
    ds = ds.assign_coords(run=np.arange(len(rk)))
    ds["run_scene"] = ("run", np.array(rs, dtype=str))
    ds["run_run_key"] = ("run", np.array(rk, dtype=str))
    ds["run_cpu_time"] = ("run", np.array(rc, dtype=float))
    ds["run_theta_rel_err"] = ("run", np.array(rr, dtype=float))
    ds["run_job_cpu_time"] = ("run", np.array(rj, dtype=float))
    ds["run_merit"] = ds["run_theta_rel_err"] * np.sqrt(ds["run_job_cpu_time"])
    # per scene: the representative run's merit and the median over the scene's runs
    ds["merit"] = ("scene", np.array([float(ds["run_merit"].values[(ds["run_scene"].values == s)
                                                                   & (ds["run_run_key"].values == k)][0])
                                      for s, k in zip(scenes, reps)]))
    ds["merit_median"] = ("scene", np.array([float(np.median(ds["run_merit"].values[ds["run_scene"].values == s]))
                                             for s in scenes]))
    # reference line err = c / sqrt(t) through the geometric mean of the representative end points
    ends = [(t[0][-1], t[1][-1]) for t in traces if t[0].size]
    if ends:
        c = math.exp(np.mean([math.log(e) + 0.5 * math.log(t) for t, e in ends]))
        lo = min(np.nanmin(t[0]) for t in traces if t[0].size)
        hi = max(np.nanmax(t[0]) for t in traces if t[0].size)
        tref = np.geomspace(lo, hi, 2) if hi > lo else np.array([lo, lo * 10])
    else:
        c, tref = math.nan, np.array([1e-3, 1.0])
    ds = ds.assign_coords(ref_point=np.arange(tref.size))
    ds["ref_cpu_time"] = ("ref_point", tref)
    ds["ref_theta_rel_err"] = ("ref_point", c / np.sqrt(tref))
    # (b) theory
    acc = accuracy
    ds = ds.assign_coords(method=np.array([str(m) for m in acc["method"].values], dtype=str))
    for v in ("max_rel_error", "max_rel_error_F", "max_rel_error_G", "time_per_eval_s"):
        ds[v] = ("method", np.asarray(acc[v].values, dtype=float))
    units = {"cpu_time": "s", "sim_time": "s", "ref_cpu_time": "s", "run_cpu_time": "s", "time_per_eval_s": "s",
             "theta_rel_err": "1", "ref_theta_rel_err": "1", "run_theta_rel_err": "1",
             "target_rel_err": UNITS["target_rel_err"], "trace_slope": "1", "max_rel_error": "1",
             "run_job_cpu_time": "s", "run_merit": "s1/2", "merit": "s1/2", "merit_median": "s1/2",
             "max_rel_error_F": "1", "max_rel_error_G": "1"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    ds["cpu_time"].attrs["long_name"] = "CPU time of the event loop at the trace point (log-thinned)"
    ds["theta_rel_err"].attrs["long_name"] = "running relative standard error of theta (blocking)"
    ds["trace_slope"].attrs["long_name"] = "d log(rel err) / d log(cpu time) over the trace's last decade"
    ds["ref_theta_rel_err"].attrs["long_name"] = "reference c / sqrt(cpu time)"
    ds["run_job_cpu_time"].attrs["long_name"] = "CPU time of the whole simulate job (sum of the run's cost_*_cpu_s)"
    ds["run_merit"].attrs["long_name"] = "figure of merit: theta's relative error x sqrt(job CPU s)"
    ds["merit"].attrs["long_name"] = "figure of merit of the scene's representative run"
    ds["merit_median"].attrs["long_name"] = "median figure of merit over the scene's runs"
    ds = annotate(ds)
    ds.attrs.update({"figure": "error_vs_runtime", "points_per_decade": per_decade, "first_batch": FIRST_BATCH,
                     "representative": "median-cost run of each scene (cpu_time_s)", **provenance()})
    return ds


def plot_error_vs_runtime(d):
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, s in enumerate(d["scene"].values):
        c = colours[i % len(colours)]
        e = d.sel(scene=s)
        ax.plot(e["cpu_time"], e["theta_rel_err"], "-", color=c, lw=1.3,
                label=f"{s} ({e['stop_reason'].item()})")
        m = d["run_scene"].values == s
        ax.plot(d["run_cpu_time"].values[m], d["run_theta_rel_err"].values[m], "o", color=c, ms=3, alpha=0.6)
    ax.plot(d["ref_cpu_time"], d["ref_theta_rel_err"], "k--", lw=1, label=r"$\propto t^{-1/2}$")
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())      # short ranges: no overlapping minor labels
    ax.set_xlabel("CPU time of the event loop [s]")
    ax.set_ylabel(r"relative error of $\theta$")
    ax.set_title("(a) MD: lines = median-cost run per scene, dots = every run", fontsize=8)
    ax.legend(fontsize=6, frameon=False)
    eps = np.finfo(float).eps
    for v, mk, lab in (("max_rel_error_F", "o", "F"), ("max_rel_error_G", "s", "G")):
        y = np.maximum(d[v].values, eps / 2)
        bx.plot(d["time_per_eval_s"].values, y, mk, mfc="none", label=lab)
    for t, y, name in zip(d["time_per_eval_s"].values, np.maximum(d["max_rel_error"].values, eps / 2),
                          d["method"].values):
        bx.annotate(str(name).replace("gauss_", "").replace("_", " "), (t, y), fontsize=5,
                    xytext=(3, 2), textcoords="offset points")
    bx.axhline(eps, color="0.6", lw=0.8, ls=":")
    bx.set_xscale("log")
    bx.set_yscale("log")
    bx.set_xlabel("time per (F, G) evaluation [s]")
    bx.set_ylabel("max relative error")
    bx.set_title("(b) theory: collision integrals F, G (eqs. 8, 10)", fontsize=8)
    bx.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- cost table
def read_benchmark(path):
    """One Snakemake benchmark TSV as a dict of floats (mean over repeats), or None if missing."""
    import pandas as pd
    p = Path(path)
    if not p.exists():
        return None
    df = pd.read_csv(p, sep="\t")
    out = {}
    for col in ("s", "cpu_time", "max_rss", "max_uss", "max_pss", "max_vms", "mean_load"):
        if col in df:
            v = pd.to_numeric(df[col], errors="coerce")
            out[col] = float(v.mean()) if v.notna().any() else math.nan
    return out


def read_metadata(metadata_dir) -> dict:
    """Snakemake's record of each output file it made (``.snakemake/metadata``, file persistence):
    output path -> {"rule", "input", "log", ...}. A file's name is its path, urlsafe-base64 encoded
    and cut into '@'-prefixed folders when longer than a file name may be."""
    import base64
    import json
    root = Path(metadata_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no Snakemake metadata (the cost table follows Snakemake's record of "
                                "each job's inputs; was the workflow run with --drop-metadata?)")
    out = {}
    for p in root.rglob("*"):
        if not p.is_file():
            continue
        parts = p.relative_to(root).parts
        try:
            path = base64.urlsafe_b64decode("".join(x.removeprefix("@") for x in parts)).decode()
            rec = json.loads(p.read_text())
        except (ValueError, UnicodeDecodeError):
            continue                                   # not a record (Snakemake's own bookkeeping)
        if isinstance(rec, dict) and "rule" in rec:
            out[os.path.normpath(path)] = rec
    return out


def recorded_jobs(records: dict, targets: dict, logs_dir, bench_dir):
    """The jobs behind each target (name -> its output files), following the recorded inputs of
    every output back to the sources. A job is named by its log file (results/logs/<id>.log ->
    <id>, as the rules' logs() and benchmarks() helpers name both), labelled by the id's first
    component (the rule's folder), and its benchmark is results/benchmarks/<id>.tsv.
    Returns (jobs: id -> {"rule", "benchmark"}, groups: name -> sorted job ids)."""
    logs_dir, bench_dir = Path(logs_dir), Path(bench_dir)
    jobs, groups = {}, {}

    def job_of(rec, path):
        log = (rec.get("log") or [None])[0]
        try:
            jid, own = Path(log).relative_to(logs_dir).with_suffix("").as_posix(), {"log": os.path.normpath(log)}
        except (TypeError, ValueError):                # no log in results/logs: named by its output
            jid, own = f"{rec['rule']}:{path}", {}
        jobs.setdefault(jid, {"rule": jid.split("/")[0].split(":")[0],
                              "benchmark": str(bench_dir / f"{jid}.tsv"), **own})
        return jid

    for name, files in targets.items():
        seen, todo, cone = set(), [os.path.normpath(f) for f in files], set()
        while todo:
            f = todo.pop()
            if f in seen:
                continue
            seen.add(f)
            rec = records.get(f)
            if rec is not None:
                cone.add(job_of(rec, f))
                todo.extend(os.path.normpath(x) for x in rec.get("input") or [])
        groups[name] = sorted(cone)
    return dict(sorted(jobs.items())), groups


def cost_tables(jobs: dict, groups: dict, own: dict | None = None):
    """``jobs``: job id -> {"rule": name, "benchmark": path}; ``groups``: figure/target -> list of
    job ids in its dependency cone. Returns a dict with per-rule, per-group and total sums of
    CPU time [s] and wall time [s], the peak RSS [MB] (max over the jobs) and missing benchmarks.
    ``own``: job id -> the job's own count ({"cpu_time": s, "max_rss": MB}, from the end of its log):
    Snakemake's benchmark samples CPU every 0.5 s for 15 s and then every 30 s, so it misses up to
    30 s of a longer job. Where a job has its own count it replaces the benchmark's ``cpu_time``
    (kept as ``cpu_time_benchmark``)."""
    bench = {j: read_benchmark(v["benchmark"]) for j, v in jobs.items()}
    missing = sorted(j for j, b in bench.items() if b is None)
    for j, b in bench.items():
        c = (own or {}).get(j)
        if b is not None and c is not None:
            b["cpu_time_benchmark"], b["cpu_time"] = b.get("cpu_time", math.nan), c["cpu_time"]
            b["max_rss"] = float(np.nanmax([b.get("max_rss", math.nan), c.get("max_rss", math.nan)]))

    def summarise(ids):
        have = [bench[j] for j in ids if bench.get(j) is not None]
        nan0 = lambda x: 0.0 if x is None or not math.isfinite(x) else x  # noqa: E731
        return {"jobs": len(ids), "measured": len(have),
                "cpu_time_s": float(sum(nan0(b.get("cpu_time")) for b in have)),
                "wall_time_s": float(sum(nan0(b.get("s")) for b in have)),
                "longest_job_s": float(max([nan0(b.get("s")) for b in have] or [0.0])),
                "max_rss_mb": float(max([nan0(b.get("max_rss")) for b in have] or [0.0]))}

    rules = sorted({v["rule"] for v in jobs.values()})
    per_rule = {r: summarise([j for j, v in jobs.items() if v["rule"] == r]) for r in rules}
    per_group = {g: summarise(ids) for g, ids in groups.items()}
    total = summarise(list(jobs))
    longest = max([b["s"] for b in bench.values() if b is not None and math.isfinite(b.get("s", math.nan))] or [0.0])
    total["wall_time_2cores_estimate_s"] = float(max(total["wall_time_s"] / 2.0, longest))
    return {"per_rule": per_rule, "per_figure": per_group, "total": total, "missing": missing,
            "jobs": {j: {**jobs[j], **(bench[j] or {})} for j in jobs}}


SIM_PHASES = (("startup", "process start and Snakemake's script preamble"), ("imports", "imports"),
              ("jit", "loading the JIT cache"), ("setup", "initial state"), ("warmup", "warm-up"),
              ("event_loop", "event loop and sampling"), ("batch_analysis", "in-loop error estimates"),
              ("analysis", "error analysis and dataset"), ("write", "writing the netCDF file"))


def job_cpu_s(attrs) -> float:
    """CPU seconds of a whole simulate job, start-up included: the sum of the run file's
    ``cost_<phase>_cpu_s`` (NaN for files written before the breakdown existed)."""
    if "cost_event_loop_cpu_s" not in attrs:
        return math.nan
    vals = [float(attrs.get(f"cost_{k}_cpu_s", math.nan)) for k, _ in SIM_PHASES]
    return float(sum(v for v in vals if math.isfinite(v)))


def merit_markdown(d, before: dict | None = None, before_note: str = "") -> str:
    """The per-scene figure of merit of the work-precision data ``d`` (:func:`error_vs_runtime_data`)
    as Markdown; ``before``: ``scripts/bench_precision.py``'s JSON (run key -> base/this/merit_gain),
    measured side by side, for the runs it holds."""
    before = before or {}
    lines = ["# Precision per CPU second, per scene", "",
             "Generated by the `error_vs_runtime` rule from this run's files. Figure of merit: theta's relative "
             "error x sqrt(CPU s of the whole simulate job, start-up included; the sum of the run file's "
             "`cost_*_cpu_s`). It does not depend on the run length (error ~ 1/sqrt(t)), so it compares runs of "
             "any length; smaller is better. Representative run: the scene's median-cost run.", ""]
    if before:
        lines += [f"Before/after: `scripts/bench_precision.py` (PRECISION.md) ran the representative runs with the "
                  f"older tree and this one interleaved{before_note}; its gain is base merit / this merit, "
                  "both measured there. '-': that run was not measured side by side.", ""]
    lines += ["| scene | runs | representative run | job CPU s | theta rel. err | merit | median merit of the scene "
              "| merit before | merit after (side by side) | gain |", "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for s in d["scene"].values:
        e = d.sel(scene=s)
        key = str(e["run_key"].item())
        m = (d["run_scene"].values == s) & (d["run_run_key"].values == key)
        b = next((v for k, v in before.items() if key == k or key.endswith(f"/{k}.nc")), None)  # key: a file path
        side = (f"{b['base']['merit']:.2e} | {b['this']['merit']:.2e} | {b['merit_gain']:.2f}" if b else "- | - | -")
        lines.append(f"| `{s}` | {int((d['run_scene'].values == s).sum())} | `{key}` | "
                     f"{float(d['run_job_cpu_time'].values[m][0]):.2f} | {float(d['run_theta_rel_err'].values[m][0]):.2e} | "
                     f"{float(e['merit']):.2e} | {float(e['merit_median']):.2e} | {side} |")
    return "\n".join(lines) + "\n"


def simulation_breakdown(run_files, jobs: dict):
    """Where the simulate jobs' CPU time goes: the runs' ``cost_<phase>_cpu_s`` attributes summed,
    and the rest of the jobs' CPU time (``jobs``' ``cpu_time``: what the phases do not cover)."""
    import netCDF4
    total = {k: 0.0 for k, _ in SIM_PHASES}
    n = 0
    for p in run_files:
        with netCDF4.Dataset(p) as nc:
            attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
        if "cost_event_loop_cpu_s" not in attrs:
            continue
        n += 1
        for k, _ in SIM_PHASES:
            v = float(attrs.get(f"cost_{k}_cpu_s", math.nan))
            total[k] += v if math.isfinite(v) else 0.0
    bench = sum(float(v.get("cpu_time", 0.0) or 0.0) for j, v in jobs.items() if v.get("rule") == "simulate"
                and math.isfinite(float(v.get("cpu_time", math.nan) or math.nan)))
    return {"runs": n, "phases_cpu_s": total, "jobs_cpu_s": float(bench),
            "outside_cpu_s": float(bench - sum(total.values()))}


def _fmt_s(x):
    return f"{x:,.1f}" if x < 1e4 else f"{x:,.0f}"


def cost_markdown(t: dict, title: str = "Cost of the reproduction") -> str:
    tot = t["total"]
    lines = [f"# {title}", "",
             "CPU time: each job's own count of its user + system CPU seconds since its process started, its "
             "waited-for child processes included (the `[job cost]` line that scripts/_helpers.py writes at the end "
             "of the job's log; Snakemake's benchmark samples CPU every 0.5 s for 15 s and then every 30 s, and so "
             "misses up to 30 s of a longer job). Wall seconds (`s`) and peak resident memory (`max_rss`, MB, the "
             "larger of the job's count and the benchmark's): Snakemake's benchmark files "
             "(`results/benchmarks/**.tsv`, one per job). Per figure: summed over the jobs of its dependency cone, as Snakemake "
             "recorded each job's inputs (shared runs count in every figure that needs them, so the figure "
             "rows do not add up to the total; numba_cache, on which no job depends, counts in `all` only). Per rule, the longest job and the peak RSS are what the rules' "
             "`resources` (mem_mb, runtime) are set from (the same numbers: COST.json).", "",
             f"**Total: {tot['measured']} of {tot['jobs']} jobs measured, CPU time {_fmt_s(tot['cpu_time_s'])} s "
             f"({tot['cpu_time_s'] / 3600:.2f} h), wall time summed over jobs {_fmt_s(tot['wall_time_s'])} s, "
             f"peak memory of any job {tot['max_rss_mb']:.0f} MB. On 2 cores: about "
             f"{_fmt_s(tot['wall_time_2cores_estimate_s'])} s ({tot['wall_time_2cores_estimate_s'] / 60:.1f} min) "
             "(max of summed wall time / 2 and the longest job; Snakemake's own overhead not included).**", ""]
    for head, key in (("Per figure / target", "per_figure"), ("Per rule", "per_rule")):
        lines += [f"## {head}", "", "| | jobs | CPU time [s] | wall time [s] | longest job [s] | peak RSS [MB] |",
                  "|---|---:|---:|---:|---:|---:|"]
        for name, r in t[key].items():
            meas = "" if r["measured"] == r["jobs"] else f" ({r['measured']} measured)"
            lines.append(f"| `{name}` | {r['jobs']}{meas} | {_fmt_s(r['cpu_time_s'])} | {_fmt_s(r['wall_time_s'])} "
                         f"| {_fmt_s(r['longest_job_s'])} | {r['max_rss_mb']:.0f} |")
        lines.append("")
    b = t.get("simulate_breakdown")
    if b and b["runs"]:
        tot_b = max(b["jobs_cpu_s"], 1e-9)
        lines += ["## Where a simulation's CPU time goes", "",
                  f"Summed over {b['runs']} simulate jobs, from each run file's `cost_*_cpu_s` attributes "
                  "(scripts/simulate.py and granular.run time each phase with the process's own CPU clock, "
                  "which includes Snakemake's script preamble). The rest is the jobs' own CPU count minus "
                  "the phases: the end of the script after the file is written (closing the log, "
                  "interpreter exit is not counted).", "",
                  "| phase | CPU time [s] | share of the jobs' CPU time |", "|---|---:|---:|"]
        for k, label in SIM_PHASES:
            lines.append(f"| {label} | {_fmt_s(b['phases_cpu_s'][k])} | {b['phases_cpu_s'][k] / tot_b:.1%} |")
        lines += [f"| rest (job CPU minus phases) | {_fmt_s(b['outside_cpu_s'])} | {b['outside_cpu_s'] / tot_b:.1%} |",
                  f"| **all simulate jobs (their own CPU count)** | {_fmt_s(b['jobs_cpu_s'])} | 100% |", ""]
    if t["missing"]:
        lines += ["## Missing benchmarks", "", "Jobs without a benchmark file (not run in this results/ tree):", ""]
        lines += [f"* `{j}`" for j in t["missing"]] + [""]
    return "\n".join(lines)
