"""Checks of a workflow run through SLURM against a local run of the same config (used by
tests/cluster/test_slurm.sh; the functions are unit-tested in tests/test_cluster.py).

    python tests/cluster/check_slurm_run.py --local L/results/test --slurm S/results/test \
        --slurm-log S.log --slurm-logdir S/.snakemake/slurm_logs --jobcomp jobcomp.txt

1. Every job of the SLURM run except the target-only local rules ran inside a SLURM job: its outputs
   appear in a SLURM job's log, that SLURM job was submitted by this run, and slurmctld's job
   completion record says COMPLETED. Every netCDF file of the SLURM run names its SLURM job
   (``slurm_job_id``); no file of the local run does.
2. The netCDF results (runs, scenes, theory, figure data) equal the local run's value for value
   (same seeds, bit-identical engine), apart from timing and provenance fields listed below.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from snakemake_log import parse_jobs  # noqa: E402  (tests/snakemake_log.py)

# fields that measure the machine, not the physics: CPU/wall clocks and when/where a file was made
# (a scene file holds its runs' attributes as variables along the grid, hence the overlap)
TIMING_ATTRS = {"trace_cpu_time", "time_per_eval_s", "wall_time_s", "cpu_time_s", "cpu_time_warmup_s",
                "created", "slurm_job_id"}
TIMING_PREFIX = "cost_"          # a run's cost breakdown (cost_event_loop_cpu_s, ...)


class _Timing(set):
    """TIMING_ATTRS and every cost_* name."""

    def __contains__(self, name):
        return super().__contains__(name) or str(name).startswith(TIMING_PREFIX)


TIMING_ATTRS = _Timing(TIMING_ATTRS)
TIMING_VARS = TIMING_ATTRS
# compared trees (relative to the results dir); error_vs_runtime.nc is CPU time against error
COMPARED = ("runs", "scenes", "theory", "figures")
NOT_COMPARED = {"figures/error_vs_runtime.nc"}

_SUBMITTED = re.compile(r"has been submitted with SLURM jobid (\d+)")
_JOBCOMP = re.compile(r"JobId=(\d+) .*?JobState=(\S+)")


def submitted_ids(text: str) -> set[str]:
    return set(_SUBMITTED.findall(text))


def jobcomp_states(text: str) -> dict[str, str]:
    return dict(_JOBCOMP.findall(text))


def check_through_slurm(main_log: str, slurm_logs: dict[str, str], jobcomp: str) -> list[str]:
    """Problems with the claim that every non-local job ran through SLURM ([] if none).

    ``slurm_logs``: SLURM job id -> text of that job's log (``<logdir>/**/<id>.log``)."""
    problems = []
    jobs = parse_jobs(main_log)
    remote = [j for j in jobs if not j["local"]]
    if not remote:
        problems.append("the main log shows no jobs at all")
    for j in jobs:
        if j["local"] and j["outputs"]:
            problems.append(f"local rule {j['rule']} made files outside SLURM: {j['outputs']}")
    ids = submitted_ids(main_log)
    states = jobcomp_states(jobcomp)
    for i in sorted(ids, key=int):
        if states.get(i) != "COMPLETED":
            problems.append(f"SLURM job {i}: slurmctld records {states.get(i, 'nothing')}, not COMPLETED")
    made_in_slurm = {}
    for i, text in slurm_logs.items():
        if i not in ids:
            problems.append(f"SLURM log {i}.log is not from a job this run submitted")
            continue
        if "steps (100%) done" not in text:
            problems.append(f"SLURM job {i}'s log does not end its steps at 100%")
        for j in parse_jobs(text):
            for f in j["outputs"]:
                made_in_slurm[f] = i
    for j in remote:
        missing = [f for f in j["outputs"] if f not in made_in_slurm]
        if missing:
            problems.append(f"rule {j['rule']}: {missing} not made in any SLURM job")
    return problems


def _equal(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def compare_datasets(a, b, name="") -> list[str]:
    """Differences between two xarray datasets, value for value, ignoring TIMING_* fields."""
    out = []
    va = {k for k in a.variables if k not in TIMING_VARS}
    vb = {k for k in b.variables if k not in TIMING_VARS}
    if va != vb:
        out.append(f"{name}: variables differ: only local {sorted(va - vb)}, only slurm {sorted(vb - va)}")
    for k in sorted(va & vb):
        if a[k].dims != b[k].dims:
            out.append(f"{name}: {k} dims {a[k].dims} vs {b[k].dims}")
        elif not _equal(a[k].values, b[k].values):
            d = np.asarray(a[k].values, dtype=object).ravel()
            e = np.asarray(b[k].values, dtype=object).ravel()
            n = sum(1 for x, y in zip(d, e) if not (x == y or (x != x and y != y)))
            out.append(f"{name}: {k} differs ({n} of {d.size} values)")
        ka = {x for x in a[k].attrs if x not in TIMING_ATTRS}
        if ka != {x for x in b[k].attrs if x not in TIMING_ATTRS} or any(
                not _equal(a[k].attrs[x], b[k].attrs[x]) for x in ka):
            out.append(f"{name}: attributes of {k} differ")
    ga = {k: v for k, v in a.attrs.items() if k not in TIMING_ATTRS}
    gb = {k: v for k, v in b.attrs.items() if k not in TIMING_ATTRS}
    for k in sorted(set(ga) | set(gb)):
        if k not in ga or k not in gb or not _equal(ga[k], gb[k]):
            out.append(f"{name}: attribute {k}: {ga.get(k, '(none)')!r} vs {gb.get(k, '(none)')!r}")
    return out


def compare_trees(local: Path, slurm: Path, submitted: set[str]) -> tuple[list[str], int]:
    """(problems, number of files compared) for the netCDF files under COMPARED."""
    import xarray as xr
    problems, n = [], 0
    files = lambda root: {str(p.relative_to(root)) for d in COMPARED for p in (root / d).rglob("*.nc")}
    fl, fs = files(local), files(slurm)
    if not fl:
        problems.append(f"no netCDF files under {local}")
    if fl != fs:
        problems.append(f"file sets differ: only local {sorted(fl - fs)}, only slurm {sorted(fs - fl)}")
    for rel in sorted(fl & fs):
        with xr.open_dataset(local / rel) as a, xr.open_dataset(slurm / rel) as b:
            if "slurm_job_id" in a.attrs:
                problems.append(f"{rel}: the local run's file names SLURM job {a.attrs['slurm_job_id']}")
            if str(b.attrs.get("slurm_job_id")) not in submitted:
                problems.append(f"{rel}: slurm_job_id {b.attrs.get('slurm_job_id')!r} is not a job of this run")
            if rel in NOT_COMPARED:
                continue
            if a.attrs.get("stop_reason") == "max_cpu_s" or a.attrs.get("warmup_complete", 1) == 0:
                problems.append(f"{rel}: stopped by its CPU budget, so its length depends on the machine")
            problems += compare_datasets(a.load(), b.load(), rel)
            n += 1
    return problems, n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--local", type=Path, required=True, help="results dir of the local run")
    ap.add_argument("--slurm", type=Path, required=True, help="results dir of the SLURM run")
    ap.add_argument("--slurm-log", type=Path, required=True, help="main Snakemake log of the SLURM run")
    ap.add_argument("--slurm-logdir", type=Path, required=True, help=".snakemake/slurm_logs of the SLURM run")
    ap.add_argument("--jobcomp", type=Path, required=True, help="slurmctld's job completion file")
    a = ap.parse_args(argv)
    main_log = a.slurm_log.read_text()
    logs = {p.stem: p.read_text() for p in a.slurm_logdir.rglob("*.log")}
    problems = check_through_slurm(main_log, logs, a.jobcomp.read_text())
    jobs = parse_jobs(main_log)
    ids = submitted_ids(main_log)
    print(f"SLURM run: {sum(not j['local'] for j in jobs)} jobs in {len(ids)} SLURM jobs "
          f"({len(logs)} SLURM logs); local target rules: {sorted({j['rule'] for j in jobs if j['local']})}")
    p2, n = compare_trees(a.local, a.slurm, ids)
    problems += p2
    print(f"compared {n} netCDF files value for value (ignoring {sorted(TIMING_ATTRS)})")
    for p in problems:
        print("PROBLEM:", p)
    print("OK" if not problems else f"{len(problems)} problem(s)")
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
