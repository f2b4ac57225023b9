"""Job blocks of Snakemake's output (a dry run, a run's log, a SLURM job's log): one parser for
tests/test_workflow.py, tests/test_cluster.py and tests/cluster/check_slurm_run.py."""
from __future__ import annotations

import re

_RULE = re.compile(r"^(\s*)(local)?rule (\S+):\s*$")
_GROUP = re.compile(r"Group job (\S+) \(")
_FIELD = re.compile(r"^\s+(output|benchmark|resources): (.*)$")


def parse_jobs(text: str) -> list[dict]:
    """[{'rule', 'local', 'outputs', 'benchmark', 'resources', 'group'}] in order of appearance.

    ``group``: the group job an indented job block sits under ("Group job NAME (...)"), else None;
    ``resources``: the printed key=value pairs, as strings."""
    jobs, cur, group = [], None, None
    for line in text.splitlines():
        g = _GROUP.search(line)
        if g:
            group = g.group(1)
            continue
        m = _RULE.match(line)
        if m:
            cur = {"rule": m.group(3), "local": bool(m.group(2)), "outputs": [], "benchmark": "",
                   "resources": {}, "group": group if m.group(1) else None}
            jobs.append(cur)
            continue
        m = _FIELD.match(line)
        if m and cur is not None:
            key, val = m.groups()
            if key == "output" and not cur["outputs"]:
                cur["outputs"] = [s.strip() for s in val.split(",") if s.strip()]
            elif key == "benchmark" and not cur["benchmark"]:
                cur["benchmark"] = val.strip()
            elif key == "resources" and not cur["resources"]:
                cur["resources"] = dict(kv.strip().split("=", 1) for kv in val.split(",") if "=" in kv)
    return jobs
