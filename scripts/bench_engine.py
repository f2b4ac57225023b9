"""Engine benchmark: collisions per second on the paper's Fig. 1a scene and on the periodic
elastic hard-sphere gas (the system other event-driven codes publish), and the cost per
collision against N at fixed solid fraction.

    python scripts/bench_engine.py --out results/benchmarks/engine.json [--quick]

Reports rates (collisions / CPU second of the event loop, JIT excluded) and ratios, each the
median of a few repeats; the machine is noisy, so single wall times are never quoted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys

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
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
        out.append(_time.time() - t0)
    return {"process_start_to_first_event_s": statistics.median(out)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--quick", action="store_true", help="small sizes and few repeats (CI smoke run)")
    a = p.parse_args(argv)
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
