"""Cost table from each job's own CPU count (its log's last line) and Snakemake's benchmark files
(wall time, memory): CPU time and peak memory per rule and per figure
(a figure's jobs: its dependency cone, as Snakemake recorded each job's inputs).

By hand: python scripts/cost_table.py [configfile=...]   (mocks rule ``cost_table``, scripts/_helpers.py)
"""
import json

from _helpers import read_job_cost, run
from granular import precision
from granular.io import provenance, write_text


def main(snakemake, log):
    p = snakemake.params
    targets = {**{k: list(v) for k, v in p.targets.items()}, "all": list(snakemake.input)}
    records = precision.read_metadata(p.metadata)   # what Snakemake recorded of each job's inputs
    jobs, groups = precision.recorded_jobs(records, targets, p.logs, p.benchmarks)
    own = {j: c for j, v in jobs.items() if (c := read_job_cost(v.get("log"))) is not None}
    t = precision.cost_tables(jobs, groups, own)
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
