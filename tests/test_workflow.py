"""The Snakemake workflow: planning logic (fast unit tests), config validation, dry runs, one real
end-to-end run of tests/config_test.yaml in a temporary copy, and what reruns after an edit."""
import dataclasses
import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from granular import workflow as wf
from granular.params import Diagnostics, Physics, RunControl, derive_seed
from conftest import BAD_CONFIGS, ROOT, TEST_ARGS, copy_repo, load, planned_jobs, snakemake

TEST_CONFIG = ROOT / "tests" / "config_test.yaml"
SCHEMA = ROOT / "scripts" / "schemas" / "config.schema.yaml"


# =========================================================================== planning (unit)
@pytest.mark.unit
def test_fmt_is_canonical_and_lossless():
    assert [wf.fmt(x) for x in (50, 0.9, 1.0, 72.648, 1.18e-3, 2.265e-2, 1e-3, 9.81)] == \
        ["50", "0.9", "1", "72.648", "1.18e-3", "2.265e-2", "1e-3", "9.81"]
    for x in (1.18e-3, 0.123456789, 72.648, 3.3e-7, 12345678.0):
        assert float(wf.fmt(x)) == wf.canon(x)
        assert abs(float(wf.fmt(x)) / x - 1) < 1e-5


@pytest.mark.unit
def test_point_name_encodes_every_physical_number():
    p = dict(N=50, r_p=1.18e-3, L=2.265e-2, e_p=0.9, e_w=1.0, drive="sine", f=72.648, a=1e-3, g=9.81)
    assert wf.run_key(p) == "sine/N50_rp1.18e-3_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81"
    names = {wf.run_key({**p, k: v}) for k, v in
             [("N", 51), ("r_p", 1.19e-3), ("L", 2.3e-2), ("e_p", 0.91), ("e_w", 0.99), ("f", 72.649),
              ("a", 1.1e-3), ("g", 9.8), ("drive", "triangle")]}
    assert len(names) == 9 and wf.run_key(p) not in names


@pytest.mark.unit
def test_expand_grid_product_and_union():
    assert wf.expand_grid({"e_p": [0.5, 0.9], "N": [20, 50]}) == [
        {"N": 20, "e_p": 0.5}, {"N": 20, "e_p": 0.9}, {"N": 50, "e_p": 0.5}, {"N": 50, "e_p": 0.9}]
    assert wf.expand_grid([{"N": [10, 20]}, {"r_p": [1e-3]}]) == [{"N": 10}, {"N": 20}, {"r_p": 1e-3}]
    assert wf.expand_grid({"N": {"logspace": [5, 400, 4]}}) == [{"N": 5}, {"N": 22}, {"N": 93}, {"N": 400}]
    assert wf.grid_dims([{"r_p": [1e-3]}, {"e_p": [0.9], "N": [2]}]) == ["N", "r_p", "e_p"]   # canonical order
    assert wf.expand_grid({"N": [50, 20]}) == wf.expand_grid({"N": [20, 50]})                 # sorted values


@pytest.mark.unit
def test_merge_diagnostics_union_and_conflicts():
    a = dataclasses.asdict(Diagnostics(profiles=True, hist=False, budget=False, dz=1e-3, z_max=0.2))
    b = dataclasses.asdict(Diagnostics(profiles=True, hist=True, budget=True, dz=2e-3, z_min=-1e-3, z_max=0.1,
                                       hist_v_max=3.0, hist_bins=50))
    c = dataclasses.asdict(Diagnostics(profiles=False, dz=1e-4, z_max=5.0))   # profiles off: ignored
    m = wf.merge_diagnostics([a, b, c])
    assert (m["profiles"], m["hist"], m["budget"]) == (True, True, True)
    assert (m["dz"], m["z_min"], m["z_max"]) == (1e-3, -1e-3, 0.2)
    assert (m["hist_v_max"], m["hist_bins"]) == (3.0, 50)
    d = dataclasses.asdict(Diagnostics(hist=True, hist_z_lo=0.0, hist_z_hi=1e-2))
    with pytest.raises(wf.ConfigError, match="histogram layers"):
        wf.merge_diagnostics([b, d])


@pytest.mark.unit
def test_merge_control_most_demanding():
    a = dataclasses.asdict(RunControl(t_sample=100, dt_sample=1e-3, target_rel_err=0.01, max_cpu_s=50, t_warmup=5))
    b = dataclasses.asdict(RunControl(t_sample=300, dt_sample=2e-3, target_rel_err=0.002, max_cpu_s=20, t_warmup=9))
    m = wf.merge_control([a, b])
    assert (m["t_sample"], m["dt_sample"], m["target_rel_err"], m["max_cpu_s"], m["t_warmup"]) == \
        (300, 1e-3, 0.002, 50, 9)
    off = dataclasses.asdict(RunControl(target_rel_err=0.0, max_cpu_s=0.0))
    m = wf.merge_control([a, off])
    assert m["target_rel_err"] == 0.0 and m["max_cpu_s"] == 0.0      # 0 = never stop early / no budget
    with pytest.raises(wf.ConfigError, match="control.T0"):
        wf.merge_control([a, dataclasses.asdict(RunControl(T0=1.0))])


def _is_plain(x):
    if isinstance(x, dict):
        return all(isinstance(k, str) and _is_plain(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_is_plain(v) for v in x)
    return type(x) in (int, float, str, bool)


@pytest.mark.unit
def test_full_config_plan_shares_runs_and_passes_plain_values():
    cfg = load(ROOT / "config.yaml")
    plan = wf.plan(cfg)
    shared = plan.runs["sine/N50_rp1.18e-3_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81"]
    assert shared.scenes == ["fig1a", "fig3", "fig3_inset"]
    fig1a = cfg["scenes"]["fig1a"]["control"]
    assert 0 < shared.control["target_rel_err"] == fig1a["target_rel_err"] < cfg["defaults"]["control"]["target_rel_err"]
    assert shared.control["min_t_sample"] == fig1a["min_t_sample"]   # the strictest target, not before fig1a's ...
    t_samples = [cfg["defaults"]["control"]["t_sample"]] + [
        cfg["scenes"][s].get("control", {}).get("t_sample", 0.0) for s in shared.scenes]
    assert shared.control["t_sample"] == max(t_samples)       # ... the longest of the sharing scenes'
    assert shared.diagnostics["profiles"] and shared.diagnostics["budget"]   # fig1a/inset need profiles
    n_points = sum(len(s.points) for s in plan.scenes.values())
    assert len(plan.runs) < n_points                          # runs are shared ...
    assert len(plan.runs) == len({k for s in plan.scenes.values() for _, k in s.points})   # ... once each
    for run in plan.runs.values():
        assert run.control["seed"] == derive_seed(Physics(**run.physics))
        assert _is_plain(run.physics) and _is_plain(run.control) and _is_plain(run.diagnostics)
        assert wf.run_key(run.physics) == run.key
    for sc in plan.scenes.values():
        assert _is_plain(sc.theory_grid) and _is_plain([c for c, _ in sc.points])
    f3 = plan.scenes["fig3"]
    assert len(f3.points) >= 16 and f3.dims == ["N", "e_p"]
    inset = plan.scenes["fig3_inset"]
    assert len({json.dumps(c, sort_keys=True) for c, _ in inset.points}) == len(inset.points)   # no duplicates
    eps = sorted({c["e_p"] for c, _ in f3.points})
    assert len(eps) >= 8 and eps[0] <= 0.5 and eps[-1] >= 0.99
    assert len(plan.scenes["fig4"].points) >= 8


@pytest.mark.unit
def test_paper_parameters_in_config():
    sc = load(ROOT / "config.yaml")["scenes"]
    fig1a = dict(drive="sine", f=72.648, a=1e-3, N=50, r_p=1.18e-3, L=2.265e-2, e_p=0.9, e_w=1.0)
    assert sc["fig1a"]["physics"] == fig1a
    assert sc["fig1b"]["physics"] == {**fig1a, "e_p": 0.95, "e_w": 0.95}
    assert sc["fig2"]["physics"] == {**fig1a, "f": 30.0, "L": 4.8e-2}
    assert sc["fig2"]["diagnostics"]["hist"] and sc["fig2"]["diagnostics"]["hist_z_hi"] == 5e-3
    assert sc["fig3"]["grid"]["N"] == [20, 50] and sc["fig3"]["physics"]["e_w"] == 1.0
    assert sc["fig4"]["physics"] == dict(drive="triangle", f=30.0, a=1e-3, N=50, r_p=1.18e-3, L=4.8e-2,
                                         e_p=0.95, e_w=0.95)


@pytest.mark.unit
def test_plan_rejects_physical_nonsense_naming_scene_and_parameter():
    cfg = load(TEST_CONFIG)
    cfg["scenes"]["fig4"]["grid"] = {"N": [5], "r_p": [3.0e-2]}      # r_p > L/2
    with pytest.raises(wf.ConfigError, match=r"scenes\.fig4.*r_p=3e-2.*'r_p'"):
        wf.plan(cfg)


@pytest.mark.unit
def test_match_frequency_is_used_and_rounded():
    cfg = load(TEST_CONFIG)
    calls = []

    def fake(**kw):
        calls.append(kw)
        return 72.648 * (1 + (0.9 - kw["e_p"])) + 1.234567e-3

    plan = wf.plan(cfg, match_frequency=fake)
    fs = {c["e_p"]: plan.runs[k].physics["f"] for c, k in plan.scenes["fig3"].points}
    assert fs[0.9] == 72.648                                   # the reference point itself, exactly
    assert fs[0.7] == float(f"{72.648 * 1.2 + 1.234567e-3:.5g}")  # rounded to `digits` significant digits
    assert calls and all(c["ref_e_p"] == 0.9 and c["ref_f"] == 72.648 and c["e_p"] == 0.7 for c in calls)


# =========================================================================== schema
def _validator():
    import jsonschema
    return jsonschema.Draft202012Validator(load(SCHEMA))


@pytest.mark.unit
def test_schema_accepts_both_configs():
    for cfg in (ROOT / "config.yaml", TEST_CONFIG):
        errors = list(_validator().iter_errors(load(cfg)))
        assert not errors, [e.message for e in errors]


@pytest.mark.unit
def test_schema_matches_the_dataclasses():
    s = load(SCHEMA)["$defs"]
    assert set(s["physics"]["properties"]) == {f.name for f in dataclasses.fields(Physics)}
    assert set(s["control"]["properties"]) == {f.name for f in dataclasses.fields(RunControl)} - {"seed"}
    assert set(s["diagnostics"]["properties"]) == {f.name for f in dataclasses.fields(Diagnostics)}


@pytest.mark.unit
@pytest.mark.parametrize("edit, word", [
    (lambda c: c["scenes"]["fig1a"]["physics"].update(radius=1e-3), "radius"),
    (lambda c: c["scenes"]["fig1a"].update(control={"seed": 3}), "seed"),
    (lambda c: c["scenes"]["fig3"].update(gird={}), "gird"),
    (lambda c: c["scenes"]["fig3"]["grid"].update(e_x=[1]), "e_x"),
    (lambda c: c["scenes"]["fig1a"]["physics"].update(e_p=1.5), "1.5"),
    (lambda c: c["scenes"]["fig1a"]["physics"].update(N="1e-3"), "1e-3"),
])
def test_schema_rejects_with_the_key(edit, word):
    cfg = load(TEST_CONFIG)
    edit(cfg)
    errors = list(_validator().iter_errors(cfg))
    assert errors and any(word in (e.message + str(list(e.path))) for e in errors)


# =========================================================================== envs
@pytest.mark.unit
def test_envs_consistent():
    req = [l.strip() for l in (ROOT / "envs/requirements.txt").read_text().splitlines()
           if l.strip() and not l.startswith("#")]
    assert all(re.fullmatch(r"[A-Za-z0-9_.-]+==[0-9][A-Za-z0-9.]*", r) for r in req), req
    env = load(ROOT / "envs/environment.yaml")
    pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    assert sorted(pip, key=str.lower) == sorted(req, key=str.lower)
    assert "python=3.11" in env["dependencies"]
    from importlib.metadata import version
    for r in req:                      # the pins are what this machine runs
        name, v = r.split("==")
        assert version(name) == v, r


# =========================================================================== snakemake (subprocess)
@pytest.mark.slow
@pytest.mark.parametrize("args", [(), TEST_ARGS], ids=["config.yaml", "config_test.yaml"])
def test_dry_run(args, tmp_path):
    """Every rule is planned, also in a fresh clone, where the committed paper_figures/ (reports
    and PNGs) already exist: Snakemake must still rebuild them all from new results."""
    import shutil
    d = copy_repo(tmp_path / "repo")
    tracked = subprocess.run(["git", "ls-files", "paper_figures"], cwd=ROOT, capture_output=True, text=True)
    files = tracked.stdout.split() if tracked.returncode == 0 and tracked.stdout.strip() else \
        [str(p.relative_to(ROOT)) for p in (ROOT / "paper_figures").iterdir() if p.suffix != ".pdf"]   # .gitignore
    for f in files:                            # what a fresh clone has (not this clone's generated PDFs)
        (d / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, d / f)
    r = snakemake(d, "-n", *args)
    assert r.returncode == 0, r.stdout + r.stderr
    for rule in ("numba_cache", "simulate", "aggregate", "theory", "fig1", "fig2", "fig3", "fig4", "fig5", "fig6",
                 "summary", "theory_accuracy", "error_vs_runtime", "cost_table", "validation_scene",
                 "validation_speed", "validation_report", "stability_case", "stability_summary",
                 "render_stability", "all"):
        assert re.search(rf"^{rule}\s+\d+", r.stdout, re.M), rule


@pytest.mark.unit
def test_held_out_scenes_are_planned_apart_with_their_theory_models():
    cfg = load(ROOT / "config.yaml")
    plan = wf.plan(cfg)
    held = {s for s, sc in plan.scenes.items() if sc.held_out}
    assert held == set(cfg["validity_scenes"]) and not held & set(cfg["scenes"])
    paper_runs = {k for s in cfg["scenes"] for k in plan.scene_runs(s)}
    assert not paper_runs & {k for s in held for k in plan.scene_runs(s)}     # `all` runs none of them
    assert plan.scenes["fig4"].theory_models == ["paper", "kinetic", "corrected"]
    cfg["validity_scenes"]["fig4"] = cfg["scenes"]["fig4"]
    with pytest.raises(wf.ConfigError, match="both under scenes"):
        wf.plan(cfg)
    assert wf.plan(load(ROOT / "config.yaml")).scenes["fig4"].theory_corrections is None     # all of them
    del cfg["validity_scenes"]["fig4"], cfg["scenes"]["fig4"]["theory_models"]
    assert wf.plan(cfg).scenes["fig4"].theory_models == ["paper"]
    cfg["scenes"]["fig4"]["theory_corrections"] = ["kinetic_flux", "enskog"]
    assert wf.plan(cfg).scenes["fig4"].theory_corrections == ["kinetic_flux", "enskog"]
    assert not list(_validator().iter_errors(cfg))
    cfg["scenes"]["fig4"]["theory_corrections"] = ["kinetik_flux"]
    assert list(_validator().iter_errors(cfg))                                     # a misspelt name
    from granular.theory import CORRECTIONS
    enum = load(SCHEMA)["$defs"]["scene"]["properties"]["theory_corrections"]["items"]["enum"]
    assert enum == list(CORRECTIONS)                                              # the schema follows the code


@pytest.mark.slow
def test_validity_target_is_not_part_of_all(tmp_path):
    d = copy_repo(tmp_path / "repo")
    jobs = planned_jobs(d, "validity")
    assert {r for r, _ in jobs} == {"simulate", "aggregate", "theory", "validity"}
    assert all("validity" in o or "runs/" in o for _, o in jobs)
    assert not any(r == "validity" for r, _ in planned_jobs(d))          # `all` leaves it out


@pytest.mark.slow
def test_single_figure_target_builds_only_its_needs(tmp_path):
    d = copy_repo(tmp_path / "repo")
    jobs = planned_jobs(d, *TEST_ARGS, "fig3")
    rules = {r for r, _ in jobs}
    assert rules == {"simulate", "aggregate", "theory", "fig3"}   # numba_cache is only part of `all`
    assert {o for r, o in jobs if r == "aggregate"} == {"results/test/scenes/fig3.nc",
                                                        "results/test/scenes/fig3_inset.nc"}


@pytest.mark.slow
@pytest.mark.parametrize("edit, expect", [
    ("unknown key", "foo"),
    ("nonsense", "r_p"),
    *[(name, f"'{key}'") for name, (_, key) in BAD_CONFIGS.items()],      # the key, quoted
])
def test_bad_config_fails_before_any_job(tmp_path, edit, expect):
    d = copy_repo(tmp_path / "repo")
    cfg = load(TEST_CONFIG)
    if edit == "unknown key":
        cfg["scenes"]["fig2"]["diagnostics"]["foo"] = 1
    elif edit == "nonsense":
        cfg["scenes"]["fig4"]["grid"]["N"] = [5]
        cfg["scenes"]["fig4"]["physics"]["r_p"] = 0.03
    else:
        BAD_CONFIGS[edit][0](cfg)
    (d / "bad.yaml").write_text(yaml.safe_dump(cfg))
    r = snakemake(d, "-n", "--configfile", "bad.yaml", "--replace-workflow-config")
    assert r.returncode != 0
    msg = r.stdout + r.stderr
    assert expect in msg and "Job stats" not in msg
    assert not (d / "results").exists() or not any((d / "results").rglob("*.nc"))
    if edit in BAD_CONFIGS:           # one-scene configs: no file at all under results/
        assert not (d / "results").exists() or not any(x.is_file() for x in (d / "results").rglob("*"))
    assert "properties:" not in msg and "$schema" not in msg          # no dump of the schema
    line = next(ln for ln in msg.splitlines() if ln.startswith("Invalid config"))
    assert f"'{expect}'" in line or expect in line


@pytest.mark.unit
def test_schema_error_is_one_line_naming_key_and_rule():
    cfg = load(TEST_CONFIG)
    cfg["scenes"]["fig2"]["diagnostics"]["foo"] = 1
    assert wf.schema_error(cfg, SCHEMA) == ("Invalid config: unknown key 'foo' at scenes.fig2.diagnostics: "
                                            "Additional properties are not allowed ('foo' was unexpected)")
    cfg = load(TEST_CONFIG)
    cfg["scenes"]["fig4"]["physics"]["e_p"] = 1.5
    assert wf.schema_error(cfg, SCHEMA) == ("Invalid config: key 'e_p' at scenes.fig4.physics.e_p: "
                                            "1.5 is greater than the maximum of 1")


@pytest.mark.slow
def test_a_missing_scene_is_named(tmp_path):
    """Without the fig2 scene, `all` warns that it leaves fig2 out (and that the old png is stale),
    and `snakemake fig2` names the missing scene instead of 'No rule to produce fig2'."""
    d = copy_repo(tmp_path / "repo")
    cfg = load(TEST_CONFIG)
    del cfg["scenes"]["fig2"]
    (d / "nofig2.yaml").write_text(yaml.safe_dump(cfg))
    stale = d / "results/test/paper_figures/fig2.png"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"old")
    r = snakemake(d, "-n", "--configfile", "nofig2.yaml")
    assert r.returncode == 0, r.stderr
    assert "fig2 is left out of `all`: the config has no scene fig2" in r.stdout + r.stderr
    assert "fig2.png left from an earlier run" in r.stdout + r.stderr
    r = snakemake(d, "-n", "fig2", "--configfile", "nofig2.yaml")
    assert r.returncode != 0
    assert "fig2 needs the scene(s) fig2, which the config does not define" in r.stdout + r.stderr


@pytest.mark.slow
def test_simulate_checks_its_output_before_any_work(tmp_path):
    """A bad --out fails at once with one line and exit 2 (no traceback, no simulation)."""
    sim = ROOT / "scripts/simulate.py"
    for out, why in (("/dev/null/run.nc", "/dev/null is not a folder"), (str(tmp_path), "is a directory")):
        # a run this long would take minutes: the check must come first
        p = subprocess.run([sys.executable, str(sim), "--t-sample", "1e4", "--max-cpu-s", "0", "--out", out],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: cannot write the output file {out}: "), lines
        assert why in lines[0]
    new = tmp_path / "a" / "b" / "run.nc"               # a missing folder is created
    p = subprocess.run([sys.executable, str(sim), "--N", "3", "--t-warmup", "0.01", "--t-sample", "0.02",
                        "--progress-s", "0", "--out", str(new)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert new.exists() and sorted(x.name for x in new.parent.iterdir()) == ["run.nc"]


@pytest.mark.slow
def test_simulate_help_shows_each_default_once():
    p = subprocess.run([sys.executable, str(ROOT / "scripts/simulate.py"), "--help"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0
    assert "(default: None)" not in p.stdout and "PHYSICS." not in p.stdout
    assert re.search(r"--e-p E_P\s+particle-particle normal restitution coefficient \[1\]\s+\(default 0\.9\)", p.stdout)
    assert p.stdout.count("(default 0.9)") == 1


@pytest.mark.unit
def test_the_schema_injects_no_default_into_a_scene():
    """Snakemake's validate() writes schema defaults into every scene's physics/control/diagnostics
    block, where they would override the config's `defaults:` section (a tau_fraction default of 0
    once switched adaptive sampling off for fig1a and, by the run merge, for its shared runs)."""
    schema = load(SCHEMA)

    def defaults_in(node, path=""):
        if isinstance(node, dict):
            if "default" in node and path.count("/properties/") >= 1 and "/$defs/" in path:
                yield path
            for k, v in node.items():
                yield from defaults_in(v, f"{path}/{k}")
    bad = [p for p in defaults_in(schema) if any(f"/$defs/{b}/" in p for b in ("physics", "control", "diagnostics"))]
    assert bad == []
    import snakemake.utils
    cfg = load(ROOT / "config.yaml")
    snakemake.utils.validate(cfg, str(SCHEMA))
    plan = wf.plan(cfg)
    assert {r.control["tau_fraction"] for k, r in plan.runs.items()} == {cfg["defaults"]["control"]["tau_fraction"]}


@pytest.mark.unit
def test_the_workflow_settings_take_their_defaults_from_the_schema():
    """paths, plots, precision and stability.level have their defaults in the schema only: a config
    without them gets them from validate(), the Snakefile and the rules read them from the config
    (no second copy in code), and no scene gains a key."""
    import copy
    import snakemake.utils
    cfg = load(ROOT / "tests" / "config_test.yaml")
    for k in ("paths", "plots", "precision"):
        cfg.pop(k, None)
    cfg["stability"] = {"cases": ["tall_flight_static"]}
    scenes = copy.deepcopy(cfg["scenes"])
    snakemake.utils.validate(cfg, str(SCHEMA))
    assert cfg["paths"] == {"results": "results", "figures": "paper_figures"}
    assert cfg["plots"] == {"min_count_frac": 1e-3, "max_rel_err": 0.1, "n_sigma_agree": 3.0, "rel_tol_agree": 0.05}
    assert cfg["precision"] == {"theory_accuracy_quick": False, "points_per_decade": 8}
    assert cfg["stability"]["level"] == "full"
    assert cfg["scenes"] == scenes             # no default lands in a scene (Scene holds theory_models')
    code = "\n".join(p.read_text() for p in [ROOT / "Snakefile", *sorted((ROOT / "rules").glob("*.smk"))])
    for literal in ('"paper_figures"', '"rel_tol_agree": 0.05', '"points_per_decade": 8', 'get("level", "full")'):
        assert literal not in code, literal


@pytest.mark.unit
def test_outputs_get_the_umask_mode(tmp_path):
    """Atomic writes go through a private temporary file; the result must not stay 0600."""
    import os
    import xarray as xr
    from granular import io
    old = os.umask(0o022)
    try:
        io.write_netcdf(xr.Dataset({"x": ("i", [1.0])}), tmp_path / "a.nc")
        io.write_text("t\n", tmp_path / "c.md")
        os.umask(0o027)
        io.write_text("t\n", tmp_path / "d.md")
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in tmp_path.iterdir()}
    assert modes == {"a.nc": 0o644, "c.md": 0o644, "d.md": 0o640}


@pytest.mark.slow
def test_profile_lets_a_two_thread_job_run_alone(tmp_path):
    """With the default profile and `-j2`, a threads: 2 job (the speed benchmark) never overlaps
    another job (a `cores:` entry in the profile broke this)."""
    (tmp_path / "profiles/default").mkdir(parents=True)
    (tmp_path / "profiles/default/config.yaml").write_text((ROOT / "profiles/default/config.yaml").read_text())
    (tmp_path / "Snakefile").write_text(
        'rule all:\n    input: "big.txt", expand("s{i}.txt", i=range(3))\n'
        'rule big:\n    output: "big.txt"\n    threads: 2\n'
        '    shell: "date +%s.%N > {output}; sleep 1.5; date +%s.%N >> {output}"\n'
        'rule small:\n    output: "s{i}.txt"\n    threads: 1\n'
        '    shell: "date +%s.%N > {output}; sleep 1.5; date +%s.%N >> {output}"\n')
    r = snakemake(tmp_path, "-j2")
    assert r.returncode == 0, r.stderr
    span = {p.stem: [float(x) for x in p.read_text().split()] for p in tmp_path.glob("*.txt")}
    b0, b1 = span.pop("big")
    assert len(span) == 3 and all(e <= b0 or s >= b1 for s, e in span.values()), span
    assert any(s1 < e2 and s2 < e1 for k1, (s1, e1) in span.items() for k2, (s2, e2) in span.items() if k1 < k2)


# --------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    d = copy_repo(tmp_path_factory.mktemp("e2e") / "repo")
    t0 = time.time()
    r = snakemake(d, "-j2", *TEST_ARGS, timeout=900)
    elapsed = time.time() - t0
    assert r.returncode == 0, r.stdout[-5000:] + r.stderr[-5000:]
    (d / "e2e_seconds.txt").write_text(f"{elapsed:.1f}\n")
    print(f"\nend-to-end test workflow: {elapsed:.1f} s")
    return d, elapsed


def snakefile_plan(d):
    """The plan exactly as the Snakefile computed it in ``d`` (match_frequency through its cache)."""
    from granular.theory import match_frequency
    mf = wf.cached(match_frequency, d / "results/test/.cache/match_frequency.json", wf.theory_version())
    return wf.plan(load(TEST_CONFIG), match_frequency=mf)


@pytest.mark.e2e
def test_e2e_every_output_exists_opens_and_carries_units_and_provenance(e2e):
    import xarray as xr
    d, _ = e2e
    res = d / "results/test"
    plan = snakefile_plan(d)
    runs = [res / "runs" / f"{k}.nc" for k in plan.runs]
    scenes = [res / "scenes" / f"{s}.nc" for s in plan.scenes]
    theory = [res / "theory" / f"{s}.nc" for s in plan.scenes]
    figs = [res / "figures" / f"fig{i}.nc" for i in range(1, 6)]
    for p in runs + scenes + theory + figs:
        assert p.exists(), p
        with xr.open_dataset(p) as ds:
            assert ds.attrs.get("code_version") and ds.attrs.get("created"), p
            assert "git_commit" in ds.attrs, p
            missing = [v for v in ds.data_vars if ds[v].dtype.kind in "fiu" and "units" not in ds[v].attrs]
            assert not missing, (p, missing)
    for i in range(1, 7):
        for ext in ("pdf", "png"):
            f = res / "paper_figures" / f"fig{i}.{ext}"
            assert f.exists() and f.stat().st_size > 1000, f
    assert (res / "paper_figures/COMPARISON.md").read_text().count("## Fig.") == 6             # fig1 .. fig6
    for rule in ("numba_cache", "summary", "fig3"):
        assert list((res / "logs").rglob(f"{rule}*.log")), rule
        assert list((res / "benchmarks").rglob(f"{rule}*.tsv")), rule
    assert len(list((res / "logs/simulate").rglob("*.log"))) == len(plan.runs)


@pytest.mark.e2e
def test_e2e_scene_files_follow_the_grid(e2e):
    import xarray as xr
    d, _ = e2e
    res = d / "results/test"
    with xr.open_dataset(res / "scenes/fig3.nc") as s:
        assert s["theta"].dims == ("N", "e_p") and s["theta"].shape == (2, 2)
        assert bool(s["has_run"].all())
        for v in ("n_collisions", "cpu_time_s", "f", "stop_reason"):
            assert s[v].dims == ("N", "e_p"), v
        assert s["f"].sel(e_p=0.9).values.tolist() == [72.648, 72.648]
        # one cell equals its run file
        base = {k[5:]: v for k, v in s.attrs.items() if k.startswith("base_")}
        key = wf.run_key({**base, "e_p": 0.7, "N": 5, "f": float(s["f"].sel(e_p=0.7, N=5))})
        with xr.open_dataset(res / "runs" / f"{key}.nc") as run:
            assert float(s["theta"].sel(e_p=0.7, N=5)) == float(run["theta"])
            assert float(s["n_collisions"].sel(e_p=0.7, N=5)) == run.attrs["n_collisions"]
    with xr.open_dataset(res / "scenes/fig3_inset.nc") as s:   # union grid: sparse hypercube
        assert s["has_run"].sum() == 3 and s["has_run"].size == 4
        assert np.isnan(float(s["theta"].where(~s["has_run"]).max(skipna=False)))


@pytest.mark.e2e
def test_e2e_figure_data(e2e):
    import xarray as xr
    from granular.theory import fluxes
    d, _ = e2e
    res = d / "results/test"
    fig = lambda i: xr.open_dataset(res / f"figures/fig{i}.nc")  # noqa: E731
    sc = lambda s: xr.open_dataset(res / f"scenes/{s}.nc")  # noqa: E731
    th = lambda s: xr.open_dataset(res / f"theory/{s}.nc")  # noqa: E731
    # fig1: masked T profiles are the scene's where valid, hidden elsewhere
    f1, a = fig(1), sc("fig1a")
    e = f1.sel(panel="a")
    ok = e["valid"].values.astype(bool)
    n, tz, tz_err = (a[v].squeeze().values for v in ("n", "T_z", "T_z_err"))
    plots = load(TEST_CONFIG)["plots"]
    with np.errstate(invalid="ignore", divide="ignore"):
        expect = (n >= plots["min_count_frac"] * np.nanmax(n)) & (tz_err / tz <= plots["max_rel_err"]) & np.isfinite(tz)
    assert ok.any()
    np.testing.assert_array_equal(ok, expect)
    np.testing.assert_allclose(e["T_z"].values[ok], tz[ok])
    assert np.isnan(e["T_z"].values[~ok]).all()
    # fig2: Gaussian fits have the histogram's area, kurtosis from the histogram's moments
    f2 = fig(2)
    v = f2["v"].values
    dv = v[1] - v[0]
    for c in "xyz":
        p = f2[f"hist_v_{c}"].values
        assert abs(f2[f"fit_v_{c}"].sum() * dv - p.sum() * dv) < 0.1
        mu = (v * p).sum() / p.sum()
        k = ((v - mu) ** 4 * p).sum() * p.sum() / ((v - mu) ** 2 * p).sum() ** 2
        assert float(f2[f"kurtosis_{c}"]) == pytest.approx(k, rel=1e-9)
    # fig3: MD points are the scene's theta; theory curve is the theory file's eq. (11)
    f3, s3, t3 = fig(3), sc("fig3"), th("fig3")
    np.testing.assert_array_equal(f3["theta_md"].values, s3["theta"].transpose("e_p", "N").values)
    t = t3["theta_eq11"].squeeze()
    t = t.isel(N=0) if "N" in t.dims else t
    np.testing.assert_allclose(f3["theta_eq11"].values, t.values)
    np.testing.assert_allclose(f3["theta_asymptote"], 1 - 2.5 * (1 - f3["e_p_theory"]))
    assert f3.sizes["vary_N_N"] == 2 and f3.sizes["vary_rp_r_p"] == 2
    # fig4: the marked peak is the theory's maximum
    f4 = fig(4)
    i = int(np.nanargmax(f4["T_xy_theory"].values))
    assert float(f4["N_peak_theory"]) == float(f4["N_theory"][i])
    # fig5: a ratio recomputed by hand
    f5, s4 = fig(5), sc("fig4")
    p = s4.isel(N=0)
    q = fluxes(float(p["T_xy_mean"]), float(p["T_z_mean"]), N=int(p["N"]), r_p=float(p["r_p"]), L=float(p["L"]),
               e_p=float(p["e_p"]), e_w=float(p["e_w"]), drive="triangle", a=float(p["a"]), f=float(p["f"]))
    assert float(f5["fig4_Q_pp_ratio"][0]) == pytest.approx(float(p["Q_pp"]) / float(q["Q_pp"]), rel=1e-9)


@pytest.mark.e2e
def test_e2e_summary(e2e):
    import pandas as pd
    d, _ = e2e
    df = pd.read_csv(d / "results/test/summary.csv", comment="#")
    plan = snakefile_plan(d)
    assert len(df) == sum(len(s.points) for s in plan.scenes.values())
    np.testing.assert_allclose(df["dev_theta_sigma"], (df["theta"] - df["theory_theta"]) / df["theta_err"])
    assert (df["n_collisions"] > 0).all() and (df["cpu_time_s"] >= 0).all()
    header = (d / "results/test/summary.csv").read_text().splitlines()[:3]
    assert header[1].startswith("# units:") and "T_xy=m2 s-2" in header[1] and "code_version=" in header[2]


@pytest.mark.e2e
def test_e2e_validation_outputs(e2e):
    """rules/validation.smk: one file per validation scene with its checks, the speed file, the
    figure and VALIDATION.md generated from them (every check of the files is a table row)."""
    import xarray as xr
    from granular import validation
    d, _ = e2e
    res = d / "results/test"
    cfg = load(TEST_CONFIG)["validation"]
    rows = 0
    for scene in ("elastic", "haff", "gravity", "plate"):
        p = res / "validation" / f"{scene}.nc"
        with xr.open_dataset(p) as ds:
            assert ds.attrs.get("code_version") and ds.attrs.get("engine_version") and "git_commit" in ds.attrs, p
            missing = [v for v in ds.data_vars if ds[v].dtype.kind in "fiu" and "units" not in ds[v].attrs]
            assert not missing, (p, missing)
            checks = validation.read_checks(ds)
        assert checks and all(validation.status(c) in ("pass", "FAIL", "inconclusive", "info") for c in checks)
        assert all(math.isfinite(c["tolerance"]) for c in checks)
        rows += len(checks)
        assert (res / "logs/validation" / f"{scene}.log").exists()
        assert (res / "benchmarks/validation" / f"{scene}.tsv").exists()
    with xr.open_dataset(res / "validation/elastic.nc") as ds:
        assert ds["phi"].values.tolist() == cfg["elastic"]["phi"]
        assert (ds["rate"] > 0).all() and (ds["Z"] > 1).all()
    with xr.open_dataset(res / "validation/plate.nc") as ds:
        assert ds.sizes["bounce_stable"] == cfg["plate"]["n_bounces_stable"]
        assert float(abs(ds["fp_dt"]).max()) < cfg["plate"]["tol_fixed"]       # exact to round-off even when tiny
    with xr.open_dataset(res / "validation/speed.nc") as ds:
        assert ds["phi"].values.tolist() == cfg["speed"]["phi"] and (ds["collisions_per_s"] > 0).all()
    for ext in ("pdf", "png"):
        f = res / "paper_figures" / f"validation.{ext}"
        assert f.exists() and f.stat().st_size > 1000, f
    md = (res / "paper_figures/VALIDATION.md").read_text()
    table_rows = [l for l in md.splitlines() if l.startswith("| ") and not l.startswith(("| check ", "| phi "))]
    assert len(table_rows) == rows + len(cfg["speed"]["phi"])
    assert re.search(r"\*\*\d+ of \d+ checks pass", md) and "## Speed on the standard system" in md



@pytest.mark.e2e
def test_e2e_stability_outputs(e2e):
    """rules/stability.smk: one file per configured case, results/stability/summary.nc with one row
    each (in config order), and STABILITY.md generated from it (one table row per case)."""
    import xarray as xr
    d, _ = e2e
    res = d / "results/test"
    cases = load(TEST_CONFIG)["stability"]["cases"]
    for c in cases:
        assert (res / "stability/cases" / f"{c}.nc").exists(), c
        assert (res / "logs/stability" / f"{c}.log").exists() and (res / "benchmarks/stability" / f"{c}.tsv").exists()
    with xr.open_dataset(res / "stability/summary.nc") as ds:
        assert list(ds["case"].values) == cases and ds.attrs.get("git_commit") and ds.attrs.get("code_version")
        assert set(ds["level"].values) == {"quick"}
        assert bool((ds["passed"] == 1).all()), dict(zip(ds["case"].values, ds["outcome"].values))
        assert bool((ds["wall_s"] > 0).all()) and ds["wall_s"].attrs["units"] == "s"
        outcomes = [str(x) for x in ds["outcome"].values]
    md = (res / "paper_figures/STABILITY.md").read_text()
    rows = [ln for ln in md.splitlines() if ln.startswith("| `")]
    assert [r.split("`")[1] for r in rows] != [] and sorted(r.split("`")[1] for r in rows) == sorted(cases)
    assert all(o.split(";")[0].replace("|", "\\|") in md for o in outcomes)
    assert f"**{len(cases)} of {len(cases)} cases show their expected behaviour.**" in md

@pytest.mark.e2e
def test_e2e_nothing_left_to_do(e2e):
    d, _ = e2e
    assert planned_jobs(d, *TEST_ARGS) == []


# rules/precision.smk: the work-precision figure reads every run's trace, the cost table every job's benchmark
PRECISION_JOBS = [("error_vs_runtime", "results/test/paper_figures/error_vs_runtime.pdf"),
               ("cost_table", "results/test/paper_figures/COST.md")]


@pytest.mark.e2e
def test_e2e_error_vs_runtime_and_cost_table(e2e):
    """The work-precision figure and the cost table come out of the test workflow and carry the data."""
    import xarray as xr
    d, _ = e2e
    res = d / "results/test"
    plan = snakefile_plan(d)
    for ext in ("pdf", "png"):
        f = res / "paper_figures" / f"error_vs_runtime.{ext}"
        assert f.exists() and f.stat().st_size > 1000, f
    with xr.open_dataset(res / "theory/accuracy.nc") as acc, xr.open_dataset(res / "figures/error_vs_runtime.nc") as f:
        assert set(f["scene"].values) == set(plan.scenes)
        for s in plan.scenes:                  # the plotted trace is the representative run's own trace
            e = f.sel(scene=s)
            key = str(e["run_key"].values)
            assert key in [f"results/test/runs/{k}.nc" for k in plan.scene_runs(s)]
            with xr.open_dataset(d / key) as run:
                cpu, rel = run["trace_cpu_time"].values, run["trace_theta_rel_err"].values
                x, y = e["cpu_time"].values, e["theta_rel_err"].values
                ok = np.isfinite(x)
                assert ok.sum() >= 3 and np.all(np.diff(x[ok]) > 0)
                for xi, yi in zip(x[ok], y[ok]):
                    assert yi == rel[np.flatnonzero(cpu == xi)[0]]
                assert x[ok][-1] == cpu[np.isfinite(rel)][-1] and str(e["stop_reason"].values) == run.attrs["stop_reason"]
        assert f.sizes["run"] == sum(len(plan.scene_runs(s)) for s in plan.scenes)
        md = (res / "paper_figures" / "ERROR_VS_RUNTIME.md").read_text()
        for s in plan.scenes:                  # the report's merit is the run file's error x sqrt(job CPU s)
            key = str(f.sel(scene=s)["run_key"].values)
            with xr.open_dataset(d / key) as run:
                merit = abs(float(run["theta_err"]) / float(run["theta"])) * math.sqrt(sum(
                    float(v) for k, v in run.attrs.items() if k.startswith("cost_") and k.endswith("_cpu_s")))
            row = next(line for line in md.splitlines() if line.startswith(f"| `{s}` |"))
            assert f"| {merit:.2e} |" in row, (row, merit)
        r = f["ref_theta_rel_err"].values * np.sqrt(f["ref_cpu_time"].values)
        assert r[0] == pytest.approx(r[-1])                                    # the 1/sqrt(t) reference
        assert list(f["method"].values) == list(acc["method"].values)
        np.testing.assert_array_equal(f["time_per_eval_s"].values, acc["time_per_eval_s"].values)
        np.testing.assert_array_equal(f["max_rel_error_F"].values, acc["max_rel_error_F"].values)
        assert acc["max_rel_error"].values[list(acc["method"].values).index("closed_form")] < 1e-12
    cost = json.loads((res / "paper_figures/COST.json").read_text())
    assert cost["missing"] == []                                               # every job left a benchmark
    assert [j for j, v in cost["jobs"].items() if "cpu_time_benchmark" not in v] == []   # and its own CPU count
    assert cost["total"]["jobs"] >= len(plan.runs) + 2 * len(plan.scenes) + 5
    for fig in ("fig1", "fig2", "fig3", "fig4", "fig5", "error_vs_runtime", "summary", "all"):
        assert cost["per_figure"][fig]["cpu_time_s"] > 0, fig
    assert cost["per_rule"]["simulate"]["jobs"] == len(plan.runs)
    cfg = load(d / "tests/config_test.yaml")                                   # every rule file's jobs count
    assert cost["per_rule"]["stability"]["jobs"] == len(cfg["stability"]["cases"]) + 2   # + summary, render
    assert cost["per_rule"]["validation"]["jobs"] >= 2 and cost["per_rule"]["numba_cache"]["jobs"] == 1
    sim = sum(v["cpu_time"] for k, v in cost["jobs"].items() if k.startswith("simulate/"))
    assert cost["per_rule"]["simulate"]["cpu_time_s"] == pytest.approx(sim)
    longest = max(v["s"] for k, v in cost["jobs"].items() if k.startswith("simulate/"))
    assert cost["per_rule"]["simulate"]["longest_job_s"] == pytest.approx(longest)
    assert cost["per_figure"]["fig3"]["cpu_time_s"] < cost["per_figure"]["all"]["cpu_time_s"]
    md = (res / "paper_figures/COST.md").read_text()
    assert "| `simulate` |" in md and "| `fig3` |" in md and "Total:" in md


def _edited(d, edit) -> str:
    cfg = load(d / "tests/config_test.yaml")
    edit(cfg)
    (d / "edited.yaml").write_text(yaml.safe_dump(cfg))
    return "edited.yaml"


@pytest.mark.e2e
def test_e2e_grid_change_reruns_exactly_the_affected_jobs(e2e):
    d, _ = e2e
    f = _edited(d, lambda c: c["scenes"]["fig4"]["grid"].update(N=[5, 10, 15]))   # 20 -> 15
    jobs = planned_jobs(d, "--configfile", f, "--replace-workflow-config")
    assert jobs == sorted([
        ("simulate", "results/test/runs/triangle/N15_rp1.18e-3_ep0.95_ew0.95_f30_a1e-3_L4.8e-2_g9.81.nc"),
        ("aggregate", "results/test/scenes/fig4.nc"),
        ("fig4", "results/test/paper_figures/fig4.pdf"), ("fig5", "results/test/paper_figures/fig5.pdf"),
        ("fig6", "results/test/paper_figures/fig6.pdf"),
        ("summary", "results/test/summary.csv"), *PRECISION_JOBS, ("all", "")])


@pytest.mark.e2e
def test_e2e_param_change_reruns_exactly_the_affected_jobs(e2e):
    d, _ = e2e
    f = _edited(d, lambda c: c["scenes"]["fig2"].setdefault("control", {}).update(t_sample=5.0))  # not on the grid
    jobs = planned_jobs(d, "--configfile", f, "--replace-workflow-config")
    assert jobs == sorted([
        ("simulate", "results/test/runs/sine/N10_rp1.18e-3_ep0.9_ew1_f30_a1e-3_L4.8e-2_g9.81.nc"),
        ("aggregate", "results/test/scenes/fig2.nc"), ("fig2", "results/test/paper_figures/fig2.pdf"),
        ("summary", "results/test/summary.csv"), *PRECISION_JOBS, ("all", "")])


@pytest.mark.e2e
def test_e2e_shared_run_change_propagates_to_every_scene_using_it(e2e):
    d, _ = e2e
    # fig3_inset shares (N=5, 10 at r_p = 1.18 mm) with fig3 and (N=10) with fig1a: a longer t_sample
    # there is the most demanding request, so those runs rerun, with every scene built on them.
    f = _edited(d, lambda c: c["scenes"]["fig3_inset"].update(control={"t_sample": 5.0}))
    jobs = planned_jobs(d, "--configfile", f, "--replace-workflow-config")
    sim = {o for r, o in jobs if r == "simulate"}
    assert sim == {f"results/test/runs/sine/{p}_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81.nc"
                   for p in ("N5_rp1.18e-3", "N10_rp1.18e-3", "N10_rp1e-3")}
    assert {o for r, o in jobs if r == "aggregate"} == {f"results/test/scenes/{s}.nc" for s in ("fig1a", "fig3", "fig3_inset")}
    assert {r for r, _ in jobs} == {"simulate", "aggregate", "fig1", "fig3", "fig5", "summary", "error_vs_runtime",
                                    "cost_table", "all"}


@pytest.mark.slow
def test_git_commit_is_dirty_for_code_not_for_regenerated_figures(tmp_path):
    """Provenance: a rerun of the workflow rewrites the committed paper_figures/ (not dirty); a
    changed tracked source file is dirty; so is a git that cannot answer."""
    from granular.io import git_commit

    def git(*args):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                       capture_output=True)
    git("init", "-q")
    (tmp_path / "paper_figures").mkdir()
    (tmp_path / "paper_figures" / "COST.md").write_text("a\n")
    (tmp_path / "Snakefile").write_text("a\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "x.py").write_text("a\n")
    git("add", "-A")
    git("commit", "-q", "-m", "init")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True).stdout.strip()
    sub = tmp_path / "sub"                       # asked from a subdirectory, like the package's own
    assert git_commit(sub) == head
    (tmp_path / "paper_figures" / "COST.md").write_text("b\n")
    assert git_commit(sub) == head
    (tmp_path / "Snakefile").write_text("b\n")
    assert git_commit(sub) == head + "-dirty"
    (tmp_path / "Snakefile").write_text("a\n")
    (tmp_path / ".git" / "index").write_bytes(b"garbage")    # status fails: not reported clean
    assert git_commit(sub).endswith("-dirty")


@pytest.mark.e2e
def test_e2e_a_comment_reruns_nothing_and_a_function_only_its_dependants(e2e):
    """Fingerprints follow the code, not the text: comments, docstrings and formatting rerun nothing
    (not even the edited script's own rule); a new function in the theory reruns what imports the
    theory and what uses its files, and no simulation or engine-only stability case."""
    d, _ = e2e
    eng, th, sim = (d / "scripts/granular/engine.py", d / "scripts/granular/theory/solver.py", d / "scripts/simulate.py")
    saved = {p: p.read_text() for p in (eng, th, sim)}
    try:
        eng.write_text(saved[eng].replace("\ndef ", "\n# an added comment\n\n\ndef ", 1) + "\n# end\n")
        th.write_text(saved[th] + "\n# a comment at the end of the theory\n")
        assert saved[sim].startswith('"""Run one event-driven')
        sim.write_text(saved[sim].replace('"""Run one event-driven', '"""Run one (documented) event-driven', 1))
        assert planned_jobs(d, *TEST_ARGS) == []
        th.write_text(saved[th] + "\n\ndef _an_added_helper():\n    return 1\n")
        jobs = planned_jobs(d, *TEST_ARGS)
        rules = {r for r, _ in jobs}
        assert {"theory", "fig5", "summary", "theory_accuracy"} <= rules, rules
        # no simulation reruns, nor what only the simulations feed; figures that plot the theory's
        # files (fig1's theory levels, ...) follow the rerun theory jobs, as Snakemake propagates them
        assert not rules & {"simulate", "aggregate", "numba_cache", "validation_scene", "validation_speed"}, rules
        cases = {Path(o).stem for r, o in jobs if r == "stability_case"}
        assert cases == {"theory_theta_ep"}, cases          # not long_elastic, tall_flight_static, ...
    finally:
        for p, text in saved.items():
            p.write_text(text)
    assert planned_jobs(d, *TEST_ARGS) == []


def _data_values(path):
    """A netCDF file's data variables, without the clocks (CPU and wall time traces)."""
    import xarray as xr
    with xr.open_dataset(path) as ds:
        return {k: ds[k].values.copy() for k in ds.data_vars if "cpu" not in k and "wall" not in k}


@pytest.mark.e2e
def test_e2e_recovery_after_sigkill(e2e, tmp_path):
    """Kill a running workflow with SIGKILL: the next run stops at Snakemake's lock; the README's
    recovery (`snakemake --unlock`, then the same command) finishes it, and every result equals the
    uninterrupted run's value for value."""
    import os
    import signal
    ref, _ = e2e
    d = copy_repo(tmp_path / "repo")
    args = (*TEST_ARGS, "fig4")
    p = subprocess.Popen([sys.executable, "-m", "snakemake", "-j2", *args], cwd=d, start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = d / "results/test/runs/triangle"
    for _ in range(1200):                       # kill once the first run is written, mid-workflow
        if p.poll() is not None or (runs.exists() and any(runs.glob("*.nc"))):
            break
        time.sleep(0.1)
    assert p.poll() is None, "the workflow finished before it could be killed"
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert not (d / "results/test/paper_figures/fig4.pdf").exists()
    r = snakemake(d, "-j2", *args)
    assert r.returncode != 0 and "LockException" in r.stdout + r.stderr
    assert snakemake(d, "--unlock", *TEST_ARGS).returncode == 0
    r = snakemake(d, "-j2", *args)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    files = sorted(p.relative_to(d) for p in (d / "results/test").rglob("*.nc")
                   if "runs" in p.parts or p.name == "fig4.nc")
    assert len(files) >= 5                      # 3 runs, the scene, the theory, the figure data
    for rel in files:
        a, b = _data_values(d / rel), _data_values(ref / rel)
        assert a.keys() == b.keys(), rel
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{rel}: {k}")


@pytest.mark.slow
def test_snakemake_lint_is_clean():
    """.ci/run fails on any lint (e.g. a function among the rules); say so in the test suite too."""
    r = subprocess.run([sys.executable, "-m", "snakemake", "--lint"], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
