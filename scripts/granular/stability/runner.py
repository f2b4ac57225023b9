"""The case registry (:data:`CASES`) and the runner: a case in this process (:func:`run_case_inline`)
or in a forked child under a wall-clock guard (:func:`run_case`); one case's file
(:func:`write_case`) and the summary of all (:func:`combine`)."""
from __future__ import annotations

import math
import time

from . import dense_cases, driven_cases, exact_cases, input_cases, theory_cases
from .record import Record, dataset_to_records, records_to_dataset

LEVELS = ("quick", "full")


def _registry():
    reg = {}

    def add(name, fn, group, wall_quick, wall_full, *args):
        reg[name] = {"fn": fn, "args": args, "group": group, "wall": {"quick": wall_quick, "full": wall_full}}
    for e in (0.3, 0.5):
        add(f"collapse_hcs_ep{e}", dense_cases.case_collapse_hcs, "engine", 120, 900, e)
        add(f"collapse_bed_ep{e}", dense_cases.case_collapse_bed, "engine", 120, 900, e)
    add("no_dissipation", driven_cases.case_no_dissipation, "engine", 120, 300)
    add("weak_shaking", dense_cases.case_weak_shaking, "engine", 60, 300)
    add("weak_shaking_warmup_budget", dense_cases.case_weak_shaking_warmup_budget, "engine", 10, 60)
    add("strong_shaking_G161", driven_cases.case_strong_shaking, "engine", 120, 900, 200.0)
    add("strong_shaking_G1600", driven_cases.case_strong_shaking, "engine", 120, 900, 632.0)
    add("grazing_hf", driven_cases.case_grazing_hf, "engine", 120, 900)
    add("single_static_elastic", exact_cases.case_single_static_elastic, "engine", 60, 300)
    add("single_sine_qin", exact_cases.case_single_sine_qin, "engine", 60, 600)
    add("column_1d", dense_cases.case_column_1d, "engine", 60, 300)
    add("walls_ew0", driven_cases.case_walls_ew0, "engine", 120, 900)
    add("tall_flight_static", exact_cases.case_tall_flight, "engine", 60, 120, "static")
    add("tall_flight_sine", exact_cases.case_tall_flight, "engine", 60, 120, "sine")
    add("tall_flight_walls", exact_cases.case_tall_flight_walls, "engine", 60, 120)
    add("long_elastic", exact_cases.case_long_elastic, "engine", 120, 1800)
    add("theory_FG_limits", theory_cases.case_theory_FG_limits, "theory", 60, 120)
    add("theory_psi_range", theory_cases.case_theory_psi_range, "theory", 60, 300)
    add("theory_psi_mc", theory_cases.case_theory_psi_mc, "theory", 120, 900)
    add("theory_theta_ep", theory_cases.case_theory_theta_ep, "theory", 60, 120)
    add("theory_solver", theory_cases.case_theory_solver, "theory", 120, 600)
    for name, _, _ in input_cases.BAD_CLI:
        add(f"cli_{name}", input_cases.case_bad_cli, "input", 120, 120, name)
    return reg


CASES = _registry()


def case_names(group=None):
    return [k for k, v in CASES.items() if group is None or v["group"] == group]


def case_levels(cases, level, long=()):
    """The level each case runs at inside the suite: ``level``, except the ``long`` cases, whose
    full-level claim needs a long run (they run at quick there, and at ``level`` on their own)."""
    unknown = [c for c in long if c not in cases]
    if unknown:
        raise ValueError(f"stability.long: {unknown} not among the cases run")
    if level not in LEVELS:
        raise ValueError(f"stability level {level!r}: one of {LEVELS}")
    return {c: "quick" if c in long else level for c in cases}


def run_case_inline(name, level="quick") -> Record:
    """Run a case in this process (no wall-clock guard); exceptions propagate."""
    if level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS}, got {level!r}")
    spec = CASES[name]
    w0, c0 = time.time(), time.process_time()
    rec = spec["fn"](level, *spec["args"])
    rec.case, rec.group, rec.level = name, spec["group"], level
    rec.wall_s = time.time() - w0
    if not math.isfinite(rec.cpu_s):
        rec.cpu_s = time.process_time() - c0
    return rec


def _child(conn, name, level):
    try:
        rec = run_case_inline(name, level)
        conn.send(("ok", rec.as_dict()))
    except BaseException as e:  # noqa: BLE001 - reported as the case's outcome
        import traceback
        conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc()))
    finally:
        conn.close()


def run_case(name, level="quick", wall_s=None, log=None) -> Record:
    """Run a case in a forked child under a wall-clock guard. A case that does not finish in
    ``wall_s`` seconds is killed and reported as a hang; an exception is reported as an error.
    Either way the result is a Record with passed = False, never a hung caller."""
    import multiprocessing as mp
    log = log or (lambda m: None)
    spec = CASES[name]
    wall_s = float(wall_s if wall_s is not None else spec["wall"][level])
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    w0 = time.time()
    p = ctx.Process(target=_child, args=(child, name, level), daemon=True)
    p.start()
    child.close()
    msg = None
    if parent.poll(wall_s):
        try:
            msg = parent.recv()
        except EOFError:
            msg = None
    elapsed = time.time() - w0
    if p.is_alive():
        p.kill()
    p.join(5)
    base = Record(case=name, group=spec["group"], level=level, wall_s=elapsed)
    base.expected = " ".join((spec["fn"].__doc__ or "").split())
    if msg is None:
        if elapsed >= wall_s:
            base.outcome = f"HANG: killed by the wall-clock guard after {elapsed:.0f} s"
        else:
            base.outcome = f"CRASH: the case process died (exit code {p.exitcode})"
        log(base.outcome)
        return base
    if msg[0] == "error":
        base.outcome = f"ERROR: {msg[1]}"
        log(msg[2])
        return base
    d = msg[1]
    rec = Record(**{**d, "metrics": d["metrics"]})
    rec.wall_s = elapsed
    return rec


def write_case(rec: Record, path):
    from ..io import write_netcdf
    return write_netcdf(records_to_dataset([rec]), path)


def combine(paths, out):
    """Concatenate per-case files into the summary (in the given order)."""
    import xarray as xr

    from ..io import write_netcdf
    recs = []
    for p in paths:
        with xr.open_dataset(p) as ds:
            recs.extend(dataset_to_records(ds.load()))
    return write_netcdf(records_to_dataset(recs), out)
