"""Cost table from Snakemake's benchmark files: CPU time and peak memory per rule and per figure.

Command line: python scripts/cost_table.py --jobs jobs.json --out COST.md --data cost.json
  (jobs.json: {"jobs": {id: {"rule": ..., "benchmark": path}}, "groups": {figure: [id, ...]}})
"""
import argparse
import json
from pathlib import Path

from granular import errors as ER
from granular.io import provenance
from granular.workflow import log_to


def main(jobs, groups, md, data, benchmarks=None, planned_dirs=(), log=print, runs=()):
    jobs = dict(jobs)
    groups = {k: list(v) for k, v in groups.items()}
    if benchmarks:                       # other rule files' jobs join the total
        extra = ER.other_benchmarks(benchmarks, jobs, tuple(planned_dirs))
        jobs.update(extra)
        groups.setdefault("all", []).extend(extra)
    t = ER.cost_tables(jobs, groups)
    t["simulate_breakdown"] = ER.simulation_breakdown(runs, t["jobs"])
    Path(md).parent.mkdir(parents=True, exist_ok=True)
    Path(md).write_text(ER.cost_markdown(t))
    Path(data).parent.mkdir(parents=True, exist_ok=True)
    t["units"] = {"cpu_time_s": "s", "wall_time_s": "s", "max_rss_mb": "MB", "cpu_time": "s", "s": "s",
                  "max_rss": "MB"}
    t["provenance"] = provenance()
    Path(data).write_text(json.dumps(t, indent=1, sort_keys=True, default=float))
    tot = t["total"]
    log(f"cost: {tot['measured']}/{tot['jobs']} jobs, CPU {tot['cpu_time_s']:.1f} s, "
        f"missing {len(t['missing'])}")


if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:
        main(sm.params.jobs, sm.params.groups, sm.output.md, sm.output.data, sm.params.benchmarks,
             sm.params.planned_dirs, log, runs=list(sm.input.runs))
elif __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--jobs", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--data", required=True)
    a = p.parse_args()
    spec = json.loads(Path(a.jobs).read_text())
    main(spec["jobs"], spec["groups"], a.out, a.data)
