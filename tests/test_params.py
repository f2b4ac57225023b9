"""Each physical parameter's name, unit, help and default live once, in granular.params; the CLIs,
the netCDF units, the grid axes, the theory defaults and the config schema derive from them."""
import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from granular import params

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
SCHEMA = SCRIPTS / "schemas" / "config.schema.yaml"


def _run(*args):
    p = subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "COLUMNS": "1000"})
    assert p.returncode == 0, p.stderr
    return p.stdout


def _option_help(text: str) -> dict:
    """``--flag`` -> its help, whitespace collapsed, from an argparse --help text."""
    blocks = re.split(r"\n(?=  -)|\n\n", text)   # an option, or the end of its group
    return {b.split()[0]: " ".join(b.split()) for b in blocks if b.startswith("  --")}


@pytest.mark.unit
def test_every_field_has_unit_and_help():
    for cls in params.SECTIONS.values():
        for f in dataclasses.fields(cls):
            assert set(f.metadata) == {"unit", "help"}, f.name
            assert f.metadata["help"] and f.metadata["help"] == f.metadata["help"].strip(), f.name
            u = f.metadata["unit"]
            assert u is None or re.fullmatch(r"1|[A-Za-z]+(-?\d)?( [A-Za-z]+(-?\d)?)*", u), (f.name, u)
    assert len(params.SPECS) == sum(len(dataclasses.fields(c)) for c in params.SECTIONS.values())  # names unique
    assert params.GRID_AXES == ("N", "r_p", "L", "e_p", "e_w", "drive", "f", "a", "g")
    assert params.UNITS["g"] == "m s-2" and params.UNITS["T0"] == "m2 s-2" and "drive" not in params.UNITS


@pytest.mark.slow
def test_simulate_help_shows_each_help_unit_and_default_once():
    text = _run(SCRIPTS / "simulate.py", "--help")
    options = _option_help(text)
    for s in params.SPECS.values():
        line = options["--" + s.name.replace("_", "-")]
        assert line.count(params.describe(s.name)) == 1, (s.name, line)
        assert line.count("(default") == 1, line
        if s.unit is not None:
            assert line.count(f"[{s.unit}]") == 1, line
        if s.name != "seed":     # the CLI's seed defaults to one derived from the physics
            assert line.endswith(f"(default {s.default})"), line
    assert text.count(params.SPECS["tau_fraction"].help.split(",")[0]) == 1


@pytest.mark.slow
@pytest.mark.parametrize("cmd", ["solve", "grid"])
def test_theory_cli_help_comes_from_params(cmd):
    text = _run(SCRIPTS / "theory.py", cmd, "--help")
    options = _option_help(text)
    for k in params.GRID_AXES:
        line = options["--" + k.replace("_", "-")]
        assert line.count(params.describe(k)) == 1, line
    assert "sine | triangle" in text and "static" not in text


@pytest.mark.unit
def test_theory_uses_the_params_drives_axes_and_defaults():
    from granular import theory
    assert theory.DRIVES == ("sine", "triangle")          # the box's drives, static rejected
    assert set(theory.DRIVES) < set(params.DRIVES)
    assert theory.GRID_PARAMS == params.GRID_AXES and theory.G_DEFAULT == params.Physics().g
    with pytest.raises(params.ParameterError, match="drive"):
        theory.validate(N=10, r_p=1e-3, L=2e-2, e_p=0.9, e_w=1.0, drive="static", a=0.0, f=1.0)
    ds = theory.theory_grid(e_p=[0.9], psi_model="unity")  # every other parameter at Physics' default
    ref = theory.solve(**{k: getattr(params.Physics(), k) for k in params.GRID_AXES}, psi_model="unity")
    assert float(ds["theta"].squeeze()) == ref.theta
    for k in params.GRID_AXES:
        if k in ds.variables:
            assert ds[k].attrs["units"] == (params.SPECS[k].unit or "1")
            assert ds[k].attrs["long_name"].startswith(params.SPECS[k].help)


@pytest.mark.unit
def test_netcdf_units_of_parameters_come_from_params():
    """A scene file's parameter variables (run-file attributes) carry the params' units."""
    import xarray as xr
    from granular import scenes, summary, workflow
    attrs = {**params.Physics().as_dict(), **dataclasses.asdict(params.RunControl()),
             **dataclasses.asdict(params.Diagnostics()),
             "cpu_time_s": 1.0, "n_collisions": 3}
    runs = [xr.Dataset({"theta": xr.DataArray(0.5), "theta_err": xr.DataArray(0.01)}, attrs=dict(attrs, N=n))
            for n in (10, 20)]
    out = scenes.combine(runs, [{"N": 10}, {"N": 20}], ["N"])
    for k, s in params.SPECS.items():
        if s.unit is not None:
            assert out[k].attrs["units"] == s.unit, k
    for k in ("profiles", "hist", "budget"):               # flags have no unit: counted as "1"
        assert out[k].attrs["units"] == "1"
    assert summary.PHYS == params.GRID_AXES
    assert all(summary.COLUMNS_UNITS[k] == params.UNITS.get(k, "") for k in params.GRID_AXES)
    assert workflow.GRID_AXES == params.GRID_AXES and workflow.PHYSICS_FIELDS == params.PHYSICS_NAMES
    assert workflow.CONTROL_FIELDS == params.CONTROL_NAMES and workflow.DIAGNOSTICS_FIELDS == params.DIAGNOSTICS_NAMES


@pytest.mark.unit
def test_schema_describes_each_parameter_as_params_does():
    """The config schema's physics/control/diagnostics descriptions (and any default) are params'.
    After changing a field in params.py, write ``description: "<params.help_text(name)>"``."""
    defs = yaml.safe_load(SCHEMA.read_text())["$defs"]
    for section, cls in params.SECTIONS.items():
        props = defs[section]["properties"]
        for name, prop in props.items():
            assert prop.get("description") == params.help_text(name), (section, name, params.help_text(name))
            if "default" in prop:
                assert prop["default"] == params.SPECS[name].default, (section, name)
        names = [s.name for s in params.spec(cls) if not (section == "control" and s.name == "seed")]
        assert list(props) == names, section                 # same fields, same order
    assert tuple(defs["axes"]["properties"]) == params.GRID_AXES


def _code_strings():
    """(file, string literals) of every module under scripts/ but params.py (comments do not count)."""
    import io
    import tokenize
    for p in sorted(SCRIPTS.rglob("*.py")):
        if p.name == "params.py" or "__pycache__" in p.parts:
            continue
        toks = tokenize.generate_tokens(io.StringIO(p.read_text()).readline)
        kinds = {tokenize.STRING} | ({tokenize.FSTRING_MIDDLE} if hasattr(tokenize, "FSTRING_MIDDLE") else set())
        yield p.relative_to(ROOT), "\n".join(t.string for t in toks if t.type in kinds)


@pytest.mark.unit
def test_no_module_restates_a_parameter_help():
    """A parameter's help text is written in params.py only (searched in every string literal)."""
    helps = {s.name: s.help for s in params.SPECS.values() if len(s.help) > 12}   # short ones are common words
    hits = [(p, k) for p, text in _code_strings() for k, h in helps.items() if h in text]
    assert not hits, hits


@pytest.mark.unit
def test_no_module_restates_a_parameter_unit_table():
    """No dict literal outside params.py maps parameter names to their units, e.g. {"r_p": "m", ...}."""
    dimensional = {k: u for k, u in params.UNITS.items() if u != "1"}
    pat = re.compile(r"""["'](%s)["']\s*:\s*\(?\s*["']([^"']+)["']""" % "|".join(map(re.escape, dimensional)))
    hits = [(p.relative_to(ROOT), m.group(0)) for p in sorted(SCRIPTS.rglob("*.py")) if p.name != "params.py"
            for m in pat.finditer(p.read_text()) if m.group(2) == dimensional[m.group(1)]]
    assert not hits, hits
