"""Workflow planning: config scenes -> grid points -> one run per unique physics point.

Pure Python (no snakemake import), so the Snakefile stays short and every rule of the plan is
unit-testable. The Snakefile calls :func:`plan` once at parse time and looks everything up in the
returned :class:`Plan`.

Terms
-----
scene   a section of ``config.yaml`` (``fig1a``, ``fig3``, ...): base physics, grid axes, the
        diagnostics and the run control it needs, and the theory grid it is compared with.
point   one physics parameter set of a scene's grid (plus the scene's grid coordinates).
run     one simulation, i.e. one unique physics parameter set. Scenes that need the same point
        share the run; its diagnostics and run control are merged to the most demanding of the
        scenes' requests (see :func:`merge_diagnostics`, :func:`merge_control`).
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
import json
from pathlib import Path

from .params import (CONTROL_NAMES, DIAGNOSTICS_NAMES, GRID_AXES, PHYSICS_NAMES, Diagnostics, ParameterError,
                     Physics, RunControl, build, derive_seed)

PHYSICS_FIELDS, CONTROL_FIELDS, DIAGNOSTICS_FIELDS = PHYSICS_NAMES, CONTROL_NAMES, DIAGNOSTICS_NAMES
SIG_DIGITS = 6

class ConfigError(ValueError):
    """The config is inconsistent or a grid point is physically invalid (message names the key)."""


# --------------------------------------------------------------------------- fingerprints
def theory_version() -> str:
    """Fingerprint of the theory module and what it imports (the match_frequency cache's key)."""
    from .fingerprint import fingerprint
    return fingerprint("theory")


# --------------------------------------------------------------------------- canonical numbers
def plain(x):
    """A plain Python value (numpy scalars -> int/float/bool/str), recursively for dicts/lists."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        x = x.item()
    return x


def canon(x):
    """Round a float to SIG_DIGITS significant digits (so the path name is lossless); ints, str kept."""
    x = plain(x)
    if isinstance(x, bool) or isinstance(x, (int, str)) or x is None:
        return x
    x = float(x)
    if not math.isfinite(x):
        return x
    return float(f"{x:.{SIG_DIGITS}g}")


def fmt(x) -> str:
    """Canonical short text of a number: 50, 0.9, 72.648, 1.18e-3, 2.265e-2, 1e-3 (6 significant digits)."""
    x = canon(x)
    if isinstance(x, str):
        return x
    if isinstance(x, int):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) < 0.1 or abs(x) >= 1e5:
        m, e = f"{x:.{SIG_DIGITS - 1}e}".split("e")
        m = m.rstrip("0").rstrip(".")
        return f"{m}e{int(e)}"
    return f"{x:.{SIG_DIGITS}g}"


def canon_physics(physics: dict) -> dict:
    """Complete Physics dict (dataclass defaults filled), floats canonical, N int."""
    p = {**Physics().as_dict(), **plain(physics)}
    out = {k: canon(p[k]) for k in PHYSICS_FIELDS}
    if isinstance(out["N"], float) and out["N"] == int(out["N"]):
        out["N"] = int(out["N"])
    return out


def run_family(physics: dict) -> str:
    return physics["drive"] if physics["boundary"] == "box" else f"{physics['drive']}-{physics['boundary']}"


def point_name(physics: dict) -> str:
    """``N50_rp1.18e-3_ep0.9_ew1_f72.648_a1e-3_L2.265e-2_g9.81``: every physical number, losslessly."""
    p = canon_physics(physics)
    return "_".join([f"N{fmt(p['N'])}", f"rp{fmt(p['r_p'])}", f"ep{fmt(p['e_p'])}", f"ew{fmt(p['e_w'])}",
                     f"f{fmt(p['f'])}", f"a{fmt(p['a'])}", f"L{fmt(p['L'])}", f"g{fmt(p['g'])}"])


def run_key(physics: dict) -> str:
    """``<family>/<point>``: the run file's path below ``<results>/runs/`` without ``.nc``."""
    p = canon_physics(physics)
    return f"{run_family(p)}/{point_name(p)}"


# --------------------------------------------------------------------------- grids
def _axis_values(spec):
    """A grid/theory axis: a list, or {linspace|logspace|geomspace: [lo, hi, n]} (n points)."""
    if isinstance(spec, dict):
        (kind, (lo, hi, n)), = spec.items()
        n = int(n)
        if n == 1:
            return [lo]
        if kind == "linspace":
            return [lo + (hi - lo) * i / (n - 1) for i in range(n)]
        if kind in ("logspace", "geomspace"):
            return [lo * (hi / lo) ** (i / (n - 1)) for i in range(n)]
        raise ConfigError(f"unknown axis generator {kind!r}")
    return list(spec)


def _axis(name, spec):
    """Canonical axis values: rounded, unique, sorted (list order in the config is irrelevant)."""
    vals = []
    for v in _axis_values(spec):
        v = canon(v)
        if name == "N":
            v = int(round(v))
        if v not in vals:
            vals.append(v)
    return sorted(vals)


def _canonical_axes(sub: dict) -> dict:
    """Axes in GRID_AXES order, so the YAML key order changes neither dims nor params."""
    unknown = [k for k in sub if k not in GRID_AXES]
    if unknown:
        raise ConfigError(f"unknown grid axis {unknown[0]!r}; choose from {GRID_AXES}")
    return {k: _axis(k, sub[k]) for k in GRID_AXES if k in sub}


def expand_grid(grid) -> list[dict]:
    """All points of a grid: a mapping is a product of its axes; a list of mappings is the union."""
    if grid is None:
        grid = {}
    subgrids = grid if isinstance(grid, list) else [grid]
    points = []
    for sub in subgrids:
        axes = _canonical_axes(sub)
        for combo in itertools.product(*axes.values()):
            pt = dict(zip(axes, combo))
            if pt not in points:
                points.append(pt)
    return points


def grid_dims(grid) -> list[str]:
    subgrids = grid if isinstance(grid, list) else [grid or {}]
    present = {k for sub in subgrids for k in sub}
    return [k for k in GRID_AXES if k in present]


# --------------------------------------------------------------------------- merging shared runs
def merge_diagnostics(requests: list[dict]) -> dict:
    """Union of the diagnostics several scenes request from one run.

    Flags are OR-ed. Numeric settings come from the scenes that switched the diagnostic on: the
    widest profile range (min z_min, max z_max) at the finest bin (min dz); the widest histogram
    velocity range and the most bins. Histogram layers (hist_z_lo/hi) must agree: a different layer
    is a different measurement, not a more demanding one.
    """
    reqs = [Diagnostics(**r) for r in requests]
    out = dataclasses.asdict(reqs[0])
    for flag in ("profiles", "hist", "budget"):
        out[flag] = any(getattr(r, flag) for r in reqs)
    prof = [r for r in reqs if r.profiles]
    if prof:
        out["z_min"] = min(r.z_min for r in prof)
        out["z_max"] = max(r.z_max for r in prof)
        out["dz"] = min(r.dz for r in prof)
    hist = [r for r in reqs if r.hist]
    if hist:
        layers = {(r.hist_z_lo, r.hist_z_hi) for r in hist}
        if len(layers) > 1:
            raise ConfigError(f"scenes sharing a run ask for different histogram layers {sorted(layers)} "
                              "(diagnostics.hist_z_lo/hist_z_hi); use one layer or change a physics value")
        out["hist_z_lo"], out["hist_z_hi"] = layers.pop()
        out["hist_v_max"] = max(r.hist_v_max for r in hist)
        out["hist_bins"] = max(r.hist_bins for r in hist)
    _must_agree(reqs, set(out) - set(_DIAGNOSTICS_MERGED), "diagnostics")
    return out


def merge_control(requests: list[dict]) -> dict:
    """The most demanding run control of several scenes sharing one run.

    Longest t_warmup, t_sample and min_t_sample; finest dt_sample, tau_fraction, t_c and progress_s;
    target_rel_err: 0 (= never stop early) if any scene asks for it, else the smallest;
    max_cpu_s: 0 (= no budget) if any scene asks for it, else the largest. Any other field
    (T0, v_stick, fields added later) must be equal in all the scenes.
    """
    reqs = [RunControl(**r) for r in requests]
    out = dataclasses.asdict(reqs[0])
    for k in ("t_warmup", "t_sample", "min_t_sample"):
        out[k] = max(getattr(r, k) for r in reqs)
    for k in ("dt_sample", "tau_fraction", "t_c", "progress_s"):
        out[k] = min(getattr(r, k) for r in reqs)
    for k, pick in (("target_rel_err", min), ("max_cpu_s", max)):
        vals = [getattr(r, k) for r in reqs]
        out[k] = 0.0 if 0.0 in vals else pick(vals)
    _must_agree(reqs, set(out) - set(_CONTROL_MERGED), "control")
    return out


_CONTROL_MERGED = ("t_warmup", "t_sample", "min_t_sample", "dt_sample", "tau_fraction", "t_c", "progress_s",
                   "target_rel_err", "max_cpu_s", "seed")
_DIAGNOSTICS_MERGED = ("profiles", "hist", "budget", "z_min", "z_max", "dz", "hist_z_lo", "hist_z_hi",
                       "hist_v_max", "hist_bins")


def _must_agree(reqs, keys, section):
    """Settings without a 'most demanding' order (e.g. T0, v_stick) must be equal in all scenes."""
    for k in sorted(keys):
        vals = {getattr(r, k) for r in reqs}
        if len(vals) > 1:
            raise ConfigError(f"scenes sharing a run disagree on {section}.{k} ({sorted(vals)}) and there "
                              f"is no 'most demanding' choice; set it equal (e.g. in defaults.{section})")


# --------------------------------------------------------------------------- the plan
@dataclass
class Run:
    key: str                      # <family>/<point>
    physics: dict
    control: dict                 # merged, with the derived seed
    diagnostics: dict             # merged
    scenes: list = field(default_factory=list)


@dataclass
class Scene:
    name: str
    dims: list                    # grid dims (the aggregate's dimensions)
    points: list                  # [(coords dict, run key)]
    base: dict                    # base physics (canonical)
    theory_grid: dict             # {param: [values]} for granular.theory.theory_grid
    description: str = ""
    theory_models: list = field(default_factory=lambda: ["paper"])   # theory_grid(models=...)
    theory_corrections: list | None = None   # theory_grid(corrections=...): None = all of them
    held_out: bool = False        # from `validity_scenes:` (target `validity`, not part of `all`)


@dataclass
class Plan:
    scenes: dict
    runs: dict

    def scene_runs(self, scene: str) -> list[str]:
        return [key for _, key in self.scenes[scene].points]


def _match_frequency_point(phys: dict, spec: dict, match_frequency) -> float:
    """f for a point so that the predicted T_z equals the reference point's (paper, Fig. 3)."""
    ref_e_p, ref_f = float(spec["ref_e_p"]), float(spec["ref_f"])
    if canon(phys["e_p"]) == canon(ref_e_p):
        return canon(ref_f)
    f = match_frequency(e_p=phys["e_p"], N=phys["N"], r_p=phys["r_p"], L=phys["L"], e_w=phys["e_w"],
                        drive=phys["drive"], a=phys["a"], ref_e_p=ref_e_p, ref_f=ref_f, g=phys["g"])
    digits = int(spec.get("digits", 5))
    return canon(float(f"{float(f):.{digits}g}"))


def _theory_grid(base: dict, grid, theory_spec: dict | None) -> dict:
    """Theory grid of a scene: base values, every MD grid axis's values, then the scene's
    ``theory:`` overrides (e.g. a dense N axis for smooth lines)."""
    lists = {k: [base[k]] for k in GRID_AXES}
    pts = expand_grid(grid)
    for k in grid_dims(grid):
        lists[k] = sorted({pt.get(k, base[k]) for pt in pts})
    for k, spec in (theory_spec or {}).items():
        lists[k] = sorted(_axis(k, spec))
    return plain(lists)


def plan(config: dict, match_frequency=None) -> Plan:
    """Expand every scene of ``config`` into points and merge them into unique runs.

    ``match_frequency`` is ``granular.theory.match_frequency`` (or None: scenes that need it then
    use their reference frequency, so a dry run works before the theory exists). Every point and
    every merged run is checked with :func:`granular.params.build`; a ParameterError becomes a
    ConfigError that names the scene, the point and the parameter.
    """
    defaults = config.get("defaults", {}) or {}
    scenes, requests = {}, {}
    held_out = config.get("validity_scenes") or {}
    both = sorted(set(config.get("scenes") or {}) & set(held_out))
    if both:
        raise ConfigError(f"scene(s) {both} are both under scenes: and validity_scenes:")
    for name, sc in {**(config.get("scenes") or {}), **held_out}.items():
        base_phys = {**(defaults.get("physics") or {}), **(sc.get("physics") or {})}
        control = {**(defaults.get("control") or {}), **(sc.get("control") or {})}
        diagnostics = {**(defaults.get("diagnostics") or {}), **(sc.get("diagnostics") or {})}
        grid = sc.get("grid") or {}
        dims = grid_dims(grid)
        mf = sc.get("match_frequency")
        if mf and "f" in dims:
            raise ConfigError(f"scenes.{name}: 'f' cannot be both a grid axis and set by match_frequency")
        try:
            base = canon_physics(base_phys)
            build(base, control, diagnostics)
        except ParameterError as e:
            raise ConfigError(f"scenes.{name}: {e}") from None
        except TypeError as e:
            raise ConfigError(f"scenes.{name}: {e}") from None
        points = []
        for coords in expand_grid(grid):
            phys = canon_physics({**base, **coords})
            try:
                build(phys, control, diagnostics)
                if mf:
                    phys["f"] = _match_frequency_point(phys, mf, match_frequency) if match_frequency else canon(mf["ref_f"])
                phys = canon_physics(phys)
                build(phys, control, diagnostics)
            except ParameterError as e:
                where = ", ".join(f"{k}={fmt(v)}" for k, v in coords.items()) or "base point"
                raise ConfigError(f"scenes.{name} (grid point {where}): {e}") from None
            full = {k: phys[k] for k in dims}
            if any(plain(full) == c for c, _ in points):
                continue  # e.g. fig3_inset: the base point lies on both sub-grids
            key = run_key(phys)
            points.append((plain(full), key))
            requests.setdefault(key, []).append((name, phys, control, diagnostics))
        scenes[name] = Scene(name=name, dims=dims, points=points, base=plain(base),
                             theory_grid=_theory_grid(base, grid, sc.get("theory")),
                             description=sc.get("description", ""),
                             theory_corrections=list(sc["theory_corrections"]) if sc.get("theory_corrections") else None,
                             held_out=name in held_out,
                             **({"theory_models": list(sc["theory_models"])} if sc.get("theory_models") else {}))
    runs = {}
    for key, reqs in requests.items():
        phys = reqs[0][1]
        try:
            ctl = merge_control([r[2] for r in reqs])
            diag = merge_diagnostics([r[3] for r in reqs])
            ctl["seed"] = derive_seed(Physics(**phys))
            build(phys, ctl, diag)
        except (ParameterError, ConfigError) as e:
            raise ConfigError(f"run {key} (scenes {', '.join(r[0] for r in reqs)}): {e}") from None
        runs[key] = Run(key=key, physics=plain(phys), control=plain(ctl), diagnostics=plain(diag),
                        scenes=sorted({r[0] for r in reqs}))
    return Plan(scenes=scenes, runs=runs)


def schema_error(config: dict, schema_path) -> str:
    """One line for the config's most relevant schema violation, naming the key and where it is."""
    import jsonschema
    import yaml
    schema = yaml.safe_load(Path(schema_path).read_text())
    err = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(schema).iter_errors(config))
    if err is None:
        return "Invalid config (schema)"
    where = ".".join(str(p) for p in err.absolute_path) or "top level"
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
        return f"Invalid config: unknown key {', '.join(map(repr, extra))} at {where}: {err.message}"
    key = str(err.absolute_path[-1]) if err.absolute_path else ""
    return f"Invalid config: {f'key {key!r} ' if key else ''}at {where}: {err.message}"


def missing_scenes_error(fig: str, missing: list, scenes: list):
    """Raised when a figure is asked for whose scenes the config lacks (input function of its rule)."""
    raise ConfigError(f"{fig} needs the scene(s) {', '.join(missing)}, which the config does not define "
                      f"(its scenes: {', '.join(scenes) or 'none'}); add the section(s) under `scenes:`")


def runtime_minutes(control: dict) -> int:
    """A generous wall-clock estimate for the `resources: runtime` of a run."""
    cpu = control.get("max_cpu_s", 0.0)
    return int(math.ceil(cpu / 60.0)) + 10 if cpu > 0 else 240


def cached(fn, path, version: str):
    """Wrap ``fn(**kwargs) -> float`` with a JSON cache on disk, invalidated when ``version`` changes.

    Used for match_frequency at parse time: every snakemake invocation re-reads the config, and the
    root finds would otherwise be repeated each time.
    """
    path = Path(path)
    try:
        store = json.loads(path.read_text())
    except (OSError, ValueError):
        store = {}
    if store.get("version") != version:
        store = {"version": version, "values": {}}

    def wrapper(**kwargs):
        key = json.dumps(plain(kwargs), sort_keys=True)
        if key not in store["values"]:
            store["values"][key] = float(fn(**kwargs))
            from .io import write_text
            write_text(json.dumps(store, indent=1, sort_keys=True), path)
        return store["values"][key]

    return wrapper
