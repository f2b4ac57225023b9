"""Physical parameters, run control and diagnostics of one simulation, with all input validation.

Every check lives here, so the engine, the CLI, the theory and the workflow all reject bad input
the same way: a :class:`ParameterError` that names the offending parameter.

Units are SI with m = k = 1 (T in m^2/s^2).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field

DRIVES = ("sine", "triangle", "static")
BOUNDARIES = ("box", "periodic")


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

    N: int = 50                 # number of spheres
    r_p: float = 1.18e-3        # sphere radius [m]
    L: float = 2.265e-2         # side of the square bottom (or of the periodic cube) [m]
    e_p: float = 0.9            # particle-particle normal restitution
    e_w: float = 1.0            # particle-side-wall normal restitution
    drive: str = "sine"         # plate motion: sine | triangle | static
    f: float = 72.648           # drive frequency [Hz]
    a: float = 1.0e-3           # drive amplitude [m]
    g: float = 9.81             # gravity [m/s^2]
    boundary: str = "box"       # box (plate + side walls, open top) | periodic (cube, no gravity)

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

    profiles: bool = True       # n(z), T_i(z), T_i_down(z)
    dz: float = 0.5e-3          # profile bin width [m]
    z_min: float = 0.0          # profile range [m] (particle centres)
    z_max: float = 3.0e-2
    hist: bool = False          # velocity histograms in a layer
    hist_z_lo: float = 0.0      # layer [m]
    hist_z_hi: float = 5.0e-3
    hist_v_max: float = 1.0     # histogram range [-v_max, v_max] [m/s]
    hist_bins: int = 100
    budget: bool = True         # energy fluxes Q_in, Q_pp, Q_w, Q_z from the events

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
            raise ParameterError("hist_z_hi", f"need hist_z_hi > hist_z_lo")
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

    t_warmup: float = 20.0        # discarded before sampling [s]
    t_sample: float = 200.0       # maximum sampling time [s] (the simulated-time budget)
    dt_sample: float = 1.0e-3     # interval between state samples [s]; with tau_fraction > 0 the finest
    tau_fraction: float = 0.0     # > 0: sample every tau_fraction x the correlation time measured in the
                                  # warm-up (within dt_sample .. t_sample / 4096); 0 = every dt_sample
    target_rel_err: float = 0.0   # stop once theta's relative error is below this (0 = off)
    max_cpu_s: float = 0.0        # CPU budget of the event loop [s] (0 = none)
    min_t_sample: float = 0.0     # never stop on target before this much sampling [s]
    t_c: float = 1.0e-7           # TC collapse guard: a collision within t_c of a particle's
                                  # previous collision is elastic [s] (0 = off)
    v_stick: float = 1.0e-6       # sticking guard: minimum separation speed after a plate
                                  # collision [m/s] (0 = off)
    T0: float = 0.0               # initial temperature [m^2/s^2] (0 = automatic)
    cell_width: float = 0.0       # cell-list cell width [m] (0 = automatic; >= 2 r_p is enforced)
    seed: int = 0
    progress_s: float = 30.0      # wall-clock seconds between progress lines (0 = silent)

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
