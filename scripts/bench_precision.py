"""Precision per CPU second of whole simulate jobs, this tree against another (e.g. an older commit).

    git worktree add /tmp/base <commit>
    python scripts/bench_precision.py --base /tmp/base --runs sine/N50_rp1.18e-3_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81 \
        --repeats 3 --out results/benchmarks/precision.json

Each run of the plan of config.yaml (physics, merged control and diagnostics, as the workflow
passes them) is simulated by ``scripts/simulate.py`` of both trees, interleaved (A, B, A, B, ...),
each job in a fresh process with one BLAS thread, as under Snakemake. Reported per run and tree: the job's CPU seconds (the process and
its children, start-up included), theta's relative error, and the figure of merit
err x sqrt(CPU s), which does not depend on the run length; the ratio base / this tree is the gain.
Repeat r runs the point's seed + r in both trees: a run of fixed length has a single-seed error
estimate that scatters from seed to seed (3 seeds of config.yaml's fixed-length runs: sd/mean
3 % in the median, up to 24 %), so the error is the RMS over the seeds (and the CPU seconds
their median).
Settings the base tree does not know (e.g. tau_fraction) are left out of its command line.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from _helpers import ONE_THREAD

HERE = Path(__file__).resolve().parents[1]


def _args(physics, control, diagnostics, known):
    out = []
    for d in (physics, control, diagnostics):
        for k, v in d.items():
            if k in known:
                out += [f"--{k.replace('_', '-')}={v}"]
    return out


def _known_options(tree: Path):
    """The field names the tree's simulate.py accepts (from its --help)."""
    h = subprocess.run([sys.executable, str(tree / "scripts/simulate.py"), "--help"], capture_output=True, text=True,
                       check=True).stdout
    return {tok[2:].split()[0].rstrip(",").replace("-", "_") for tok in h.split() if tok.startswith("--")}


def run_job(tree: Path, args, cache: str):
    """One simulate job in a fresh process; (CPU s of the process, theta, theta_err, dt used)."""
    import xarray as xr
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run.nc"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, str(tree / "scripts/simulate.py"), *args, "--progress-s=0", f"--out={out}"],
                       check=True, capture_output=True, env={**os.environ, **ONE_THREAD, "NUMBA_CACHE_DIR": cache})
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        with xr.open_dataset(out) as ds:
            return cpu, float(ds["theta"]), float(ds["theta_err"]), float(ds.attrs.get("dt_sample_used",
                                                                                          ds.attrs["dt_sample"]))


def summary(jobs):
    """One tree's jobs of one run, [(CPU s, theta, theta_err, dt used), ...] over the seeds: the
    median CPU s, the RMS of theta's relative error, and their figure of merit."""
    cpu = statistics.median(x[0] for x in jobs)
    rels = [abs(x[2] / x[1]) for x in jobs]
    rel = math.sqrt(statistics.fmean(e * e for e in rels))
    return {"cpu_s": cpu, "theta_rel_err": rel, "merit": rel * math.sqrt(cpu), "dt_sample_used": jobs[0][3],
            "repeats": len(jobs), "cpu_s_each": [x[0] for x in jobs], "theta_rel_err_each": rels}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the other tree (a worktree of an older commit)")
    ap.add_argument("--config", default=str(HERE / "config.yaml"))
    ap.add_argument("--runs", nargs="+", required=True, help="run keys <family>/<point> of the config's plan")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    ap.add_argument("--md", default=None, help="write a Markdown table here (e.g. paper_figures/PRECISION.md)")
    a = ap.parse_args(argv)
    from granular import workflow as wf
    from granular.theory import match_frequency
    plan = wf.plan(yaml.safe_load(Path(a.config).read_text()), match_frequency=match_frequency)
    trees = {"this": HERE, "base": Path(a.base).resolve()}
    known = {name: _known_options(t) for name, t in trees.items()}
    caches = {name: tempfile.mkdtemp(prefix=f"numba-{name}-") for name in trees}
    for name, t in trees.items():                       # compile once per tree, outside the timing
        run_job(t, ["--N=5", "--t-warmup=0.01", "--t-sample=0.02"], caches[name])
    res = {}
    for key in a.runs:
        run = plan.runs[key]
        rows = {name: [] for name in trees}
        for rep in range(a.repeats):
            control = {**run.control, "seed": (int(run.control["seed"]) + rep) % 2 ** 32}
            for name, t in trees.items():
                rows[name].append(run_job(t, _args(run.physics, control, run.diagnostics, known[name]), caches[name]))
        res[key] = {name: summary(r) for name, r in rows.items()}
        res[key]["merit_gain"] = res[key]["base"]["merit"] / res[key]["this"]["merit"]
        res[key]["cpu_ratio"] = res[key]["base"]["cpu_s"] / res[key]["this"]["cpu_s"]
        print(f"{key}: base {res[key]['base']['cpu_s']:.2f} CPU s, rel err {res[key]['base']['theta_rel_err']:.2e}; "
              f"this {res[key]['this']['cpu_s']:.2f} CPU s, rel err {res[key]['this']['theta_rel_err']:.2e}; "
              f"err x sqrt(CPU s) gain {res[key]['merit_gain']:.2f}, CPU ratio {res[key]['cpu_ratio']:.2f}")
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(res, indent=1, sort_keys=True))
    if a.md:
        Path(a.md).write_text(markdown(res, a.base, a.repeats))
    return 0


def markdown(res, base, repeats) -> str:
    def commit(tree):
        """The tree's commit: a worktree's HEAD, or the name of a bench_engine export (results/.bench_engine/<sha>)."""
        tree = Path(tree).resolve()
        top = subprocess.run(["git", "-C", str(tree), "rev-parse", "--show-toplevel"], capture_output=True, text=True)
        if top.stdout.strip() and Path(top.stdout.strip()).resolve() == tree:
            r = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
            return r.stdout.strip() or "?"
        return tree.name[:7] if len(tree.name) == 40 and all(c in "0123456789abcdef" for c in tree.name) else "?"
    lines = ["# Precision per CPU second", "",
             f"`python scripts/bench_precision.py --base <worktree of {commit(base)}>` at {commit(HERE)}: each run "
             f"of config.yaml as a whole simulate job (a fresh process with one BLAS thread, start-up included), base and this tree "
             f"interleaved, {repeats} seeds (the point's seed + 0..{repeats - 1}, the same in both trees): CPU s the "
             "median, theta's relative error the RMS over the seeds. Figure of merit: theta's relative error x "
             "sqrt(job CPU s), independent of the run length; gain = base / this.", "",
             "| run | base CPU s | base rel. err | this CPU s | this rel. err | sampling interval [s] | merit gain | CPU ratio |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for key, r in res.items():
        b, t = r["base"], r["this"]
        lines.append(f"| `{key}` | {b['cpu_s']:.2f} | {b['theta_rel_err']:.2e} | {t['cpu_s']:.2f} | "
                     f"{t['theta_rel_err']:.2e} | {t['dt_sample_used']:.3g} | {r['merit_gain']:.2f} | {r['cpu_ratio']:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
