"""The result of one stability case (:class:`Record`, judged from its checks) and its netCDF form:
one row per case along dim ``case`` (:func:`records_to_dataset`, :func:`dataset_to_records`)."""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from .. import checks as checking


@dataclass
class Record:
    case: str
    group: str = ""
    expected: str = ""
    outcome: str = ""
    passed: bool = False
    conservation: str = "n/a"
    overlap: str = "n/a"
    guards: str = "n/a"
    n_guard_tc: int = -1
    n_guard_stick: int = -1
    n_plate_fix: int = -1
    n_events: int = -1
    wall_s: float = math.nan
    cpu_s: float = math.nan
    level: str = ""
    metrics: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)

    def as_dict(self):
        d = dataclasses.asdict(self)
        d["metrics"] = {k: _plain(v) for k, v in self.metrics.items()}
        d["checks"] = [{k: _plain(v) for k, v in c.items()} for c in self.checks]
        return d

    def judge(self, checks, intro=""):
        """State the case's expectation once, as checks (granular.checks): ``expected`` is their
        text, ``passed`` is every judged check passing, and failed checks are named in the outcome."""
        self.checks = list(checks)
        self.expected = (intro + ": " if intro else "") + checking.expected_text(self.checks)
        self.passed = checking.all_pass(self.checks)
        bad = checking.failed_text(self.checks)
        if bad:
            self.outcome = (self.outcome + "; " if self.outcome else "") + bad


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v



def records_to_dataset(records):
    """One row per case along dim ``case`` (strings, counts, times, metrics as JSON)."""
    import xarray as xr

    from ..io import provenance
    recs = [r if isinstance(r, Record) else Record(**r) for r in records]
    cases = [r.case for r in recs]
    ds = xr.Dataset(coords={"case": ("case", cases)})
    for k in ("group", "expected", "outcome", "conservation", "overlap", "guards", "level"):
        ds[k] = ("case", np.array([getattr(r, k) for r in recs], dtype=object))
    ds["passed"] = ("case", np.array([int(r.passed) for r in recs], dtype=np.int8))
    ds["passed"].attrs.update(units="1", long_name="1 if the case showed its expected behaviour")
    for k, ln in (("n_guard_tc", "TC collapse-guard actions"), ("n_guard_stick", "sticking-guard actions"),
                  ("n_plate_fix", "particles found below the plate (must be 0)"), ("n_events", "events processed")):
        ds[k] = ("case", np.array([getattr(r, k) for r in recs], dtype=np.int64))
        ds[k].attrs.update(units="1", long_name=ln + " (-1: not applicable)")
    for k, ln in (("wall_s", "wall-clock time of the case"), ("cpu_s", "CPU time of the case's event loops")):
        ds[k] = ("case", np.array([r.wall_s if k == "wall_s" else r.cpu_s for r in recs], dtype=float))
        ds[k].attrs.update(units="s", long_name=ln)
    ds["metrics"] = ("case", np.array([json.dumps({k: _json_num(v) for k, v in r.metrics.items()}, sort_keys=True)
                                       for r in recs], dtype=object))
    ds["checks"] = ("case", np.array([json.dumps([{k: _json_num(v) for k, v in c.items()} for c in r.checks])
                                      for r in recs], dtype=object))
    ds.attrs.update(provenance())
    ds.attrs["n_cases"] = len(recs)
    ds.attrs["n_passed"] = int(sum(r.passed for r in recs))
    return ds


def _json_num(v):
    v = _plain(v)
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def dataset_to_records(ds):
    out = []
    for i in range(ds.sizes["case"]):
        row = {k: ds[k].values[i] for k in ds.data_vars}
        out.append(Record(case=str(ds["case"].values[i]), group=str(row["group"]), expected=str(row["expected"]),
                          outcome=str(row["outcome"]), passed=bool(row["passed"]), conservation=str(row["conservation"]),
                          overlap=str(row["overlap"]), guards=str(row["guards"]), n_guard_tc=int(row["n_guard_tc"]),
                          n_guard_stick=int(row["n_guard_stick"]), n_plate_fix=int(row["n_plate_fix"]),
                          n_events=int(row["n_events"]), wall_s=float(row["wall_s"]), cpu_s=float(row["cpu_s"]),
                          level=str(row["level"]), metrics=json.loads(str(row["metrics"])),
                          checks=[_check_back(c) for c in json.loads(str(row.get("checks", "[]")))]))
    return out


def _check_back(c):
    for k in ("value", "tolerance", "err", "reference", "measured"):
        c[k] = float(c[k])          # "nan"/"inf" were written as strings
    return c
