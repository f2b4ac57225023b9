"""The speed scene: collisions per CPU second of the elastic periodic gas (the system other
event-driven codes publish), shared with scripts/bench_engine.py."""
from __future__ import annotations

import math
import statistics

import numpy as np

from .. import engine
from ..params import Diagnostics, Physics, RunControl


def loop_rates(st, n_samples, repeats):
    """Median collisions/s, events/s and simulated s per CPU s over ``repeats`` stretches of
    ``n_samples`` samples (CPU time of the event loop)."""
    from .. import run
    coll, ev, sim = [], [], []
    for _ in range(repeats):
        c0 = st.C.copy()
        _, _, _, cpu = run.advance_samples(st, n_samples)
        d = st.C - c0
        ncol = d[engine.C_PP] + d[engine.C_WALL] + d[engine.C_PLATE]
        coll.append(ncol / cpu)
        ev.append(d[engine.C_EVENTS] / cpu)
        sim.append(n_samples * st.P[engine.P_DT] / cpu)
    return statistics.median(coll), statistics.median(ev), statistics.median(sim)


def periodic(N, phi, repeats, n_coll_target):
    """Rates of the elastic periodic gas of N spheres (r = 0.5) at solid fraction phi, each
    stretch ~``n_coll_target`` collisions, after melting the initial lattice."""
    from .. import run
    r = 0.5
    L = (N * (4 / 3) * math.pi * r ** 3 / phi) ** (1 / 3)
    ph = Physics(N=N, r_p=r, L=L, e_p=1.0, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")
    # sample interval ~ 1/4 of the mean free time, so sampling costs little
    chi = (1 - phi / 2) / (1 - phi) ** 3
    n = N / L ** 3
    omega = 4 * math.sqrt(math.pi) * n * (2 * r) ** 2 * chi      # Enskog rate at T = 1
    dt = 4.0 / omega
    st = run.make_state(ph, RunControl(dt_sample=dt, seed=1, T0=1.0), Diagnostics(profiles=False, budget=False))
    run.advance_samples(st, max(5, int(2 * 3 / (omega * dt))))     # melt the lattice: ~3 coll/particle
    n_samples = max(5, int(n_coll_target / (0.5 * N * omega * dt)))
    c, e, _ = loop_rates(st, n_samples, repeats)
    return {"N": N, "phi": phi, "collisions_per_s": c, "events_per_s": e,
            "us_per_collision": 1e6 / c, "cells_per_side": int(st.I[engine.I_NCX])}


def scene_speed(cfg, periodic_bench=periodic):
    """Collisions per CPU second of the elastic periodic gas (``periodic_bench``:
    ``periodic(N, phi, repeats, n_coll_target)`` or a stand-in)."""
    import xarray as xr
    phis = [float(p) for p in cfg["phi"]]
    rows = [periodic_bench(int(cfg["N"]), p, int(cfg["repeats"]), float(cfg["n_coll"])) for p in phis]
    ds = xr.Dataset(coords={"phi": phis})
    ds["collisions_per_s"] = ("phi", np.array([r["collisions_per_s"] for r in rows]))
    ds["events_per_s"] = ("phi", np.array([r["events_per_s"] for r in rows]))
    ds["us_per_collision"] = ("phi", np.array([r["us_per_collision"] for r in rows]))
    ds["collisions_per_s"].attrs["units"] = ds["events_per_s"].attrs["units"] = "s-1"
    ds["us_per_collision"].attrs["units"] = "us"
    ref = float(cfg.get("reference_collisions_per_s", 3.7e5))
    ds.attrs.update(N=int(cfg["N"]), repeats=int(cfg["repeats"]), n_coll=float(cfg["n_coll"]),
                    reference_collisions_per_s=ref,
                    reference_note="best C event-driven code on this kind of machine")
    return ds
