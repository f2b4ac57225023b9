"""granular.precision: log thinning of the error trace, the work-precision data, the cost table."""
import math

import numpy as np
import pytest
import xarray as xr

from granular import precision

pytestmark = pytest.mark.unit


def test_thin_log_is_log_spaced_and_keeps_the_ends():
    t = np.arange(1, 257) * 0.5                  # a run's trace: one point per batch, linear in time
    i = precision.thin_log(t, per_decade=8)
    assert i[0] == 0 and i[-1] == t.size - 1
    assert np.all(np.diff(i) > 0)
    steps = np.diff(np.log10(t[i]))[t[i][:-1] >= 10 * t[0]]   # below that the data itself is sparser
    assert steps.max() < 2.0 / 8                  # no hole wider than ~2 targets
    assert i.size <= 8 * math.log10(256) + 2      # ~8 per decade, not 256
    assert precision.thin_log([np.nan, 0.0, -1.0]).size == 0


def _run(cpu, rel, stop="t_sample"):
    cpu = np.asarray(cpu, float)
    return xr.Dataset({"trace_cpu_time": ("trace", cpu), "trace_theta_rel_err": ("trace", np.asarray(rel, float)),
                       "trace_sim_time": ("trace", cpu * 100), "theta": 0.8, "theta_err": 0.8 * rel[-1]},
                      attrs={"cpu_time_s": float(cpu[-1]), "stop_reason": stop, "target_rel_err": 0.0})


def test_error_vs_runtime_data_plots_the_traces():
    t = np.arange(1, 257) * 0.01
    runs = {"a": _run(t, 0.1 / np.sqrt(t)), "b": _run(2 * t, 0.1 / np.sqrt(t), "max_cpu_s"),
            "c": _run(3 * t, 0.05 / np.sqrt(t), "target")}
    acc = xr.Dataset({v: ("method", np.array([1e-16, 1e-5])) for v in ("max_rel_error", "max_rel_error_F",
                                                                        "max_rel_error_G")},
                     coords={"method": ["closed_form", "gauss"]})
    acc["time_per_eval_s"] = ("method", np.array([1e-4, 1e-5]))
    d = precision.error_vs_runtime_data({"s1": ["a", "b", "c"], "s2": ["c"]}, runs, acc)
    assert list(d["run_key"].values) == ["b", "c"]          # the median-cost run of each scene
    assert str(d["stop_reason"].sel(scene="s1").values) == "max_cpu_s"
    assert float(d["trace_slope"].sel(scene="s1")) == pytest.approx(-0.5, abs=1e-9)
    np.testing.assert_allclose(d["theta_rel_err"].sel(scene="s2").dropna("point"),
                               0.05 / np.sqrt(d["cpu_time"].sel(scene="s2").dropna("point") / 3))
    assert d.sizes["run"] == 4
    np.testing.assert_allclose(d["ref_theta_rel_err"] * np.sqrt(d["ref_cpu_time"]),
                               float(d["ref_theta_rel_err"][0] * np.sqrt(d["ref_cpu_time"][0])))
    assert d["time_per_eval_s"].attrs["units"] == "s"


def test_merit_is_error_times_sqrt_job_cpu_and_reports_the_side_by_side_gain():
    t = np.arange(1, 257) * 0.01
    runs = {"results/runs/sine/a.nc": _run(t, 0.1 / np.sqrt(t)), "results/runs/sine/b.nc": _run(2 * t, 0.1 / np.sqrt(t)),
            "results/runs/sine/c.nc": _run(3 * t, 0.05 / np.sqrt(t))}
    for i, r in enumerate(runs.values()):         # job CPU: the sum of the phases (4, 8, 12 s)
        r.attrs.update({f"cost_{k}_cpu_s": 1.0 * (i + 1) for k in ("startup", "imports", "jit", "event_loop")})
    acc = xr.Dataset({v: ("method", np.array([1e-16])) for v in ("max_rel_error", "max_rel_error_F", "max_rel_error_G",
                                                                 "time_per_eval_s")}, coords={"method": ["closed_form"]})
    d = precision.error_vs_runtime_data({"s1": list(runs)}, runs, acc)
    rel = np.array([0.1 / np.sqrt(2.56), 0.1 / np.sqrt(2.56), 0.05 / np.sqrt(2.56)])
    np.testing.assert_allclose(d["run_merit"], rel * np.sqrt([4.0, 8.0, 12.0]))
    assert float(d["merit"].sel(scene="s1")) == pytest.approx(rel[1] * np.sqrt(8.0))    # the median-cost run b
    assert float(d["merit_median"].sel(scene="s1")) == pytest.approx(np.median(rel * np.sqrt([4.0, 8.0, 12.0])))
    before = {"sine/b": {"base": {"merit": 0.03}, "this": {"merit": 0.01}, "merit_gain": 3.0}}
    md = precision.merit_markdown(d, before)
    row = next(line for line in md.splitlines() if line.startswith("| `s1`"))
    assert row.endswith("| 3.00e-02 | 1.00e-02 | 3.00 |") and f"{rel[1] * np.sqrt(8.0):.2e}" in row
    assert precision.merit_markdown(d).splitlines()[-1].endswith("| - | - | - |")       # no side-by-side run
    assert math.isnan(precision.job_cpu_s({"cpu_time_s": 1.0}))                         # an old file: unknown


def test_cost_tables_sum_per_rule_and_figure(tmp_path):
    def bench(name, s, cpu, rss):
        p = tmp_path / f"{name}.tsv"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
                     f"{s}\t0:00:01\t{rss}\t1\t1\t1\t0\t0\t50\t{cpu}\n")
        return str(p)
    jobs = {"numba_cache": {"rule": "numba_cache", "benchmark": bench("numba_cache", 10, 9, 300)},
            "simulate/a": {"rule": "simulate", "benchmark": bench("simulate/a", 100, 98, 200)},
            "simulate/b": {"rule": "simulate", "benchmark": bench("simulate/b", 50, 49, 250)},
            "fig1": {"rule": "fig1", "benchmark": bench("fig1", 2, 1.5, 150)},
            "fig2": {"rule": "fig2", "benchmark": str(tmp_path / "nope.tsv")}}
    groups = {"fig1": ["numba_cache", "simulate/a", "fig1"], "fig2": ["numba_cache", "simulate/b", "fig2"]}
    t = precision.cost_tables(jobs, groups)
    assert t["per_rule"]["simulate"] == {"jobs": 2, "measured": 2, "cpu_time_s": 147.0, "wall_time_s": 150.0,
                                         "longest_job_s": 100.0, "max_rss_mb": 250.0}
    assert t["per_figure"]["fig1"]["cpu_time_s"] == pytest.approx(9 + 98 + 1.5)
    assert t["per_figure"]["fig2"]["measured"] == 2 and t["missing"] == ["fig2"]
    assert t["total"]["cpu_time_s"] == pytest.approx(157.5) and t["total"]["max_rss_mb"] == 300.0
    assert t["total"]["wall_time_2cores_estimate_s"] == pytest.approx(100.0)   # the longest job dominates
    md = precision.cost_markdown(t)
    assert "| `simulate` | 2 | 147.0 | 150.0 | 100.0 | 250 |" in md and "`fig2`" in md.split("Missing")[1]


def test_a_job_s_own_cpu_count_replaces_the_benchmark_s_sampled_one(tmp_path):
    """Snakemake's benchmark samples every 0.5 s for 15 s, then every 30 s: a 40 s job's cpu_time
    stops near 15 s. The job's own count (its log's last [job cost] line) is used where it exists."""
    import _helpers
    b = tmp_path / "b.tsv"
    b.write_text("s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
                 "40\t0:00:40\t200\t1\t1\t1\t0\t0\t50\t15.1\n")
    log = tmp_path / "a.log"
    log.write_text("[12:00:00 +    0.0s] start\n[12:00:40 +   40.0s] [job cost] cpu_time=1.000 self=1 children=0 "
                   "max_rss=100.0\n[12:00:40 +   40.0s] [job cost] cpu_time=39.500 self=30.0 children=9.5 "
                   "max_rss=350.0\n")
    own = {"a": _helpers.read_job_cost(log)}
    assert own["a"] == {"cpu_time": 39.5, "self": 30.0, "children": 9.5, "max_rss": 350.0}       # the last line
    assert _helpers.read_job_cost(None) is None and _helpers.read_job_cost(tmp_path / "none.log") is None
    jobs = {"a": {"rule": "a", "benchmark": str(b)}, "b": {"rule": "b", "benchmark": str(b)}}   # b: no count
    t = precision.cost_tables(jobs, {"all": ["a", "b"]}, own)
    assert t["jobs"]["a"]["cpu_time"] == 39.5 and t["jobs"]["a"]["cpu_time_benchmark"] == 15.1
    assert t["jobs"]["a"]["max_rss"] == 350.0 and t["jobs"]["b"]["cpu_time"] == 15.1
    assert t["total"]["cpu_time_s"] == pytest.approx(39.5 + 15.1)


def test_job_cost_line_counts_the_process_and_its_waited_for_children(tmp_path):
    """The line _helpers.run ends every job's log with (what the cost table reads back)."""
    import subprocess
    import sys
    import time

    import _helpers
    before = _helpers.read_job_cost_line(_helpers.job_cost_line())
    c0 = time.process_time()
    while time.process_time() - c0 < 0.3:
        pass
    subprocess.run([sys.executable, "-c", "import time\nc=time.process_time()\nwhile time.process_time()-c<0.5: pass"],
                   check=True)
    after = _helpers.read_job_cost_line(_helpers.job_cost_line())
    assert after["self"] - before["self"] >= 0.29
    assert after["children"] - before["children"] >= 0.49
    assert after["cpu_time"] == pytest.approx(after["self"] + after["children"], abs=2e-3)
    log = tmp_path / "x.log"
    with _helpers.log_to(log) as say:
        say(_helpers.job_cost_line())
    assert _helpers.read_job_cost(log)["cpu_time"] >= after["cpu_time"]


def test_figure_starts_where_the_run_trusts_its_error():
    from granular import run
    assert precision.FIRST_BATCH == run.MIN_BATCHES


def test_simulation_breakdown_sums_the_phases_and_the_rest(tmp_path):
    import xarray as xr
    from granular import precision
    files = []
    for i, loop in enumerate((2.0, 3.0)):
        p = tmp_path / f"r{i}.nc"
        attrs = {f"cost_{k}_cpu_s": 0.1 for k, _ in precision.SIM_PHASES}
        attrs["cost_event_loop_cpu_s"] = loop
        xr.Dataset(attrs=attrs).to_netcdf(p)
        files.append(p)
    jobs = {"simulate/a": {"rule": "simulate", "cpu_time": 4.0}, "simulate/b": {"rule": "simulate", "cpu_time": 5.0},
            "fig1": {"rule": "fig1", "cpu_time": 9.0}}
    b = precision.simulation_breakdown(files, jobs)
    assert b["runs"] == 2 and b["phases_cpu_s"]["event_loop"] == 5.0
    assert b["jobs_cpu_s"] == 9.0
    assert abs(b["outside_cpu_s"] - (9.0 - 5.0 - 2 * 0.1 * (len(precision.SIM_PHASES) - 1))) < 1e-12
    md = precision.cost_markdown({"total": {"measured": 1, "jobs": 1, "cpu_time_s": 1.0, "wall_time_s": 1.0,
                                            "max_rss_mb": 1.0, "wall_time_2cores_estimate_s": 1.0},
                                  "per_figure": {}, "per_rule": {}, "missing": [], "simulate_breakdown": b})
    assert "| event loop and sampling | 5.0 | 55.6% |" in md and "| rest (job CPU minus phases) | 2.4 | 26.7% |" in md


def test_cones_follow_snakemake_s_record_of_each_job_s_inputs(tmp_path):
    """Each target's jobs are what Snakemake recorded: a figure's cone follows the inputs of every
    output back to the sources, a job is named by its log, and a record split into '@' folders (a
    path too long for one file name) is read too."""
    import base64
    import json

    def record(path, rule, inputs, log, max_len=None):
        b64 = base64.urlsafe_b64encode(path.encode()).decode()
        parts = [b64] if max_len is None else [b64[i:i + max_len] for i in range(0, len(b64), max_len)]
        parts = ["@" + x for x in parts[:-1]] + [parts[-1]]
        f = tmp_path.joinpath("metadata", *parts)
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(json.dumps({"rule": rule, "input": inputs, "log": [log] if log else []}))
    record("results/numba_cache/ok", "numba_cache", [], "results/logs/numba_cache.log")
    record("results/runs/a.nc", "simulate", ["results/numba_cache/ok"], "results/logs/simulate/a.log", max_len=20)
    record("results/runs/b.nc", "simulate", ["results/numba_cache/ok"], "results/logs/simulate/b.log")
    record("results/scenes/s.nc", "aggregate", ["results/runs/a.nc"], "results/logs/aggregate/s.log")
    record("figs/f1.pdf", "fig1", ["results/scenes/s.nc", "config.yaml"], "results/logs/fig1.log")
    record("figs/f2.pdf", "fig2", ["results/runs/b.nc"], None)
    (tmp_path / "metadata" / "not-base64!").write_text("{}")                    # ignored
    recs = precision.read_metadata(tmp_path / "metadata")
    assert set(recs) == {"results/numba_cache/ok", "results/runs/a.nc", "results/runs/b.nc", "results/scenes/s.nc",
                         "figs/f1.pdf", "figs/f2.pdf"}
    jobs, groups = precision.recorded_jobs(recs, {"fig1": ["figs/f1.pdf"], "fig2": ["figs/f2.pdf"],
                                                  "all": ["figs/f1.pdf", "figs/f2.pdf"]},
                                           "results/logs", "results/benchmarks")
    assert groups["fig1"] == ["aggregate/s", "fig1", "numba_cache", "simulate/a"]
    assert groups["fig2"] == ["fig2:figs/f2.pdf", "numba_cache", "simulate/b"]     # a job without a log
    assert len(groups["all"]) == 6
    assert jobs["simulate/a"] == {"rule": "simulate", "benchmark": "results/benchmarks/simulate/a.tsv",
                                  "log": "results/logs/simulate/a.log"}
    assert "log" not in jobs["fig2:figs/f2.pdf"]
    assert jobs["fig2:figs/f2.pdf"]["rule"] == "fig2"
    with pytest.raises(FileNotFoundError, match="drop-metadata"):
        precision.read_metadata(tmp_path / "nowhere")


def test_bench_precision_summary_rms_error_median_cpu():
    """bench_precision's per-tree summary over seeds: the RMS of the relative errors (not their
    median, which a single lucky seed would set), the median CPU seconds, and their merit."""
    import bench_precision
    jobs = [(4.0, 0.8, 0.8 * 3e-3, 0.01), (9.0, 0.8, -0.8 * 4e-3, 0.01), (5.0, 0.8, 0.8 * 12e-3, 0.01)]
    s = bench_precision.summary(jobs)
    assert s["cpu_s"] == 5.0 and s["repeats"] == 3 and s["cpu_s_each"] == [4.0, 9.0, 5.0]
    assert s["theta_rel_err"] == pytest.approx(math.sqrt((9 + 16 + 144) / 3) * 1e-3, rel=1e-12)
    assert s["merit"] == pytest.approx(s["theta_rel_err"] * math.sqrt(5.0), rel=1e-12)
