"""Run one numerical-stability case, or combine the cases into the summary (granular.stability.runner).

Snakemake: rule ``stability_case`` (one case -> results/stability/cases/<case>.nc) and rule
``stability_summary`` (all case files -> results/stability/summary.nc), through ``rule_main``.

Command line:
    python scripts/stability.py run CASE [CASE ...] --out-dir DIR [--level quick|full] [--wall-s S]
    python scripts/stability.py summary CASE.nc [...] --out summary.nc
    python scripts/stability.py list
"""
import argparse
import os
import sys

from _helpers import run

# report is imported so that this script's fingerprint (STABILITY_VERSION) also versions STABILITY.md
from granular.stability import report, runner  # noqa: F401


def run_one(case, level, wall_s, out, log=print):
    if runner.CASES[case]["group"] == "engine":   # theory and input cases never run the engine
        from granular.run import warm_jit
        warm_jit()                   # compile/load before forking, so the guard times the case only
    log(f"stability case {case} (level {level}, wall-clock guard {wall_s:g} s)")
    rec = runner.run_case(case, level, wall_s=wall_s, log=log)
    log(f"{'PASS' if rec.passed else 'FAIL'} in {rec.wall_s:.1f} s: {rec.outcome}")
    runner.write_case(rec, out)
    return rec


def _cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("cases", nargs="+")
    r.add_argument("--out-dir", required=True)
    r.add_argument("--level", choices=runner.LEVELS, default="quick")
    r.add_argument("--wall-s", type=float, default=None)
    s = sub.add_parser("summary")
    s.add_argument("files", nargs="+")
    s.add_argument("--out", required=True)
    sub.add_parser("list")
    a = ap.parse_args(argv)
    if a.cmd == "list":
        print("\n".join(runner.case_names()))
        return 0
    if a.cmd == "summary":
        runner.combine(a.files, a.out)
        return 0
    bad = [c for c in a.cases if c not in runner.CASES]
    if bad:
        print(f"error: unknown case(s) {bad}; see `stability.py list`", file=sys.stderr)
        return 2
    fails = 0
    for c in a.cases:
        wall = a.wall_s if a.wall_s is not None else runner.CASES[c]["wall"][a.level]
        rec = run_one(c, a.level, wall, os.path.join(a.out_dir, f"{c}.nc"))
        fails += not rec.passed
    return 1 if fails else 0


def rule_main(snakemake, log):
    if snakemake.rule in ("stability_summary", "stability_long_summary"):
        runner.combine(list(snakemake.input), snakemake.output[0])
        log(f"summary of {len(snakemake.input)} cases -> {snakemake.output[0]}")
    else:
        p = snakemake.params
        run_one(p.case, p.level, float(p.wall_s), snakemake.output[0], log)


if __name__ == "__main__":
    run(rule_main, "stability_case", cli=_cli)
