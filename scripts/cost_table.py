"""Cost table from Snakemake's benchmark files: CPU time and peak memory per rule and per figure.

By hand: python scripts/cost_table.py [configfile=...]   (mocks rule ``cost_table``, scripts/_helpers.py)
"""
import json

from _helpers import run
from granular import precision
from granular.io import provenance, write_text


def main(snakemake, log):
    p = snakemake.params
    jobs = dict(p.jobs)
    groups = {k: list(v) for k, v in p.groups.items()}
    if p.benchmarks:                     # other rule files' jobs join the total
        extra = precision.other_benchmarks(p.benchmarks, jobs, tuple(p.planned_dirs))
        jobs.update(extra)
        groups.setdefault("all", []).extend(extra)
    t = precision.cost_tables(jobs, groups)
    t["simulate_breakdown"] = precision.simulation_breakdown(list(snakemake.input.runs), t["jobs"])
    md, data = snakemake.output.md, snakemake.output.data
    write_text(precision.cost_markdown(t), md)
    t["units"] = {"cpu_time_s": "s", "wall_time_s": "s", "max_rss_mb": "MB", "cpu_time": "s", "s": "s",
                  "max_rss": "MB"}
    t["provenance"] = provenance()
    write_text(json.dumps(t, indent=1, sort_keys=True, default=float), data)
    tot = t["total"]
    log(f"cost: {tot['measured']}/{tot['jobs']} jobs, CPU {tot['cpu_time_s']:.1f} s, "
        f"missing {len(t['missing'])}")


if __name__ == "__main__":
    run(main, "cost_table")
