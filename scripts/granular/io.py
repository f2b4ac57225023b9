"""netCDF output: CF-style attributes, provenance, atomic writes.

A run file (``results/runs/<drive>/<point>.nc``) written by :func:`granular.run.run` holds

* coordinate ``z`` [m] (profile bin centres) when profiles were requested, with
  ``n`` [m-3], ``T_x``, ``T_y``, ``T_z``, ``T_x_down``, ``T_y_down``, ``T_z_down`` [m2 s-2],
  each with ``<name>_err`` (batch-means standard error);
* coordinate ``v`` [m s-1] with ``hist_v_x``, ``hist_v_y``, ``hist_v_z`` [s m-1] (probability
  densities in the layer ``hist_z_lo <= z < hist_z_hi``) when histograms were requested;
* scalars ``theta``, ``T_xy_mean``, ``T_z_mean``, ``T_x_mean``, ``T_y_mean`` and, with the budget,
  ``Q_in``, ``Q_pp``, ``Q_w``, ``Q_z``, ``dEdt`` [W] (m = 1 kg), each with ``<name>_err``;
* the error trace ``trace_sim_time`` [s], ``trace_cpu_time`` [s], ``trace_theta_rel_err`` over ``trace``;
* attributes: every physical, run-control and diagnostics parameter under its own name, the counts
  (``n_collisions``, ``n_collisions_pp``, ``n_collisions_wall``, ``n_collisions_plate``, ``n_events``,
  ``n_guard``), ``sim_time_s``, ``wall_time_s``, ``cpu_time_s``, ``stop_reason``, the steady-state
  evidence and provenance (``git_commit``, ``code_version``, package versions, ``created``, and
  ``slurm_job_id`` when the run was a SLURM job).
"""
from __future__ import annotations

import datetime as _dt
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

# units and long names, one home for every variable name that the project writes
VARIABLES = {
    "z": ("m", "height of particle centre above the plate's mean position"),
    "v": ("m s-1", "velocity component (histogram bin centre)"),
    "n": ("m-3", "number density"),
    "T_x": ("m2 s-2", "temperature component <v_x^2> (m = k = 1)"),
    "T_y": ("m2 s-2", "temperature component <v_y^2> (m = k = 1)"),
    "T_z": ("m2 s-2", "temperature component <v_z^2> (m = k = 1)"),
    "T_x_down": ("m2 s-2", "<v_x^2> of particles with v_z < 0"),
    "T_y_down": ("m2 s-2", "<v_y^2> of particles with v_z < 0"),
    "T_z_down": ("m2 s-2", "<v_z^2> of particles with v_z < 0"),
    "hist_v_x": ("s m-1", "probability density of v_x in the histogram layer"),
    "hist_v_y": ("s m-1", "probability density of v_y in the histogram layer"),
    "hist_v_z": ("s m-1", "probability density of v_z in the histogram layer"),
    "theta": ("1", "temperature ratio T_xy / T_z"),
    "T_x_mean": ("m2 s-2", "bulk <v_x^2> over all particles"),
    "T_y_mean": ("m2 s-2", "bulk <v_y^2> over all particles"),
    "T_xy_mean": ("m2 s-2", "bulk horizontal temperature (T_x + T_y) / 2"),
    "T_z_mean": ("m2 s-2", "bulk vertical temperature <v_z^2>"),
    "Q_in": ("W", "energy input rate at the vibrating plate (m = 1 kg)"),
    "Q_pp": ("W", "energy dissipation rate in particle-particle collisions"),
    "Q_w": ("W", "energy dissipation rate at the side walls"),
    "Q_z": ("W", "net vertical kinetic energy lost in particle-particle collisions, eq. (7)"),
    "dEdt": ("W", "rate of change of total (kinetic + potential) energy over the sample"),
    "nu_plate": ("s-1", "rate of particle collisions with the vibrating plate (whole system)"),
    "dE_plate": ("J", "mean kinetic energy gained per plate collision (m = 1 kg)"),
    "dp_plate": ("kg m s-1", "mean vertical momentum m (v_z' - v_z) given per plate collision (m = 1 kg)"),
    "nu_wall": ("s-1", "rate of particle collisions with the side walls (whole system)"),
    "dE_wall": ("J", "mean kinetic energy lost per side-wall collision (m = 1 kg)"),
    "nu_pp": ("s-1", "rate of particle-particle collisions (whole system: pairs per unit time)"),
    "plate_snap_max": ("m", "run attribute: signed plate gap z - r_p - z_plate of largest magnitude at a "
                       "plate event, warm-up and sampling (round-off if contact times are right)"),
    "n_plate_search_cap": ("1", "run attribute: sine-plate searches stopped by their iteration cap, warm-up "
                           "and sampling (each a missed contact time; should be 0)"),
    "trace_sim_time": ("s", "simulated sampling time at the trace point"),
    "trace_cpu_time": ("s", "CPU time of the event loop at the trace point"),
    "trace_theta_rel_err": ("1", "running relative standard error of theta"),
    "trace_theta": ("1", "running estimate of theta"),
    "trace_theta_plateau": ("1", "1 if the running error had a blocking plateau (a target may stop the run)"),
}


class Variable:
    """Dimensions, data and attributes of one variable of a :class:`Frame` (as xarray.Variable's)."""

    def __init__(self, dims, data):
        self.dims = (dims,) if isinstance(dims, str) else tuple(dims)
        self.data = np.asarray(data)
        if self.data.ndim != len(self.dims):
            raise ValueError(f"{len(self.dims)} dimension(s) {self.dims} for data of shape {self.data.shape}")
        self.attrs = {}

    def __float__(self):
        return float(self.data)


class Frame:
    """A run's results before xarray: variables (set as ``frame[name] = (dims, data)``), coordinates
    and global attributes, the few Dataset operations granular.run needs. It writes its netCDF file
    with netCDF4 alone, so a simulate job never imports xarray and pandas (about 0.25 CPU s);
    ``to_xarray()`` is the Dataset that ``xarray.open_dataset`` reads back from that file."""

    def __init__(self, scalars: dict | None = None):
        self.variables: dict[str, Variable] = {}
        self.attrs: dict = {}
        for k, v in (scalars or {}).items():
            self[k] = ((), v)

    def __setitem__(self, name, value):
        dims, data = value
        var = Variable(dims, data)
        sizes = self.dims()
        for d, n in zip(var.dims, var.data.shape):
            if sizes.get(d, n) != n:
                raise ValueError(f"{name}: dimension {d} has size {sizes[d]}, not {n}")
        self.variables[name] = var

    def __getitem__(self, name) -> Variable:
        return self.variables[name]

    def assign_coords(self, **coords):
        for k, v in coords.items():
            self[k] = (k, v)
        return self

    def dims(self) -> dict:
        """Each dimension's size (__setitem__ keeps them consistent)."""
        return {d: n for v in self.variables.values() for d, n in zip(v.dims, v.data.shape)}

    def to_xarray(self):
        import xarray as xr
        coords = {k: (v.dims, v.data, v.attrs) for k, v in self.variables.items() if v.dims == (k,)}
        data = {k: (v.dims, v.data, v.attrs) for k, v in self.variables.items() if v.dims != (k,)}
        return xr.Dataset(data, coords=coords, attrs=dict(self.attrs))

    def to_netcdf(self, path) -> None:
        """netCDF-4 file as xarray writes one: floats with _FillValue NaN, other types without."""
        import netCDF4
        with netCDF4.Dataset(path, "w", format="NETCDF4") as nc:
            for d, n in self.dims().items():
                nc.createDimension(d, n)
            for k, v in self.variables.items():
                fill = np.nan if v.data.dtype.kind == "f" else None
                var = nc.createVariable(k, v.data.dtype, v.dims, fill_value=fill)
                for a, x in v.attrs.items():
                    var.setncattr(a, x)
                if v.data.ndim == 0:
                    var.assignValue(v.data)
                elif v.data.size:
                    var[:] = v.data
            for a, x in self.attrs.items():
                nc.setncattr(a, x)


def annotate(ds):
    """Attach ``units`` and ``long_name`` to every known variable (and ``_err`` twins)."""
    for name in list(ds.variables):
        base = name[:-4] if name.endswith("_err") and name not in VARIABLES else name
        if base in VARIABLES:
            units, long_name = VARIABLES[base]
            ds[name].attrs.setdefault("units", units)
            ds[name].attrs.setdefault("long_name", long_name + (" (standard error)" if base != name else ""))
    return ds


def git_commit(where: Path | None = None) -> str:
    """HEAD of the repository holding this package (or ``where``), with "-dirty" if tracked files
    differ from it outside paper_figures/, or if git cannot tell; "unknown" without git."""
    try:
        here = Path(where) if where is not None else Path(__file__).resolve().parent
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        commit = out.stdout.strip() or "unknown"
        # the committed outputs (paper_figures/) are rewritten by every run of the workflow: they
        # do not make the code dirty; a failing status (old git, odd environment) counts as dirty
        st = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ":/",
                             ":(top,exclude)paper_figures"], cwd=here, capture_output=True, text=True,
                            timeout=10, env={**os.environ, "GIT_LITERAL_PATHSPECS": "0"})
        dirty = st.returncode != 0 or bool(st.stdout.strip())
        return commit + ("-dirty" if dirty else "")
    except Exception:  # no git, not a repo: provenance says so rather than failing the run
        return "unknown"


def provenance() -> dict:
    from importlib.metadata import version       # (not the packages: importing scipy and xarray
                                                 # would cost a simulate job 0.5 CPU s)
    from . import code_version
    return {
        "git_commit": git_commit(),
        "code_version": code_version(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "version_numpy": np.__version__,
        "version_numba": version("numba"),
        "version_scipy": version("scipy"),
        "version_xarray": version("xarray"),
        "version_netCDF4": version("netCDF4"),
        "Conventions": "CF-1.8",
        # which batch job made the file, when it ran under SLURM (profiles/slurm)
        **({"slurm_job_id": os.environ["SLURM_JOB_ID"]} if os.environ.get("SLURM_JOB_ID") else {}),
    }


def clean_attrs(attrs: dict) -> dict:
    """netCDF attributes must be str/number/array: bools become ints, None becomes ''."""
    out = {}
    for k, v in attrs.items():
        if isinstance(v, (bool, np.bool_)):
            v = int(v)
        elif v is None:
            v = ""
        elif isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = float(v)
        out[k] = v
    return out


def _umask_mode() -> int:
    """The mode a plain ``open(path, "w")`` would give (0o666 less the umask), e.g. 0644."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path, write) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    An interrupted write leaves either the previous file or nothing, never a partial file. The file
    gets the umask's mode (0644 under umask 022), not mkstemp's private 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_netcdf(ds, path, cost_attr=None) -> Path:
    """Write ``ds`` (an xarray.Dataset or a :class:`Frame`; CF-annotated) to ``path`` atomically
    (:func:`atomic_write`). With ``cost_attr``, the CPU seconds the writing took are added to the
    file as that attribute (before the rename)."""
    import time
    ds = annotate(ds)
    ds.attrs = clean_attrs(ds.attrs)

    def write(tmp):
        c0 = time.process_time()
        if isinstance(ds, Frame):
            ds.to_netcdf(tmp)
        else:
            ds.to_netcdf(tmp, engine="netcdf4")
        if cost_attr:
            import netCDF4
            with netCDF4.Dataset(tmp, "a") as nc:
                nc.setncattr(cost_attr, float(time.process_time() - c0))
    return atomic_write(path, write)


def write_text(text: str, path) -> Path:
    """Write a text file atomically (:func:`atomic_write`)."""
    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return atomic_write(path, write)
