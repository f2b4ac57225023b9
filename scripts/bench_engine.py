"""Engine benchmark: collisions per second on the paper's Fig. 1a scene and on the periodic
elastic hard-sphere gas (the system other event-driven codes publish), and the cost per
collision against N at fixed solid fraction.

    python scripts/bench_engine.py --out results/benchmarks/engine.json [--quick]

Reports rates (collisions / CPU second of the event loop, JIT excluded) and ratios, each the
median of a few repeats; the machine is noisy, so single wall times are never quoted.

Comparison with another version of the code:

    python scripts/bench_engine.py --against b5958e3 --out results/benchmarks/engine_vs.json

runs the same workloads (periodic elastic gas N = 32000 at phi = 0.1 and 0.3, the Fig. 1a
scene, the Fig. 4 point at N = 200) in two persistent worker processes, one with REV's
scripts/ (exported with git archive) and one with the new code (this working tree's scripts/,
uncommitted changes included, or --new REV's), each with its own PYTHONPATH and numba cache.
The workers take turns stretch by stretch (old, new, new, old, ...) on states that keep
running, so both see the same machine load; each reports collisions per CPU second of its
event loop and events per collision. The result is the median of the per-repeat new/old
ratios, written to --out (JSON) and --md (Markdown, default paper_figures/ENGINE_BENCH.md).
Both workers are pinned to one CPU; exports and their numba caches stay in results/.bench_engine/.
With --quick: N = 4000 and short stretches (a smoke run, not a measurement).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time

from granular import run
from granular.params import Diagnostics, Physics, RunControl
from granular.validation.speed import loop_rates, periodic  # shared with the speed scene


def fig1a(repeats, t_each):
    ph = Physics()     # the Fig. 1a scene: sine, f = 72.648 Hz, a = 1 mm, N = 50, e_p = 0.9, e_w = 1
    ctrl = RunControl(dt_sample=1e-3, seed=1)
    st = run.make_state(ph, ctrl, Diagnostics(profiles=True, z_max=0.2, budget=True))
    run.advance_samples(st, 10000)                  # warm-up: 10 s
    run.rebase(st, ph)
    c, e, s = loop_rates(st, int(t_each / 1e-3), repeats)
    return {"collisions_per_s": c, "events_per_s": e, "sim_s_per_cpu_s": s}


def first_collision_latency(repeats=3):
    """Seconds from a fresh interpreter's start to its first processed collision, with the JIT
    cache warm (the cost every workflow job pays before simulating)."""
    import subprocess
    import time as _time
    code = ("import time; t0 = time.time()\n"
            "from granular import run; from granular.params import *\n"
            "st = run.make_state(Physics(), RunControl(dt_sample=1e-5, t_sample=1.0), Diagnostics()); "
            "n = 0\nwhile st.C[1] + st.C[2] + st.C[3] == 0 and n < 10**5: run.advance_samples(st, 1); n += 1\n"
            "print(time.time() - t0, int(st.C[1] + st.C[2] + st.C[3]))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(os.path.abspath(__file__)),
                                                        os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}
    out = []
    for _ in range(repeats):
        t0 = _time.time()
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
        out.append(_time.time() - t0)
    return {"process_start_to_first_event_s": statistics.median(out)}


# ---- comparison of two versions ------------------------------------------------------------
# The worker runs in a fresh interpreter whose PYTHONPATH is one version's scripts/; it uses only
# what both versions have (run.make_state, run.advance_samples, run.rebase, run.warm_jit, the
# engine's counters, the params classes), so the code measured is the version's own.
WORKER = r"""
import json, math, sys, time
from granular import engine, run
from granular.params import Diagnostics, Physics, RunControl

def build(w):
    if w["kind"] == "periodic":
        N, phi, r = w["N"], w["phi"], 0.5
        L = (N * (4 / 3) * math.pi * r ** 3 / phi) ** (1 / 3)
        ph = Physics(N=N, r_p=r, L=L, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")
        chi = (1 - phi / 2) / (1 - phi) ** 3
        omega = 4 * math.sqrt(math.pi) * (N / L ** 3) * (2 * r) ** 2 * chi     # Enskog rate at T = 1
        dt = 4.0 / omega
        st = run.make_state(ph, RunControl(dt_sample=dt, seed=1, T0=1.0), Diagnostics(profiles=False, budget=False))
        run.advance_samples(st, max(5, int(2 * 3 / (omega * dt))))             # ~3 collisions per particle
        return ph, st, max(5, int(w["n_coll"] / (0.5 * N * omega * dt))), False
    ph = Physics(**w["physics"])
    st = run.make_state(ph, RunControl(dt_sample=w["dt"], seed=1), Diagnostics(**w["diagnostics"]))
    done = 0
    while done < w["warmup_samples"]:
        m = min(int(round(1.0 / w["dt"])), w["warmup_samples"] - done)
        run.advance_samples(st, m)
        run.rebase(st, ph)
        done += m
    return ph, st, w["samples"], True

run.warm_jit()
states = {}
print(json.dumps({"ready": True}), flush=True)
for line in sys.stdin:
    msg = json.loads(line)
    if msg["cmd"] == "setup":
        states[msg["name"]] = build(msg["workload"])
        print(json.dumps({"N": states[msg["name"]][1].N}), flush=True)
    elif msg["cmd"] == "measure":
        ph, st, n, driven = states[msg["name"]]
        c0 = st.C.copy()
        t0 = time.process_time()
        run.advance_samples(st, n)
        cpu = time.process_time() - t0
        d = st.C - c0
        if driven:
            run.rebase(st, ph)
        ncol = int(d[engine.C_PP] + d[engine.C_WALL] + d[engine.C_PLATE])
        print(json.dumps({"cpu_s": cpu, "collisions": ncol, "events": int(d[engine.C_EVENTS])}), flush=True)
"""


def compare_workloads(quick, config):
    """The workloads of the comparison: name -> what the worker builds (see WORKER)."""
    import yaml
    with open(config) as fh:
        fig4 = dict(yaml.safe_load(fh)["scenes"]["fig4"]["physics"])
    fig4["N"] = 200
    Np = 4000 if quick else 32000
    n_coll = 1e5 if quick else 1e6
    w = {f"periodic N={Np} phi=0.1": {"kind": "periodic", "N": Np, "phi": 0.1, "n_coll": n_coll},
         f"periodic N={Np} phi=0.3": {"kind": "periodic", "N": Np, "phi": 0.3, "n_coll": n_coll}}
    # Fig. 1a: sine, f = 72.648 Hz, a = 1 mm, N = 50, e_p = 0.9, e_w = 1 (Physics() defaults), as fig1a()
    w["fig1a N=50"] = {"kind": "scene", "physics": {}, "dt": 1e-3,
                       "diagnostics": {"profiles": True, "z_max": 0.2, "budget": True},
                       "warmup_samples": 2000 if quick else 10000, "samples": 2000 if quick else 20000}
    # Fig. 4 point: config.yaml's fig4 physics at N = 200, the workflow's dt_sample and t_warmup
    w["fig4 N=200"] = {"kind": "scene", "physics": fig4, "dt": 2e-3,
                       "diagnostics": {"profiles": True, "budget": True},
                       "warmup_samples": 1000 if quick else 10000, "samples": 1000 if quick else 5000}
    return w


def _git(repo, *args):
    return subprocess.run(["git", "-C", repo, *args], capture_output=True, text=True, check=True).stdout.strip()


def export_scripts(repo, rev, root):
    """REV's scripts/ under root/<commit>/ (exported once, reused): returns that directory."""
    commit = _git(repo, "rev-parse", "--verify", rev + "^{commit}")
    dest = os.path.join(root, commit)
    if not os.path.isdir(os.path.join(dest, "scripts")):
        tmp = dest + ".tmp"
        subprocess.run(["rm", "-rf", tmp], check=True)
        os.makedirs(tmp)
        arc = subprocess.run(["git", "-C", repo, "archive", commit, "scripts"], capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=arc, check=True)
        os.replace(tmp, dest)
    return commit, dest


class Worker:
    """One version's worker process (WORKER), driven by JSON lines on its stdin/stdout."""

    def __init__(self, scripts_dir, cache_dir, cpu=None):
        env = {**os.environ, "PYTHONPATH": scripts_dir, "NUMBA_CACHE_DIR": cache_dir}
        self.p = subprocess.Popen([sys.executable, "-c", WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  text=True, env=env, cwd=os.path.dirname(scripts_dir))
        if cpu is not None:
            # Both workers on one CPU: otherwise each stays on the core the scheduler gave it, and
            # the other engineer's load on that core (its cache traffic) biases one version for
            # many stretches (identical code measured up to 1.4x apart on this 2-core machine).
            os.sched_setaffinity(self.p.pid, {cpu})
        self.read()                                 # JIT compiled or loaded

    def read(self):
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"benchmark worker exited (status {self.p.wait()})")
        return json.loads(line)

    def call(self, **msg):
        self.p.stdin.write(json.dumps(msg) + "\n")
        self.p.stdin.flush()
        return self.read()

    def close(self):
        self.p.stdin.close()
        self.p.wait()


def machine():
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            model = next(l.split(":", 1)[1].strip() for l in fh if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} CPUs, Python {platform.python_version()}"


def compare(repo, old_rev, new_rev, repeats, quick, log=print):
    """Interleaved old/new rates on every workload (see the module docstring)."""
    root = os.path.join(repo, "results", ".bench_engine")
    old_commit, old_dir = export_scripts(repo, old_rev, root)
    if new_rev is None:
        new_dir = repo
        head = _git(repo, "rev-parse", "HEAD")
        st = subprocess.run(["git", "-C", repo, "status", "--porcelain", "--untracked-files=no", "--", "scripts"],
                            capture_output=True, text=True, check=True).stdout
        dirty = [l[3:] for l in st.splitlines() if l.strip()]
        new_commit = head + (f" + uncommitted changes to {', '.join(dirty)}" if dirty else "")
        new_cache = os.path.join(root, "worktree-numba")
    else:
        new_commit, new_dir = export_scripts(repo, new_rev, root)
        new_cache = os.path.join(new_dir, "numba")
    workloads = compare_workloads(quick, os.path.join(repo, "config.yaml"))
    log(f"old {old_commit}, new {new_commit}: starting workers (JIT)")
    cpu = max(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    w = {"old": Worker(os.path.join(old_dir, "scripts"), os.path.join(old_dir, "numba"), cpu),
         "new": Worker(os.path.join(new_dir, "scripts"), new_cache, cpu)}
    out = {"old": old_commit, "new": new_commit, "date": time.strftime("%Y-%m-%d %H:%M %Z"),
           "machine": machine(), "repeats": repeats, "quick": quick, "workers_on_cpu": cpu, "workloads": {}}
    try:
        for name, spec in workloads.items():
            for side in ("old", "new"):
                w[side].call(cmd="setup", name=name, workload=spec)
            rows = {"old": [], "new": []}
            for r in range(repeats):
                for side in (("old", "new") if r % 2 == 0 else ("new", "old")):
                    rows[side].append(w[side].call(cmd="measure", name=name))
            res = {"spec": spec}
            for side in ("old", "new"):
                rates = [m["collisions"] / m["cpu_s"] for m in rows[side]]
                res[side] = {"collisions_per_s": statistics.median(rates), "rates": rates,
                             "events_per_collision": sum(m["events"] for m in rows[side])
                             / max(sum(m["collisions"] for m in rows[side]), 1),
                             "collisions_per_repeat": statistics.median(m["collisions"] for m in rows[side])}
            ratios = [n["collisions"] / n["cpu_s"] / (o["collisions"] / o["cpu_s"])
                      for o, n in zip(rows["old"], rows["new"])]
            # same collision and event counts in every stretch: the two versions ran the same trajectory
            res["same_counts"] = all((o["collisions"], o["events"]) == (n["collisions"], n["events"])
                                     for o, n in zip(rows["old"], rows["new"]))
            res["ratio_new_old"] = statistics.median(ratios)
            res["ratios"] = ratios
            out["workloads"][name] = res
            log(f"{name}: old {res['old']['collisions_per_s']:.3g}/s, new {res['new']['collisions_per_s']:.3g}/s, "
                f"new/old {res['ratio_new_old']:.3f} (repeats {', '.join(f'{x:.3f}' for x in ratios)})")
    finally:
        for x in w.values():
            x.close()
    return out


def markdown(res, command, note=""):
    rows = ["| workload | old coll/s | new coll/s | new/old (median of repeats) | range of ratios "
            "| events/coll old | events/coll new | same counts |", "|---|---|---|---|---|---|---|---|"]
    for name, r in res["workloads"].items():
        rows.append(f"| {name} | {r['old']['collisions_per_s']:.3g} | {r['new']['collisions_per_s']:.3g} "
                    f"| {r['ratio_new_old']:.3f} | {min(r['ratios']):.3f} - {max(r['ratios']):.3f} "
                    f"| {r['old']['events_per_collision']:.3f} | {r['new']['events_per_collision']:.3f} "
                    f"| {'yes' if r['same_counts'] else 'no'} |")
    return "\n".join([
        "# Engine benchmark: old vs new", "",
        f"- old: `{res['old']}`", f"- new: `{res['new']}`",
        f"- date: {res['date']}", f"- machine: {res['machine']}", f"- repeats: {res['repeats']} per version",
        "", *rows, "", *([note, ""] if note else []),
        "Measured by scripts/bench_engine.py: one worker process per version (its own scripts/ on "
        "PYTHONPATH, its own numba cache, both pinned to the same CPU) keeps its states running and the two take turns stretch by "
        "stretch (old, new, new, old, ...), so both see the same load on a shared machine. A rate is "
        "collisions per CPU second of the event loop (run.advance_samples, JIT and set-up excluded); "
        "the ratio is the median of the per-repeat new/old ratios. Periodic gas: ~1e6 collisions per "
        "stretch after melting the lattice; fig1a: 20 s per stretch after 10 s; fig4 (config.yaml's "
        "physics at N = 200): 10 s per stretch after 20 s. 'same counts': both versions had the same "
        "collision and event counts in every stretch (the same trajectory, event for event).", "",
        f"Reproduce: `{command}`", ""])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                epilog=__doc__[__doc__.index("Comparison with"):],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True)
    p.add_argument("--quick", action="store_true", help="small sizes and few repeats (CI smoke run)")
    p.add_argument("--against", nargs="?", const="HEAD", metavar="REV",
                   help="compare with git revision REV (bare --against: HEAD, i.e. the uncommitted "
                        "changes) instead of the standalone benchmark; see below")
    p.add_argument("--new", metavar="REV", help="with --against: the new side is REV's scripts/ instead "
                                                "of this working tree's")
    p.add_argument("--repeats", type=int, help="with --against: stretches per version and workload "
                                               "(default 7, --quick 2)")
    p.add_argument("--md", help="with --against: Markdown table (default paper_figures/ENGINE_BENCH.md; "
                                "'-' for none)")
    p.add_argument("--note", default="", help="with --against: a paragraph for the Markdown, under the table")
    a = p.parse_args(argv)
    if a.against:
        repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        res = compare(repo, a.against, a.new, a.repeats or (2 if a.quick else 7), a.quick)
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w") as fh:
            json.dump(res, fh, indent=2)
        md = a.md or os.path.join(repo, "paper_figures", "ENGINE_BENCH.md")
        if md != "-":
            import shlex
            cmd = "python3 scripts/bench_engine.py " + shlex.join(argv if argv is not None else sys.argv[1:])
            with open(md, "w") as fh:
                fh.write(markdown(res, cmd, a.note))
        return
    run.warm_jit()
    reps = 2 if a.quick else 5
    res = {"machine": platform.machine(), "python": platform.python_version(), "cpu_count": os.cpu_count()}
    res["jit_warm_cache"] = first_collision_latency()
    res["fig1a"] = fig1a(reps, 2.0 if a.quick else 20.0)
    Ns = [64, 256, 1000] if a.quick else [64, 256, 1000, 4000, 10000]
    res["scaling_phi0.1"] = [periodic(N, 0.1, reps, 2e4 if a.quick else 5e5) for N in Ns]
    base = res["scaling_phi0.1"][0]["us_per_collision"]
    for row in res["scaling_phi0.1"]:
        row["cost_ratio_to_smallest"] = row["us_per_collision"] / base
        row["log_ratio"] = math.log(row["N"]) / math.log(res["scaling_phi0.1"][0]["N"])
    if not a.quick:
        res["periodic_N32000"] = [periodic(32000, phi, reps, 1e6) for phi in (0.1, 0.3)]
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(res, fh, indent=2)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
