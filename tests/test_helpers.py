"""scripts/_helpers.py: the mock of a rule's ``snakemake`` object is the job Snakemake plans."""
import os
import subprocess
import sys

import pytest


from conftest import ROOT

TEST_CONFIG = ROOT / "tests/config_test.yaml"


def _planned(target):
    """{input, output, log, wildcards} of the job `snakemake -n` plans for ``target``."""
    p = subprocess.run(["snakemake", "-n", "-p", "--forceall", target, "--configfile", str(TEST_CONFIG)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    block = p.stdout.split(f"output: {target}")[0].rsplit("\nrule ", 1)[1] + f"output: {target}\n" + \
        p.stdout.split(f"output: {target}", 1)[1].split("\n\n")[0]
    return dict(ln.strip().split(": ", 1) for ln in block.splitlines()[1:] if ": " in ln)


@pytest.mark.slow
@pytest.mark.parametrize("rule, wildcards", [("aggregate", {"scene": "fig4"}), ("theory", {"scene": "fig4"})])
def test_mock_snakemake_is_the_planned_job(rule, wildcards):
    from _helpers import mock_snakemake
    cwd = os.getcwd()
    try:
        m = mock_snakemake(rule, configfile=TEST_CONFIG, **wildcards)
    finally:
        os.chdir(cwd)
    plan = _planned(m.output[0])
    assert plan.get("input", "").split(", ") == list(m.input) or (not m.input and "input" not in plan)
    assert plan["log"] == m.log[0] and plan["wildcards"] == ", ".join(f"{k}={v}" for k, v in wildcards.items())
    assert m.rule == rule and m.params.scene == "fig4" and m.params.code_version


@pytest.mark.unit
def test_compare_results_finds_every_kind_of_difference(tmp_path):
    """scripts/compare_results.py: equal trees pass; a changed value, a changed PNG byte, a file or
    variable on one side fail; clocks do not count; --ignore-new lets the second tree add things."""
    import numpy as np
    import xarray as xr
    import compare_results as cr

    def tree(name, theta=0.8, cpu=1.0, png=b"\x89PNG-a", extra=False):
        d = tmp_path / name
        (d / "runs").mkdir(parents=True)
        ds = xr.Dataset({"theta": ("i", np.array([theta, np.nan])), "trace_cpu_time": ("i", [cpu, cpu]),
                         "collisions_per_s": ("i", [cpu, cpu]), "git_commit": ("i", [name, name])},
                        attrs={"git_commit": name})
        if extra:
            ds["merit"] = ("i", [1.0, 2.0])
        ds.to_netcdf(d / "runs" / "a.nc")
        (d / "fig.png").write_bytes(png)
        (d / "error_vs_runtime.png").write_bytes(png + name.encode())          # timed: not compared
        (d / "s.csv").write_text(f"# {name}\nN,theta,cpu_time_s\n50,{theta},{cpu}\n")
        return d
    a = tree("a")
    assert cr.compare_trees(a, tree("b", cpu=9.0)) == ([], 3)              # clocks and provenance aside
    assert cr.main([str(a), str(tree("c", theta=0.81))]) == 1
    assert cr.compare_trees(a, tree("d", theta=0.81))[0] == ["runs/a.nc: theta differs in 1 of 2 values",
                                                             "s.csv: the CSV rows differ"]
    assert cr.compare_trees(a, tree("e", png=b"\x89PNG-b"))[0] == ["fig.png: the PNGs differ"]
    new = tree("f", extra=True)
    assert cr.compare_trees(a, new)[0] == ["runs/a.nc: variable merit only in the second tree"]
    assert cr.compare_trees(a, new, ignore_new=True)[0] == []
    assert cr.compare_trees(new, a, ignore_new=True)[0] == ["runs/a.nc: variable merit only in the first tree"]
    (tmp_path / "g").mkdir()
    assert cr.compare_trees(a, tmp_path / "g", ignore_new=True)[0] == ["fig.png: only in the first tree",
                                                                      "runs/a.nc: only in the first tree",
                                                                      "s.csv: only in the first tree"]
    assert cr.main([str(a), str(tmp_path / "nope")]) == 2


@pytest.mark.unit
def test_the_collector_is_off_during_start_up_and_back_on_for_the_work():
    """Importing _helpers switches the cyclic collector off (the start-up's objects live to the
    end); run() freezes them and switches it back on, unless collect=False (the simulate job). A
    process that has imported pytest keeps it."""
    code = """
import gc, sys
sys.path.insert(0, 'scripts')
assert gc.isenabled()
import _helpers
print(gc.isenabled())
def main():
    print(gc.isenabled(), gc.get_freeze_count() > 0)
    return 0
try:
    _helpers.run(None, 'x', cli=main, collect=COLLECT)
except SystemExit:
    pass
"""
    for collect, want in ((True, "False\nTrue True\n"), (False, "False\nFalse False\n")):
        out = subprocess.run([sys.executable, "-c", code.replace("COLLECT", str(collect))], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
        assert out == want, (collect, out)
    in_tests = subprocess.run([sys.executable, "-c", "import gc, sys; sys.path.insert(0, 'scripts'); import pytest, "
                               "_helpers; print(gc.isenabled())"], cwd=ROOT, capture_output=True, text=True, check=True)
    assert in_tests.stdout == "True\n"                # a test session keeps its collector


@pytest.mark.slow
def test_the_simulate_job_imports_neither_xarray_pandas_matplotlib_nor_scipys_big_parts(tmp_path):
    """A simulate job writes its file with netCDF4 alone (granular.io.Frame) and tells numba there is
    no BLAS (_helpers.without_numba_blas): xarray, pandas (0.25 CPU s) and scipy.linalg/special
    (0.3 s) are never imported, and the file still reads back with every variable."""
    out = tmp_path / "run.nc"
    code = f"""
import runpy, sys
sys.path.insert(0, 'scripts')
sys.argv = ['scripts/simulate.py', '--N=10', '--t-warmup=1', '--t-sample=3', '--hist=true', '--out={out}']
try:
    runpy.run_path('scripts/simulate.py', run_name='__main__')
except SystemExit as e:
    assert not e.code, e.code
print(sorted(m for m, mod in sys.modules.items() if mod is not None and (m.split('.')[0] in (
    'xarray', 'pandas', 'matplotlib') or m.startswith(('scipy.linalg', 'scipy.special', 'scipy.stats')))))
"""
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"
    import xarray as xr
    with xr.open_dataset(out) as ds:
        assert {"theta", "theta_err", "n", "T_z_err", "hist_v_z", "trace_theta"} <= set(ds.variables)
        assert ds.sizes["v"] == 100 and ds["n"].attrs["units"] == "m-3" and ds.attrs["cost_write_cpu_s"] >= 0
