"""Physical parameters, run control and diagnostics of one simulation, with all input validation.

Every check lives here, so the engine, the CLI, the theory and the workflow all reject bad input
the same way: a :class:`ParameterError` that names the offending parameter.

Units are SI with m = k = 1 (T in m^2/s^2). Each field carries its unit and help (:func:`par`):
the CLI help, the netCDF units, the grid axes and the config schema's descriptions derive from them
(:data:`SPECS`, :data:`UNITS`, :data:`GRID_AXES`, :func:`describe`).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field

DRIVES = ("sine", "triangle", "static")
BOUNDARIES = ("box", "periodic")


def par(default, unit, help):
    """A dataclass field with its unit (UDUNITS text as written to netCDF; None for a label or a
    flag, which has none) and its one-line help: the only place either is written."""
    return field(default=default, metadata={"unit": unit, "help": help})



class ParameterError(ValueError):
    """An invalid parameter. ``name`` is the parameter's name as used in config and CLI."""

    def __init__(self, name: str, message: str):
        self.name = name
        super().__init__(f"invalid parameter '{name}': {message}")


def _number(name, value, *, integer=False):
    """Return ``value`` as a float (or int), or raise ParameterError naming ``name``."""
    if isinstance(value, bool) or value is None:
        raise ParameterError(name, f"expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ParameterError(name, f"must be finite, got {value!r}")
    if integer:
        if x != int(x):
            raise ParameterError(name, f"expected an integer, got {value!r}")
        return int(x)
    return x


@dataclass(frozen=True)
class Physics:
    """The physical system (paper's notation). Frozen: a run is a function of these values."""

    N: int = par(50, "1", "number of particles")
    r_p: float = par(1.18e-3, "m", "particle radius")
    L: float = par(2.265e-2, "m", "side length of the square container bottom")
    e_p: float = par(0.9, "1", "particle-particle normal restitution coefficient")
    e_w: float = par(1.0, "1", "particle-side-wall normal restitution coefficient")
    drive: str = par("sine", None, "plate motion")
    f: float = par(72.648, "Hz", "drive frequency")
    a: float = par(1.0e-3, "m", "drive amplitude")
    g: float = par(9.81, "m s-2", "gravitational acceleration")
    boundary: str = par("box", None, "box: plate, side walls, open top; periodic: cube of side L, no gravity")

    def __post_init__(self):
        for k in ("r_p", "L", "e_p", "e_w", "f", "a", "g"):
            object.__setattr__(self, k, _number(k, getattr(self, k)))
        object.__setattr__(self, "N", _number("N", self.N, integer=True))
        if self.drive not in DRIVES:
            raise ParameterError("drive", f"unknown drive {self.drive!r}; choose one of {DRIVES}")
        if self.boundary not in BOUNDARIES:
            raise ParameterError("boundary", f"unknown boundary {self.boundary!r}; choose one of {BOUNDARIES}")
        if self.N < 1:
            raise ParameterError("N", f"need at least one sphere, got {self.N}")
        if self.r_p <= 0:
            raise ParameterError("r_p", f"radius must be > 0, got {self.r_p}")
        if self.L <= 0:
            raise ParameterError("L", f"box side must be > 0, got {self.L}")
        if not 2 * self.r_p < self.L:
            raise ParameterError("r_p", f"radius {self.r_p} m too large for box side L = {self.L} m (need r_p < L/2)")
        for k in ("e_p", "e_w"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ParameterError(k, f"restitution must lie in [0, 1], got {getattr(self, k)}")
        if self.a < 0:
            raise ParameterError("a", f"amplitude must be >= 0, got {self.a}")
        if self.g < 0:
            raise ParameterError("g", f"gravity must be >= 0, got {self.g}")
        if self.boundary == "box":
            if self.g <= 0:
                raise ParameterError("g", "the open-top box needs g > 0, or particles leave for ever")
            if self.drive == "static" and self.a != 0:
                raise ParameterError("a", f"drive 'static' needs a = 0, got {self.a}")
            if self.drive != "static" and self.a > 0 and self.f <= 0:
                raise ParameterError("f", f"a driven plate needs f > 0, got {self.f}")
        else:
            if self.g != 0:
                raise ParameterError("g", "the periodic box has no gravity: set g = 0")
            if self.drive != "static" or self.a != 0:
                raise ParameterError("drive", "the periodic box has no plate: use drive='static', a=0")
            if lattice_sites(self.N, self.L, self.r_p, periodic=True) < self.N:
                raise ParameterError("N", f"{self.N} spheres of radius {self.r_p} m do not fit in a periodic "
                                          f"cube of side {self.L} m (solid fraction {self.solid_fraction:.3f})")

    @property
    def omega(self) -> float:
        return 2.0 * math.pi * self.f

    @property
    def Gamma(self) -> float:
        """Dimensionless peak plate acceleration a w^2 / g (inf if g = 0)."""
        if self.drive == "static" or self.a == 0:
            return 0.0
        if self.drive == "triangle":  # piecewise linear: no finite acceleration
            return math.inf
        return self.a * self.omega ** 2 / self.g if self.g > 0 else math.inf

    @property
    def solid_fraction(self) -> float:
        """N v_sphere / L^3 (meaningful for the periodic cube)."""
        return self.N * (4.0 / 3.0) * math.pi * self.r_p ** 3 / self.L ** 3

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def lattice_sites(N: int, L: float, r_p: float, periodic: bool) -> int:
    """Number of simple-cubic lattice sites with spacing > 2 r_p that fit in one layer (box) or the cube."""
    d = 2.0 * r_p * (1.0 + 1e-6)
    if periodic:
        n = int(math.floor(L / d))
        return n ** 3
    n = int(math.floor((L - 2.0 * r_p) / d)) + 1
    return n * n  # per layer; the column is unbounded


@dataclass(frozen=True)
class Diagnostics:
    """What a run measures. A diagnostic that is off costs nothing in the event loop."""

    profiles: bool = par(True, None, "measure n(z), T_i(z), T_i_down(z)")
    dz: float = par(0.5e-3, "m", "profile bin width")
    z_min: float = par(0.0, "m", "profile bottom (particle centres)")
    z_max: float = par(3.0e-2, "m", "profile top (particle centres)")
    hist: bool = par(False, None, "velocity histograms in a layer")
    hist_z_lo: float = par(0.0, "m", "histogram layer bottom")
    hist_z_hi: float = par(5.0e-3, "m", "histogram layer top")
    hist_v_max: float = par(1.0, "m s-1", "histogram velocity range: -hist_v_max .. hist_v_max")
    hist_bins: int = par(100, "1", "histogram bins")
    budget: bool = par(True, None, "energy fluxes Q_in, Q_pp, Q_w, Q_z from the events")

    def __post_init__(self):
        for k in ("dz", "z_min", "z_max", "hist_z_lo", "hist_z_hi", "hist_v_max"):
            object.__setattr__(self, k, _number(k, getattr(self, k)))
        object.__setattr__(self, "hist_bins", _number("hist_bins", self.hist_bins, integer=True))
        for k in ("profiles", "hist", "budget"):
            if not isinstance(getattr(self, k), bool):
                raise ParameterError(k, f"expected true/false, got {getattr(self, k)!r}")
        if self.dz <= 0:
            raise ParameterError("dz", f"bin width must be > 0, got {self.dz}")
        if not self.z_max > self.z_min:
            raise ParameterError("z_max", f"need z_max > z_min, got {self.z_max} <= {self.z_min}")
        if (self.z_max - self.z_min) / self.dz > 100000:
            raise ParameterError("dz", "more than 1e5 profile bins")
        if not self.hist_z_hi > self.hist_z_lo:
            raise ParameterError("hist_z_hi", "need hist_z_hi > hist_z_lo")
        if self.hist_v_max <= 0:
            raise ParameterError("hist_v_max", "must be > 0")
        if not 1 <= self.hist_bins <= 100000:
            raise ParameterError("hist_bins", f"must be in [1, 1e5], got {self.hist_bins}")

    @property
    def n_zbins(self) -> int:
        return max(1, int(round((self.z_max - self.z_min) / self.dz)))


@dataclass(frozen=True)
class RunControl:
    """How long a run lasts and how it samples. Times are simulated seconds unless named cpu."""

    t_warmup: float = par(20.0, "s", "discarded before sampling")
    t_sample: float = par(200.0, "s", "maximum sampling time (the simulated-time budget)")
    dt_sample: float = par(1.0e-3, "s", "interval between state samples; with tau_fraction > 0 the finest")
    tau_fraction: float = par(0.0, "1", "> 0: sample every tau_fraction x the shortest correlation time of theta, T_xy and T_z measured in "
                              "the warm-up, within dt_sample .. t_sample / 4096 (profiles and histograms: ticks in between, "
                              "at most tau_fraction x a particle's time between collisions apart); 0: every dt_sample")
    target_rel_err: float = par(0.0, "1", "stop once theta's relative error is below this (0 = off)")
    max_cpu_s: float = par(0.0, "s", "CPU budget of the event loop (0 = none)")
    min_t_sample: float = par(0.0, "s", "never stop on target before this much sampling")
    t_c: float = par(1.0e-7, "s", "TC collapse guard: a collision within t_c of a particle's previous "
                     "collision is elastic (0 = off)")
    v_stick: float = par(1.0e-6, "m s-1", "sticking guard: minimum separation speed after a plate collision "
                         "(0 = off)")
    T0: float = par(0.0, "m2 s-2", "initial temperature (0 = automatic)")
    cell_width: float = par(0.0, "m", "cell-list cell width (0 = automatic, and a one-column box's layers are re-cut "
                            "after the warm-up; >= 2 r_p is enforced)")
    seed: int = par(0, "1", "random seed")
    progress_s: float = par(30.0, "s", "wall-clock seconds between progress lines (0 = silent)")

    def __post_init__(self):
        for k in ("t_warmup", "t_sample", "dt_sample", "tau_fraction", "target_rel_err", "max_cpu_s",
                  "min_t_sample", "t_c", "v_stick", "T0", "cell_width", "progress_s"):
            object.__setattr__(self, k, _number(k, getattr(self, k)))
        object.__setattr__(self, "seed", _number("seed", self.seed, integer=True))
        for k in ("t_warmup", "target_rel_err", "max_cpu_s", "min_t_sample", "t_c", "v_stick", "T0",
                  "cell_width", "progress_s"):
            if getattr(self, k) < 0:
                raise ParameterError(k, f"must be >= 0, got {getattr(self, k)}")
        if self.t_sample <= 0:
            raise ParameterError("t_sample", f"must be > 0, got {self.t_sample}")
        if self.dt_sample <= 0:
            raise ParameterError("dt_sample", f"must be > 0, got {self.dt_sample}")
        if self.t_sample / self.dt_sample > 5e7:
            raise ParameterError("dt_sample", "more than 5e7 samples; increase dt_sample")
        if self.seed < 0:
            raise ParameterError("seed", "must be >= 0")
        if not 0 <= self.tau_fraction <= 1:
            raise ParameterError("tau_fraction", f"must lie in [0, 1], got {self.tau_fraction}")


def derive_seed(physics: Physics) -> int:
    """A seed derived from the physical parameters only, so a run is reproducible on its own."""
    key = json.dumps(physics.as_dict(), sort_keys=True)
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")


def build(physics: dict | None = None, control: dict | None = None, diagnostics: dict | None = None):
    """Make (Physics, RunControl, Diagnostics) from plain dicts, rejecting unknown keys by name."""
    out = []
    for cls, d in ((Physics, physics), (RunControl, control), (Diagnostics, diagnostics)):
        d = dict(d or {})
        names = {f.name for f in dataclasses.fields(cls)}
        for k in d:
            if k not in names:
                raise ParameterError(k, f"unknown parameter for {cls.__name__}; known: {sorted(names)}")
        out.append(cls(**d))
    return tuple(out)


# --------------------------------------------------------------------------- the parameters' one home
# Everything below is derived from the fields above; other modules read these, never restate them.
@dataclass(frozen=True)
class Spec:
    """One parameter: its name, default, unit (None: no unit) and help."""

    name: str
    default: object
    unit: str | None
    help: str
    section: str


SECTIONS = {"physics": Physics, "control": RunControl, "diagnostics": Diagnostics}


def spec(cls) -> tuple:
    """The :class:`Spec` of every field of ``cls`` (Physics, RunControl or Diagnostics), in order."""
    section = next(k for k, c in SECTIONS.items() if c is cls)
    return tuple(Spec(f.name, f.default, f.metadata["unit"], f.metadata["help"], section)
                 for f in dataclasses.fields(cls))


SPECS = {s.name: s for cls in SECTIONS.values() for s in spec(cls)}
PHYSICS_NAMES = tuple(s.name for s in spec(Physics))
CONTROL_NAMES = tuple(s.name for s in spec(RunControl))
DIAGNOSTICS_NAMES = tuple(s.name for s in spec(Diagnostics))
UNITS = {k: s.unit for k, s in SPECS.items() if s.unit is not None}
# the grid / theory axes: every physical parameter but the boundary (the model is of the box only)
GRID_AXES = tuple(k for k in PHYSICS_NAMES if k != "boundary")


def describe(name: str) -> str:
    """``help [unit]`` of a parameter."""
    s = SPECS[name]
    return s.help + (f" [{s.unit}]" if s.unit is not None else "")


def help_text(name: str) -> str:
    """``help [unit] (default ...)``: the CLI help of simulate.py and the config schema's description."""
    return f"{describe(name)} (default {SPECS[name].default})"
