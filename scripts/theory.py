"""CLI of the analytic model (granular.theory); also the script of rule ``theory`` (``rule_main``).

  python scripts/theory.py theta --e-p 0.9 [--json]
  python scripts/theory.py solve --N 50 --r-p 1.18e-3 --L 4.8e-2 --e-p 0.95 --e-w 0.95 \\
         --drive triangle --f 30 --a 1e-3 [--g 9.81] [--psi-model exact|unity] [--json] \\
         [--model paper|kinetic|corrected] [--corrections kinetic_flux,plate_momentum,...]
  python scripts/theory.py --list-corrections      (the corrections of --model corrected, in order)
  python scripts/theory.py grid --N 10 20 50 --r-p ... --e-p 0.9 0.95 ... --out FILE.nc
  python scripts/theory.py scene=fig4 [configfile=...]   (rule ``theory`` by hand, scripts/_helpers.py)

Bad input exits with code 2 and a message naming the parameter.
"""
import argparse
import json
import sys

from _helpers import run
from granular import theory
from granular.io import write_netcdf
from granular.params import describe
from granular.theory import ParameterError, TheoryError

SOLVE_KEYS = ("T_xy", "T_z", "theta", "gamma", "psi", "Q_in", "Q_pp", "Q_w", "Q_z", "residual", "converged")


def _parser():
    p = argparse.ArgumentParser(prog="theory.py", description=__doc__.split("\n")[0])
    p.add_argument("--list-corrections", action="store_true", dest="list_corrections",
                   help="print the corrections of --model corrected (name and one line each) and exit")
    sub = p.add_subparsers(dest="cmd")
    t = sub.add_parser("theta", help="eq. (11) root, asymptote (11a) and residual")
    t.add_argument("--e-p", type=float, required=True, dest="e_p", help=describe("e_p"))
    t.add_argument("--json", action="store_true", help="print one JSON object")
    for name in ("solve", "grid"):
        s = sub.add_parser(name, help="solve eqs. (4), (5)" if name == "solve" else "cartesian grid -> netCDF")
        nargs = None if name == "solve" else "+"
        for k in theory.GRID_PARAMS:   # name, unit and help from granular.params; only g is optional
            kw = {"type": str if k == "drive" else float, "nargs": nargs, "dest": k, "help": describe(k)}
            if k == "drive":
                kw["help"] += ": " + " | ".join(theory.DRIVES)
            if k == "g":
                kw.update(default=[theory.G_DEFAULT] if nargs else theory.G_DEFAULT)
                kw["help"] += f" (default {theory.G_DEFAULT})"
            else:
                kw["required"] = True
            s.add_argument("--" + k.replace("_", "-"), **kw)
        s.add_argument("--psi-model", default="exact", dest="psi_model",
                       help="psi(gamma) of eq. (13): exact | unity [-]")
        if name == "solve":
            s.add_argument("--model", default="paper", help="paper (default) | kinetic | corrected [-]")
            s.add_argument("--corrections", default=None,
                           help="comma-separated subset of the corrections for --model corrected "
                                "(default all; see --list-corrections) [-]")
            s.add_argument("--json", action="store_true", help="print one JSON object (T in m2 s-2, Q in W)")
        else:
            s.add_argument("--out", required=True, help="output netCDF file [path]")
    return p


def _plain(v):
    if isinstance(v, bool):
        return v
    return float(v)


def cli(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    if args.list_corrections:
        for k, v in theory.CORRECTIONS.items():
            print(f"{k}\t{v}")
        return 0
    if args.cmd is None:
        parser.error("a command is required: theta | solve | grid (or --list-corrections)")
    if args.cmd == "theta":
        th, res = theory.theta_elastic(args.e_p)
        out = {"theta": th, "theta_asymptote": float(theory.theta_asymptote(args.e_p)), "residual": res}
        if args.json:
            print(json.dumps(out))
        else:
            for k, v in out.items():
                print(f"{k:16s} {v:.16g}")
        return 0
    params = {k: getattr(args, k) for k in theory.GRID_PARAMS}
    if args.cmd == "solve":
        try:
            cs = args.corrections.split(",") if args.corrections is not None else None
            r = theory.solve(**params, psi_model=args.psi_model, model=args.model, corrections=cs)
        except TheoryError as e:
            print(f"theory.py: no solution: {e}", file=sys.stderr)
            return 3
        out = {k: _plain(getattr(r, k)) for k in SOLVE_KEYS}
        if args.json:
            print(json.dumps(out))
        else:
            for k, v in out.items():
                print(f"{k:10s} {v:.16g}" if not isinstance(v, bool) else f"{k:10s} {v}")
        return 0
    ds = theory.theory_grid(psi_model=args.psi_model, **params)
    write_netcdf(ds, args.out)
    print(f"wrote {args.out} ({' x '.join(f'{k}={n}' for k, n in ds.sizes.items())})")
    return 0


def main(argv=None):
    try:
        return cli(argv)
    except ParameterError as e:
        print(f"theory.py: error: {e}", file=sys.stderr)
        return 2


def rule_main(snakemake, log):
    """Rule ``theory``: params.grid = {parameter: [values]} -> output[0] (netCDF)."""
    p = snakemake.params
    grid = dict(p.grid)
    psi_model = grid.pop("psi_model", "exact")
    models = list(getattr(p, "models", None) or ["paper"])
    corrections = getattr(p, "corrections", None)
    log(f"theory {getattr(p, 'scene', '')}: models {models}, psi {psi_model}, grid {grid}")
    ds = theory.theory_grid(psi_model=psi_model, models=models, corrections=corrections, **grid)
    from granular.io import provenance  # created, git_commit, package versions (workflow contract)
    ds.attrs.update(provenance())
    ds.attrs["scene"] = str(getattr(p, "scene", ""))
    ds.attrs["code_version"] = str(getattr(p, "code_version", ""))
    write_netcdf(ds, snakemake.output[0])
    log(f"wrote {snakemake.output[0]} ({' x '.join(f'{k}={n}' for k, n in ds.sizes.items())})")


if __name__ == "__main__":
    # only name=value arguments: the rule through its mock (run() would take them for the CLI's)
    by_hand = bool(sys.argv[1:]) and all("=" in a and not a.startswith("-") for a in sys.argv[1:])
    run(rule_main, "theory", cli=None if by_hand else main)
