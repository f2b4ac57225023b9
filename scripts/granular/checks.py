"""One check model for the validation scenes, the stability cases and the paper comparison.

A check is a dict (``check``): name, value, tolerance, op, err (statistical error of value),
measured/reference (the raw numbers compared), unit, note and kind. ``status`` gives
'pass' | 'FAIL' | 'inconclusive' | 'info'. ``kind`` is "physics" (a result against an independent
reference), "bookkeeping" (an identity or a counter that holds by construction unless the code is
broken; judged, but not a physics pass) or "info". ``describe`` writes a check's expectation as
text, so a report's "expected" column comes from the checks themselves.

``verdict`` is the three-level rule for an MD value against a model (used by the summary).
"""
from __future__ import annotations

import math

import numpy as np

OPS = ("abs<=", "<=", ">=", "info")
KINDS = ("physics", "bookkeeping", "info")
RESOLVE_FRACTION = 1.0 / 3.0     # an |deviation| <= tol check needs err <= tol/3 to be conclusive


def check(name, value, tolerance, op="abs<=", err=math.nan, reference=math.nan, measured=math.nan,
          unit="1", note="", kind="physics"):
    """Pass if |value| <= tolerance ("abs<="), value <= tolerance ("<=") or value >= tolerance
    (">="); "info" rows are reported, not judged. A NaN value never passes."""
    if op not in OPS:
        raise ValueError(f"op must be one of {OPS}")
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}")
    if op == "info":
        kind = "info"
    value = float(value)
    if op == "abs<=":
        ok = abs(value) <= tolerance
    elif op == "<=":
        ok = value <= tolerance
    elif op == ">=":
        ok = value >= tolerance
    else:
        ok = True
    err = float(err)
    # a deviation whose statistical error is not well below the tolerance cannot decide the check
    resolved = (op != "abs<=" or not math.isfinite(err) or err <= RESOLVE_FRACTION * tolerance
                or abs(value) - tolerance > 3.0 * err)         # failed by more than 3 errors
    return dict(name=name, value=value, tolerance=float(tolerance), op=op, err=err,
                reference=float(reference), measured=float(measured), unit=unit, note=note, kind=kind,
                passed=bool(ok and math.isfinite(value)), resolved=bool(resolved))


def status(c) -> str:
    """'pass', 'FAIL', 'inconclusive' (statistical error above RESOLVE_FRACTION x tolerance) or 'info'."""
    if c["op"] == "info":
        return "info"
    if not c["resolved"]:
        return "inconclusive"
    return "pass" if c["passed"] else "FAIL"


def all_pass(checks) -> bool:
    """Every judged check passes (info rows aside); an empty list is not a pass."""
    judged = [c for c in checks if c["op"] != "info"]
    return bool(judged) and all(status(c) == "pass" for c in judged)


def _num(x):
    if isinstance(x, (int, np.integer)) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e7):
        return str(int(x))
    return f"{x:.3g}"


def describe(c) -> str:
    """The expectation of a check as text, e.g. 'rate / Enskog - 1: |x| <= 0.03'."""
    u = "" if c["unit"] in ("1", "", "count") else f" {c['unit']}"
    if c["op"] == "info":
        return f"{c['name']} (reported)"
    rel = {"abs<=": "|x| <= ", "<=": "<= ", ">=": ">= "}[c["op"]]
    tag = " [bookkeeping]" if c.get("kind") == "bookkeeping" else ""
    return f"{c['name']} {rel}{_num(c['tolerance'])}{u}{tag}"


def expected_text(checks) -> str:
    return "; ".join(describe(c) for c in checks)


def failed_text(checks) -> str:
    bad = [c for c in checks if status(c) in ("FAIL", "inconclusive")]
    return "; ".join(f"{status(c)}: {c['name']} = {_num(c['value'])}" for c in bad)


def checks_dataset(checks):
    """The list of :func:`check` dicts as variables along the dim ``check``."""
    import xarray as xr
    ds = xr.Dataset(coords={"check": [c["name"] for c in checks]})
    for k in ("value", "tolerance", "err", "reference", "measured"):
        ds[f"check_{k}"] = ("check", np.array([c[k] for c in checks], dtype=float))
        ds[f"check_{k}"].attrs["units"] = "1"
    for k in ("op", "unit", "note", "kind"):
        ds[f"check_{k}"] = ("check", np.array([c.get(k, "physics") for c in checks], dtype=object).astype(str))
    for k in ("passed", "resolved"):
        ds[f"check_{k}"] = ("check", np.array([int(c[k]) for c in checks], dtype=np.int8))
        ds[f"check_{k}"].attrs["units"] = "1"
    return ds


def read_checks(ds):
    """The checks stored in a dataset, as a list of dicts (files without ``check_kind``: physics)."""
    out = []
    for i, name in enumerate(ds["check"].values):
        c = {"name": str(name)}
        for k in ("value", "tolerance", "err", "reference", "measured"):
            c[k] = float(ds[f"check_{k}"].values[i])
        for k in ("op", "unit", "note"):
            c[k] = str(ds[f"check_{k}"].values[i])
        c["kind"] = str(ds["check_kind"].values[i]) if "check_kind" in ds else (
            "info" if c["op"] == "info" else "physics")
        c["passed"] = bool(ds["check_passed"].values[i])
        c["resolved"] = bool(ds["check_resolved"].values[i])
        out.append(c)
    return out


# --------------------------------------------------------------------------- MD vs a model
AGREE, WITHIN_ACCURACY, DISAGREE = "agrees within errors", "agrees within the model's accuracy", "disagrees"
LEVELS = (AGREE, WITHIN_ACCURACY, DISAGREE)


def verdict(md, md_err, model, rel_tol, n_sigma=3.0) -> dict:
    """Three-level verdict of an MD value against a model prediction.

    significance = (md - model)/md_err, size = (md - model)/|model|.
    AGREE: |significance| <= n_sigma. WITHIN_ACCURACY: significant, but |size| <= rel_tol (the
    model's stated accuracy). DISAGREE: otherwise, or any input not finite (never a silent agree).
    """
    md, md_err, model = float(md), float(md_err), float(model)
    d = md - model
    sig = d / md_err if md_err > 0 else (0.0 if d == 0 else math.copysign(math.inf, d))
    size = d / abs(model) if model != 0 else math.inf
    if not (math.isfinite(md) and math.isfinite(model) and md_err >= 0 and math.isfinite(md_err)):
        level = DISAGREE
    elif abs(sig) <= n_sigma:
        level = AGREE
    elif abs(size) <= rel_tol:
        level = WITHIN_ACCURACY
    else:
        level = DISAGREE
    return {"level": level, "sigma": sig, "rel": size}


def combine_verdicts(levels) -> str | None:
    """A claim over several values: the worst of its points' levels (None if there are none)."""
    levels = list(levels)
    if not levels:
        return None
    return max(levels, key=LEVELS.index)


def difference_verdict(d1, e1, d2, e2, rel_scale, rel_tol, n_sigma=3.0) -> dict:
    """Whether two deviations (e.g. MD - model at N = 20 and at N = 50) are equal: the verdict of
    d2 - d1 against 0, with the size taken relative to ``rel_scale``."""
    diff = float(d2) - float(d1)
    err = math.hypot(float(e1), float(e2))
    v = verdict(diff, err, 0.0, math.inf)
    size = diff / abs(rel_scale)
    v["rel"] = size
    if v["level"] != AGREE:
        v["level"] = WITHIN_ACCURACY if abs(size) <= rel_tol else DISAGREE
    return v


# --------------------------------------------------------------------------- plate contact health
EPS = float(np.finfo(float).eps)
SNAP_ULPS = 16.0     # a few roundings of the largest term of z(t) - r_p - z_plate(t)


def snap_bound(scale, floor=0.0):
    """Bound [m] of the snap distance at a plate event: SNAP_ULPS ulps of ``scale``, the largest
    term that enters the contact height (e.g. z0, v s or g s^2/2 of the flight, a w t), plus
    ``floor``, the gap the engine accepts as a contact (its H_TOL for the sine plate)."""
    return float(floor) + SNAP_ULPS * EPS * float(scale)


def plate_contact_checks(label, snap_max, n_cap, scale, floor):
    """The sine-plate search never at its iteration cap, and the largest snap onto the plate (either
    sign) of round-off size. ``floor`` is the engine's contact criterion [m] (the callers in
    stability/validation pass it: this module does not import the engine). ``None`` (an engine
    that does not record them) gives FAIL rows, so a missing counter can never read as a pass."""
    bound = snap_bound(scale, floor)
    cap = math.nan if n_cap is None else float(n_cap)
    snap = math.nan if snap_max is None else abs(float(snap_max))
    note = "" if n_cap is not None and snap_max is not None else "not recorded by this engine"
    return [check(f"{label}: sine-plate searches at their iteration cap", cap, 0, op="<=", unit="count",
                  kind="bookkeeping", note=note),
            check(f"{label}: largest snap onto the plate |plate_snap_max|", snap, bound, op="<=", unit="m",
                  kind="bookkeeping",
                  note=f"bound {floor:.2g} m (contact criterion) + {SNAP_ULPS:g} eps x {float(scale):.3g} m = {bound:.2g} m" + (f"; {note}" if note else ""))]
