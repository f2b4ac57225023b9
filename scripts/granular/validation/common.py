"""What every validation scene shares: the check model (re-exported from granular.checks), the
engine's plate-contact health checks, and the periodic-cube set-up of the gas scenes."""
from __future__ import annotations

import math

from .. import checks as _checks
from .. import engine
from ..checks import OPS, RESOLVE_FRACTION, check, checks_dataset, read_checks, status  # noqa: F401
from ..params import Diagnostics, Physics


# the engine-facing halves of the plate-contact checks live beside their users (here and in
# stability), so granular.checks itself does not depend on the engine
def engine_plate_health(st):
    """(plate_snap_max [m], n_plate_search_cap) of a run state, from granular.run.run_checks;
    (None, None) for an engine without them (plate_contact_checks then fails)."""
    from .. import run
    if not hasattr(run, "run_checks"):
        return None, None
    rc = run.run_checks(st)
    return rc["plate_snap_max"], rc["n_plate_search_cap"]


def plate_contact_checks(label, snap_max, n_cap, scale, floor=None):
    """granular.checks.plate_contact_checks with the engine's sine-plate contact criterion
    (engine.H_TOL) as the floor unless ``floor`` is given."""
    floor = float(getattr(engine, "H_TOL", 0.0)) if floor is None else floor
    return _checks.plate_contact_checks(label, snap_max, n_cap, scale, floor)


def periodic_physics(N, phi, e_p=1.0):
    r = 0.5
    L = (N * (4.0 / 3.0) * math.pi * r ** 3 / phi) ** (1.0 / 3.0)
    return Physics(N=N, r_p=r, L=L, e_p=e_p, e_w=1.0, drive="static", a=0.0, g=0.0, boundary="periodic")


NO_DIAG = Diagnostics(profiles=False, hist=False, budget=False)

