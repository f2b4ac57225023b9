"""Engine probes for the engine cases: overlap and containment of a state, the engine's counters
and guard counts, plate-contact health, and a timed ``simulate()``. The engine is imported lazily."""
from __future__ import annotations

import math
import time

import numpy as np

from .. import checks
from .common import nan_max, short

OVERLAP_TOL = 1e-9        # relative: pair distance >= 2 r_p (1 - tol), walls r_p (1 - tol)
PLATE_TOL = 1e-12         # [m] a particle centre may sit below r_p + z_plate by round-off only
T_C_DEFAULT = 1e-7        # RunControl.t_c default


def engine_modules():
    from .. import engine
    from .. import run
    return engine, run


def engine_contact_floor():
    """The engine's sine-plate contact criterion [m] (a gap below it is a contact), 0 if none."""
    engine, _ = engine_modules()
    return float(getattr(engine, "H_TOL", 0.0))


def engine_plate_health(st):
    """(plate_snap_max [m], n_plate_search_cap) of a run state, from granular.run.run_checks;
    (None, None) for an engine without them (plate_contact_checks then fails)."""
    _, run = engine_modules()
    if not hasattr(run, "run_checks"):
        return None, None
    rc = run.run_checks(st)
    return rc["plate_snap_max"], rc["n_plate_search_cap"]


def plate_contact_checks(label, snap_max, n_cap, scale):
    """granular.checks.plate_contact_checks with the engine's contact criterion as the floor (kept
    here, not in granular.checks, so that the theory cases do not depend on the engine)."""
    return checks.plate_contact_checks(label, snap_max, n_cap, scale, engine_contact_floor())


def state_check(st, ph) -> dict:
    """Overlap and containment of the state now (every particle moved to the current time).

    Returns min_pair (min distance / (2 r_p) - 1; minimum images if periodic), min_wall (min
    distance of a centre to a side wall minus r_p, relative to r_p), min_plate (min height of a
    centre above r_p + plate [m]) and finite (all positions and velocities finite)."""
    engine, _ = engine_modules()
    st.synchronise()
    p = st.pos
    r, L = ph.r_p, ph.L
    out = {"finite": bool(np.isfinite(st.pos).all() and np.isfinite(st.vel).all())}
    if st.N > 1:
        d = p[:, None, :] - p[None, :, :]
        if ph.boundary == "periodic":
            d -= L * np.round(d / L)
        dist = np.sqrt((d ** 2).sum(axis=2))
        np.fill_diagonal(dist, np.inf)
        out["min_pair"] = float(dist.min() / (2 * r) - 1.0)
    else:
        out["min_pair"] = math.inf
    if ph.boundary == "box":
        w = np.minimum(p[:, :2] - r, L - r - p[:, :2])
        out["min_wall"] = float(w.min() / r)
        zb = engine.plate_z(st.now, st.P, st.I)
        out["min_plate"] = float((p[:, 2] - r - zb).min())
    else:
        out["min_wall"] = math.inf
        out["min_plate"] = math.inf
    return out


class Worst:
    """Running worst (minimum) of the state checks over a run."""

    def __init__(self):
        self.min_pair = math.inf
        self.min_wall = math.inf
        self.min_plate = math.inf
        self.finite = True
        self.n = 0

    def add(self, c):
        self.min_pair = -nan_max(-self.min_pair, -c["min_pair"])      # NaN -> -inf (fails)
        self.min_wall = -nan_max(-self.min_wall, -c["min_wall"])
        self.min_plate = -nan_max(-self.min_plate, -c["min_plate"])
        self.finite &= c["finite"]
        self.n += 1

    def ok(self):
        return (self.finite and self.min_pair > -OVERLAP_TOL and self.min_wall > -OVERLAP_TOL
                and self.min_plate > -PLATE_TOL)

    def text(self):
        s = f"{self.n} checks: min pair gap {short(self.min_pair)}·2r_p"
        if math.isfinite(self.min_wall):
            s += f", wall {short(self.min_wall)}·r_p, plate {short(self.min_plate)} m"
        s += "" if self.finite else ", NON-FINITE state"
        return s + (" — ok" if self.ok() else " — OVERLAP")

    def metrics(self):
        return {"min_pair_gap": self.min_pair, "min_wall_gap": self.min_wall, "min_plate_gap": self.min_plate,
                "state_finite": self.finite, "n_state_checks": self.n}


def engine_counts(st):
    engine, _ = engine_modules()
    C = st.C
    return {"n_events": int(C[engine.C_EVENTS]), "n_pp": int(C[engine.C_PP]), "n_wall": int(C[engine.C_WALL]),
            "n_plate": int(C[engine.C_PLATE]), "n_guard_tc": int(C[engine.C_GUARD_TC]),
            "n_guard_stick": int(C[engine.C_GUARD_STICK]), "n_plate_fix": int(C[engine.C_PLATE_FIX]),
            "plate_iter": int(C[engine.C_PLATE_ITER])}


def guards_text(tc, stick, fix, extra=""):
    return f"TC {tc}, stick {stick}, plate_fix {fix}" + (f"; {extra}" if extra else "")


def set_guards(rec, tc, stick, fix):
    rec.n_guard_tc, rec.n_guard_stick, rec.n_plate_fix = int(tc), int(stick), int(fix)
    rec.guards = guards_text(tc, stick, fix)


def finite_outputs(ds, names=("theta", "theta_err", "T_xy_mean", "T_z_mean", "Q_in", "Q_pp", "Q_w", "Q_z")):
    bad = [k for k in names if k in ds and not np.isfinite(float(ds[k]))]
    return not bad, bad


def timed_simulate(ph, ctrl, diag):
    _, run = engine_modules()
    c0 = time.process_time()
    ds = run.simulate(ph, ctrl, diag)
    return ds, time.process_time() - c0
