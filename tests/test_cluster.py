"""SLURM execution: the profile, the per-rule resources against the measured costs, job groups,
and the checks that tests/cluster/test_slurm.sh applies to a live SLURM run (.ci/run runs that)."""
import json
import math
import sys

import numpy as np
import pytest
import xarray as xr
import yaml

from conftest import ROOT, copy_repo, planned_jobs, snakemake
from granular import workflow as wf
from snakemake_log import parse_jobs

sys.path.insert(0, str(ROOT / "tests" / "cluster"))
import check_slurm_run  # noqa: E402  (tests/cluster/check_slurm_run.py, the live-SLURM checks)

pytestmark = pytest.mark.slurm

PROFILE = yaml.safe_load((ROOT / "profiles/slurm/config.yaml").read_text())
COST = json.loads((ROOT / "paper_figures/COST.json").read_text())
BUDGETED = {"simulate", "stability_case"}     # runtime from the job's own CPU/wall budget
TARGETS = {"all", "stability", "validation"}   # local rules that only collect targets (run nothing)


# ----------------------------------------------------------------------------- the profile
@pytest.mark.unit
def test_slurm_profile_avoids_the_known_hangs():
    assert PROFILE["executor"] == "slurm"
    assert PROFILE["slurm-status-command"] == "squeue"        # sacct hangs without slurmdbd
    assert PROFILE["slurm-no-account"] is True
    assert 0 < PROFILE["slurm-init-seconds-before-status-checks"] <= 10
    assert PROFILE["slurm-keep-successful-logs"] is True       # the record of what ran where
    assert "_cores=local" in PROFILE["set-resource-scopes"]    # `cores` caps one SLURM job, not the run
    groups = dict(g.split("=") for g in PROFILE["group-components"])
    assert int(groups["simulate"]) > 1


@pytest.mark.unit
def test_slurm_plugin_is_pinned_in_both_environment_files():
    req = (ROOT / "envs/requirements.txt").read_text()
    env = (ROOT / "envs/environment.yaml").read_text()
    for pkg in ("snakemake-executor-plugin-slurm==", "snakemake-executor-plugin-slurm-jobstep=="):
        line = next(x for x in req.splitlines() if x.startswith(pkg))
        assert line in env


def _dry_run_jobs(out: str):
    """[(rule, mem_mb, runtime, group-or-None, benchmark file)] of a dry run's jobs."""
    return [(j["rule"], int(j["resources"]["mem_mb"]), int(j["resources"]["runtime"]), j["group"], j["benchmark"])
            for j in parse_jobs(out)
            if not j["local"] and j["rule"] not in TARGETS and "mem_mb" in j["resources"]]


BENCH = {v["benchmark"]: v for v in COST["jobs"].values()}   # measured job by its benchmark file


@pytest.fixture(scope="module")
def slurm_dry_run(tmp_path_factory):
    """A dry run of the full config.yaml through the SLURM profile (no SLURM needed for -n)."""
    d = copy_repo(tmp_path_factory.mktemp("slurm_dry"))
    r = snakemake(d, "-n", "--forceall", "--workflow-profile", "profiles/slurm")
    assert r.returncode == 0, r.stdout + r.stderr
    return _dry_run_jobs(r.stdout + r.stderr)


def _cost_label(bench):
    """The COST.json row of a job: its benchmark file's first path component under benchmarks/, as
    precision.cost_tables labels rules (stability_case, stability_summary, ... share "stability")."""
    label = bench.split("/benchmarks/", 1)[1].split("/")[0].removesuffix(".tsv")
    assert label in COST["per_rule"], f"no COST.json row for {bench}"
    return label


MARGIN = 1.5


@pytest.mark.slow
def test_resources_cover_the_measured_peaks(slurm_dry_run):
    """The rules' resources keep a cluster from killing a job: mem_mb and runtime are set to about
    2 x the measured peak RSS and the longest measured job (COST.json), and this test asks for a
    margin of at least MARGIN = 1.5 x: a rerun of the workflow measures the peaks anew, and a few
    per cent of noise (validation_speed: 483 MB, then 508 MB) must not fail it, while a real growth
    of a job's needs by a third does. No guess is far above them either (mem_mb <= max(1000, 4 x
    peak); runtime <= max(10 min, 10 x longest)) except where a run's own budget sets its runtime."""
    seen, n_own = set(), 0
    for rule, mem, runtime, _, bench in slurm_dry_run:
        if rule == "cost_table":
            # the table does not measure itself (it is written before its own benchmark file, and
            # it is not in the cone of its own inputs): no row by design; it reads a few hundred
            # small files (measured at 7f468a1: 0.8 s, 135 MB), so the defaults must do
            assert "cost_table" not in COST["per_rule"]
            assert mem <= 1000 and runtime <= 10, (rule, mem, runtime)
            continue
        row = COST["per_rule"][_cost_label(bench)]
        peak = row["max_rss_mb"]
        assert row["measured"] > 0 and peak > 0
        assert mem >= MARGIN * peak, (rule, mem, peak)
        assert mem <= max(1000, 4 * peak), (rule, mem, peak)
        own = BENCH.get(bench)            # this very job in the measured run (the same config.yaml)
        longest = own["s"] if own else row["longest_job_s"]
        n_own += own is not None
        assert runtime * 60 >= MARGIN * longest, (rule, bench, runtime, longest)
        if rule not in BUDGETED:
            assert runtime <= max(10, math.ceil(10 * longest / 60)), (rule, bench, runtime, longest)
        seen.add(rule)
    assert n_own >= 80, n_own
    assert {"simulate", "aggregate", "theory", "fig3", "stability_case", "validation_scene"} <= seen


@pytest.mark.unit
def test_simulate_runtime_covers_its_cpu_budget():
    for cpu in (5.0, 120.0, 3600.0):
        assert wf.runtime_minutes({"max_cpu_s": cpu}) * 60 >= cpu + 300   # + compile, start-up, writing


@pytest.mark.slow
def test_simulations_are_submitted_in_groups(slurm_dry_run):
    group = {}
    for rule, _, _, g, _ in slurm_dry_run:
        group.setdefault(rule, set()).add(g)
    assert group["simulate"] == {"simulate"}
    assert group["stability_case"] == {"stability"} and group["validation_scene"] == {"validation"}
    assert group["aggregate"] == group["theory"] == group["summary"] == {None}


@pytest.mark.slow
def test_a_configfile_replaces_config_yaml_in_every_process(tmp_path):
    """Cluster jobs get `--configfiles` but not `--replace-workflow-config` (Snakemake 9.27): the
    Snakefile must not merge config.yaml under a given config file, with or without the flag."""
    d = copy_repo(tmp_path)
    for extra in ((), ("--replace-workflow-config",)):
        r = snakemake(d, "-n", "--configfile", "tests/config_test.yaml", *extra)
        assert r.returncode == 0, r.stderr
        assert "config.yaml is extended" not in r.stdout + r.stderr
    plain = planned_jobs(d, "--configfile", "tests/config_test.yaml")
    assert plain == planned_jobs(d, "--configfile", "tests/config_test.yaml", "--replace-workflow-config")
    assert plain and all(o.startswith("results/test/") for _, o in plain if o)   # the test config's paths


# ----------------------------------------------------------------- the live-SLURM checks
def _ds(theta=0.5, **attrs):
    ds = xr.Dataset({"theta": ((), theta), "T_z": (("z",), np.array([1.0, np.nan, 3.0])),
                     "trace_cpu_time": (("trace",), np.array([0.1, 0.2]))}, coords={"z": [0.0, 1.0, 2.0]})
    ds.attrs.update({"seed": 7, "created": "now", "cpu_time_s": 1.0, **attrs})
    return ds


@pytest.mark.unit
def test_compare_datasets_is_value_for_value_but_ignores_timing():
    a = _ds()
    b = _ds(created="later", cpu_time_s=2.0, slurm_job_id="5")
    b["trace_cpu_time"] = ("trace", np.array([9.0, 9.0]))
    assert check_slurm_run.compare_datasets(a, b) == []                             # NaN == NaN, clocks ignored
    c = _ds(theta=0.5 + 1e-16 * 4)
    assert any("theta differs" in p for p in check_slurm_run.compare_datasets(a, c))  # one ulp-scale change is caught
    assert any("seed" in p for p in check_slurm_run.compare_datasets(a, _ds(seed=8)))
    d = _ds()
    d["extra"] = ((), 1.0)
    assert any("variables differ" in p for p in check_slurm_run.compare_datasets(a, d))
    e = _ds(cost_event_loop_cpu_s=3.0)                                  # a run's cost breakdown is a clock
    e["cost_jit_cpu_s"] = ((), 0.5)
    assert check_slurm_run.compare_datasets(_ds(cost_event_loop_cpu_s=1.0), e) == []
    assert any("costly" in p for p in check_slurm_run.compare_datasets(_ds(costly=1), _ds(costly=2)))   # only the prefix


@pytest.mark.unit
def test_compare_trees_needs_the_slurm_job_ids(tmp_path):
    for side, jid in (("local", None), ("slurm", "12")):
        (tmp_path / side / "runs").mkdir(parents=True)
        _ds(**({"slurm_job_id": jid} if jid else {})).to_netcdf(tmp_path / side / "runs/a.nc")
    problems, n = check_slurm_run.compare_trees(tmp_path / "local", tmp_path / "slurm", {"12"})
    assert problems == [] and n == 1
    problems, _ = check_slurm_run.compare_trees(tmp_path / "local", tmp_path / "slurm", {"13"})
    assert any("not a job of this run" in p for p in problems)


MAIN_LOG = """
[Sun Dec 13 16:17:29 2026] Group job simulate (jobs in lexicogr. order):

    [Sun Dec 13 16:17:29 2026]
    rule simulate:
        output: results/test/runs/a.nc
        jobid: 3

[Sun Dec 13 16:17:29 2026]
rule theory:
    output: results/test/theory/fig1a.nc, results/test/x.nc
    jobid: 6
Job b8a5 has been submitted with SLURM jobid 34 (log: /w/.snakemake/slurm_logs/group_simulate_simulate/34.log).
Job 6 has been submitted with SLURM jobid 40 (log: /w/.snakemake/slurm_logs/rule_theory/fig1a/40.log).
[Sun Dec 13 16:23:00 2026]
localrule all:
    input: results/test/runs/a.nc
    jobid: 0
"""
SLURM_LOGS = {
    "34": "rule simulate:\n    output: results/test/runs/a.nc\n    jobid: 3\n1 of 1 steps (100%) done\n",
    "40": "rule theory:\n    output: results/test/theory/fig1a.nc, results/test/x.nc\n1 of 1 steps (100%) done\n",
}
JOBCOMP = ("JobId=34 UserId=root(0) Name=b8a5 JobState=COMPLETED Partition=test\n"
           "JobId=40 UserId=root(0) Name=b8a5 JobState=COMPLETED Partition=test\n")


@pytest.mark.unit
def test_through_slurm_accepts_a_clean_run():
    assert [j["rule"] for j in check_slurm_run.parse_jobs(MAIN_LOG)] == ["simulate", "theory", "all"]
    assert check_slurm_run.check_through_slurm(MAIN_LOG, SLURM_LOGS, JOBCOMP) == []


@pytest.mark.unit
@pytest.mark.parametrize("break_it, expect", [
    (lambda m, s, j: (m, {"34": s["34"]}, j), "not made in any SLURM job"),
    (lambda m, s, j: (m, s, j.replace("JobId=40 UserId=root(0) Name=b8a5 JobState=COMPLETED",
                                      "JobId=40 UserId=root(0) Name=b8a5 JobState=FAILED")), "FAILED"),
    (lambda m, s, j: (m, {**s, "34": s["34"].replace("(100%)", "(50%)")}, j), "100%"),
    (lambda m, s, j: (m, {**s, "99": s["34"]}, j), "not from a job this run submitted"),
    (lambda m, s, j: (m.replace("localrule all:\n    input: results/test/runs/a.nc",
                                "localrule all:\n    output: results/test/y.nc"), s, j), "outside SLURM"),
], ids=["job-not-in-slurm", "slurm-failed", "log-incomplete", "foreign-log", "local-job-with-output"])
def test_through_slurm_catches(break_it, expect):
    m, s, j = break_it(MAIN_LOG, dict(SLURM_LOGS), JOBCOMP)
    problems = check_slurm_run.check_through_slurm(m, s, j)
    assert any(expect in p for p in problems), problems
