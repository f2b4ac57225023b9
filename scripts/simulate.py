"""Run one event-driven MD simulation and write one netCDF file.

From the command line (SI units throughout; m = k = 1, so T is in m^2/s^2):

    python scripts/simulate.py --N 50 --r-p 1.18e-3 --L 2.265e-2 --e-p 0.9 --e-w 1 \
        --drive sine --f 72.648 --a 1e-3 --t-warmup 20 --t-sample 100 --out run.nc

Rule ``simulate`` (``rule_main``): ``snakemake.params.physics``, ``.control`` and ``.diagnostics``
are plain dicts of the fields of granular.params.Physics, RunControl and Diagnostics; the output
is ``snakemake.output[0]`` and progress goes to ``snakemake.log[0]``.
"""

import time

_CPU0, _WALL0 = time.process_time(), time.time()   # first: what came before is the job's start-up

import argparse  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402

from _helpers import log_to, one_thread, run, without_numba_blas  # noqa: E402

one_thread()                                        # before numpy: a job uses one core
without_numba_blas()                                # no scipy in this job
from granular.io import write_netcdf  # noqa: E402
from granular.params import (BOUNDARIES, DRIVES, Diagnostics, ParameterError, Physics, RunControl,  # noqa: E402
                             build, derive_seed, describe, help_text, spec)


def process_age_s() -> float:
    """Seconds since this process started (Linux /proc; nan elsewhere)."""
    try:
        with open("/proc/self/stat") as fh:
            start_ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            up = float(fh.read().split()[0])
        return up - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


class OutputError(OSError):
    """The output (or log) location cannot be written."""


def check_writable(path: str, what: str) -> None:
    """Create ``path``'s folder and make sure a file can be written there, before any work."""
    import tempfile
    folder = os.path.dirname(os.path.abspath(path))
    try:
        if os.path.isdir(path):
            raise IsADirectoryError(0, f"{path} is a directory")
        parent = folder
        while not os.path.exists(parent):
            parent = os.path.dirname(parent)
        if not os.path.isdir(parent):
            raise NotADirectoryError(0, f"{parent} is not a folder")
        os.makedirs(folder, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as e:
        raise OutputError(f"cannot write the {what} {path}: {e.strerror or e}") from None


def prepare(physics: dict, control: dict, diagnostics: dict, out: str, log_file=None):
    """Validate and check the output (and log) location, before any work: (Physics, RunControl,
    Diagnostics)."""
    ph, ctrl, diag = build(physics, control, diagnostics)
    check_writable(out, "output file")
    if log_file:
        check_writable(log_file, "log file")
    return ph, ctrl, diag


def simulate_to(ph, ctrl, diag, out: str, log) -> None:
    """Simulate and write atomically; nothing is written if anything fails."""
    c0 = time.process_time()
    from granular.run import simulate
    c_imports = time.process_time() - c0
    log(f"simulate: {ph}\n  {ctrl}\n  {diag}\n  -> {out}")
    ds = simulate(ph, ctrl, diag, log=log, frame=True)      # written by netCDF4 alone: no xarray here
    ds.attrs.update(cost_startup_cpu_s=float(_CPU0), cost_startup_wall_s=float(process_age_s() - (time.time() - _WALL0)),
                    cost_imports_cpu_s=float(c_imports))
    write_netcdf(ds, out, cost_attr="cost_write_cpu_s")
    a = ds.attrs
    log(f"done: theta = {float(ds['theta']):.5f} +- {float(ds['theta_err']):.2e}, {a['n_collisions']} collisions "
        f"in {a['cpu_time_s']:.2f} CPU s ({a['n_collisions'] / max(a['cpu_time_s'], 1e-9):.3g}/s), "
        f"stop: {a['stop_reason']}, steady: {bool(a['steady_state'])}")


def _add_fields(p: argparse.ArgumentParser, cls, group: str):
    """One option per field of ``cls``; name, unit, help and default come from granular.params."""
    g = p.add_argument_group(group)
    for s in spec(cls):
        flag = "--" + s.name.replace("_", "-")
        # the CLI derives the seed from the physics when none is given (see main)
        text = (f"{describe(s.name)} (default derived from the physical parameters)" if s.name == "seed"
                else help_text(s.name))
        kw = {"dest": f"{group}.{s.name}", "default": None, "metavar": s.name.upper(),
              "help": text.replace("%", "%%")}
        if isinstance(s.default, bool):
            kw["type"] = lambda v: v.lower() in ("1", "true", "yes", "on")
            kw["metavar"] = "{true,false}"
        elif s.name == "drive":
            kw["choices"], kw["metavar"] = list(DRIVES), None
        elif s.name == "boundary":
            kw["choices"], kw["metavar"] = list(BOUNDARIES), None
        else:
            kw["type"] = str          # validated (and named in errors) by granular.params
        g.add_argument(flag, **kw)


def join_negative_values(argv):
    """argparse takes a value such as '-1e-3' for an option (only '-1' and '-0.5' look like numbers
    to it): glue a number that follows an option to it ('--a', '-1e-3' -> '--a=-1e-3'), so that
    the value reaches the validation, which names the parameter."""
    out = []
    for tok in argv:
        try:
            float(tok)
            number = tok.startswith("-")
        except ValueError:
            number = False
        if number and out and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv=None) -> int:
    argv = join_negative_values(sys.argv[1:] if argv is None else list(argv))
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    _add_fields(p, Physics, "physics")
    _add_fields(p, RunControl, "control")
    _add_fields(p, Diagnostics, "diagnostics")
    p.add_argument("--out", required=True, help="output netCDF file")
    p.add_argument("--log", default=None, help="append progress to this file (default: stderr)")
    args = vars(p.parse_args(argv))
    groups = {"physics": {}, "control": {}, "diagnostics": {}}
    for k, v in args.items():
        if "." in k and v is not None:
            g, name = k.split(".", 1)
            groups[g][name] = v
    try:
        if "seed" not in groups["control"]:
            groups["control"]["seed"] = derive_seed(Physics(**groups["physics"]))
        ph, ctrl, diag = prepare(groups["physics"], groups["control"], groups["diagnostics"], args["out"], args["log"])
        with log_to(args["log"]) as log:
            simulate_to(ph, ctrl, diag, args["out"], log)
    except (ParameterError, OutputError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: nothing written", file=sys.stderr)
        return 130
    return 0


def rule_main(snakemake, log) -> None:
    p, out = snakemake.params, str(snakemake.output[0])
    simulate_to(*prepare(dict(p.physics), dict(p.control), dict(p.diagnostics), out), out, log)


if __name__ == "__main__":
    run(rule_main, "simulate", cli=main, collect=False)    # its work makes numpy arrays, few Python objects
