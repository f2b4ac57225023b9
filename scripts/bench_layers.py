"""Cell layers of a one-column box: measured against modelled speed (granular.run.layer_cost).

    python scripts/bench_layers.py --runs sine/N100_rp1.18e-3_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81 \\
        --splits 1 2 3 4 6 --out results/benchmarks/layers.json

For each run of config.yaml's plan: the warm-up as simulate does it (20 s, snapshots and counts of
its second half), then one state per layer height L / k (each warmed up alike, the same seed),
re-cut with run.relayout, advanced in turns (k = 1, 2, ... then backwards, in one process: the same
machine load). Reported per height: CPU per collision, events and crossings per collision, the
measured speed-up against k = 1 (median of the per-turn ratios, and their range) and the modelled
one (run.layer_cost). MODEL.md, "Cell layers", quotes this table.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from granular import engine, run
from granular import workflow as wf
from granular.params import Diagnostics, Physics, RunControl
from granular.theory import match_frequency

HERE = Path(__file__).resolve().parents[1]


def _collisions(st):
    return int(st.C[engine.C_PP] + st.C[engine.C_WALL] + st.C[engine.C_PLATE])


def warmed_up(ph, ctrl, diag):
    """The state after the warm-up as simulate runs it, with 10 snapshots (run.layer_snapshot)
    and layer_cost's rates from its second half."""
    st = run.make_state(ph, ctrl, diag)
    dt = ctrl.dt_sample
    n_half = int(round(0.5 * ctrl.t_warmup / dt))
    run.advance_samples(st, n_half)
    run.rebase(st, ph)
    C0, snaps, m = st.C.copy(), [], max(1, n_half // 10)
    for _ in range(10):
        run.advance_samples(st, m)
        run.rebase(st, ph)
        snaps.append(run.layer_snapshot(st))
    return st, snaps, run.layer_rates(st.C - C0, 10 * m * dt, 1.0 / dt)


def measure(ph, ctrl, diag, splits, chunk_s, turns):
    states = {}
    for k in splits:                                # the same seed: the same warmed-up state
        st, snaps, rates = warmed_up(ph, ctrl, diag)
        wz0, ncz0 = float(st.P[engine.P_WZ]), int(st.I[engine.I_NCZ])
        if k > 1:
            run.relayout(st, wz0 / k)
        states[k] = st
    dt = ctrl.dt_sample
    cost0 = run.layer_cost(snaps, wz0, ncz0, rates)
    modelled = {k: cost0 / run.layer_cost(snaps, wz0 / k, run.layer_count(ncz0, wz0, wz0 / k), rates) for k in splits}
    n = max(1, int(round(chunk_s / dt)))
    per = {k: [] for k in splits}
    tot = {k: np.zeros(3) for k in splits}
    prof = np.zeros((int(st.I[engine.I_NZB]), engine.NPR))
    S = np.zeros((n, engine.NS))
    for t in range(turns):
        for k in (splits if t % 2 == 0 else splits[::-1]):
            s = states[k]
            c0, e0, x0 = _collisions(s), s.C[engine.C_EVENTS], s.C[engine.C_CELL]
            t0 = time.process_time()
            run.advance_samples(s, n, S=S, prof=prof)
            cpu = time.process_time() - t0
            run.rebase(s, ph)
            dc = _collisions(s) - c0
            per[k].append(cpu / dc)
            tot[k] += (dc, s.C[engine.C_EVENTS] - e0, s.C[engine.C_CELL] - x0)
    out = {}
    for k in splits:
        ratios = [a / b for a, b in zip(per[splits[0]], per[k])]
        out[k] = {"height_m": wz0 / k, "ns_per_collision": 1e9 * statistics.median(per[k]),
                  "events_per_collision": tot[k][1] / tot[k][0], "crossings_per_collision": tot[k][2] / tot[k][0],
                  "speedup": statistics.median(ratios), "speedup_range": [min(ratios), max(ratios)],
                  "modelled": modelled[k]}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(HERE / "config.yaml"))
    ap.add_argument("--runs", nargs="+", required=True, help="run keys <family>/<point> of the config's plan")
    ap.add_argument("--splits", nargs="+", type=int, default=[1, 2, 3, 4, 6], help="layer heights L / k")
    ap.add_argument("--chunk-s", type=float, default=15.0, help="simulated seconds per turn")
    ap.add_argument("--turns", type=int, default=8)
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    a = ap.parse_args(argv)
    if a.splits[0] != 1:
        ap.error("the first split must be 1 (the box's width: the reference)")
    plan = wf.plan(yaml.safe_load(Path(a.config).read_text()), match_frequency=match_frequency)
    run.warm_jit()
    res = {}
    for key in a.runs:
        r = plan.runs[key]
        ph = Physics(**r.physics)
        ctrl = RunControl(**{**r.control, "progress_s": 0.0})
        res[key] = measure(ph, ctrl, Diagnostics(**r.diagnostics), a.splits, a.chunk_s, a.turns)
        for k, m in res[key].items():
            print(f"{key} L/{k} ({1e3 * m['height_m']:.3g} mm): {m['ns_per_collision']:.0f} ns/collision, "
                  f"{m['events_per_collision']:.2f} events and {m['crossings_per_collision']:.2f} crossings "
                  f"per collision; speed-up {m['speedup']:.3f} ({m['speedup_range'][0]:.3f}-{m['speedup_range'][1]:.3f}), "
                  f"modelled {m['modelled']:.3f}", flush=True)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(res, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
