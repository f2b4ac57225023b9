"""Bad-input cases: scripts/simulate.py (a user tool) run with a bad parameter must exit 2 with a
message naming it and write nothing. (The bad-config checks of the workflow are tests:
tests/test_workflow.py.)"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from .. import checks
from .record import Record

SCRIPTS = Path(__file__).resolve().parents[2]

# (name, CLI override, the name the error must contain)
BAD_CLI = [
    ("restitution", ["--e-p", "1.5"], "e_p"),
    ("radius_vs_box", ["--r-p", "0.02", "--L", "0.02"], "r_p"),
    ("spheres_do_not_fit", ["--boundary", "periodic", "--drive", "static", "--a", "0", "--g", "0", "--N", "100000",
                            "--L", "0.01", "--r-p", "1e-3"], "N"),
    ("negative_amplitude", ["--a", "-1e-3"], "a"),              # as typed (simulate.join_negative_values)
    ("negative_amplitude_eq", ["--a=-1e-3"], "a"),
    ("non_numeric", ["--e-w", "abc"], "e_w"),
    ("unknown_drive", ["--drive", "square"], "drive"),
]


def names_parameter(line, key):
    """True if ``line`` names the parameter ``key`` as 'key' or as its flag --key (not any substring)."""
    import re
    flag = "--" + key.replace("_", "-")
    return bool(re.search(rf"'{re.escape(key)}'|{re.escape(flag)}(?![A-Za-z0-9_-])", line))


def cli_bad_input(override, out, timeout=120):
    """Run scripts/simulate.py with a bad parameter. Returns (exit code, stderr, output exists)."""
    cmd = [sys.executable, str(SCRIPTS / "simulate.py"), "--N", "5", "--t-warmup", "0.01", "--t-sample", "0.02",
           "--progress-s", "0", *override, "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stderr, Path(out).exists()


def bad_cli_checks(code, last_line, key, output_exists, leftovers):
    """The expectation of a cli_* case from what simulate.py did."""
    return [checks.check("exit code - 2 (usage error)", code - 2, 0, unit="count"),
            checks.check(f"last stderr line names '{key}' (or its flag)", int(names_parameter(last_line, key)), 1,
                         op=">=",
                         unit="count"),
            checks.check("output file written", int(bool(output_exists)), 0, op="<=", unit="count"),
            checks.check("files left in the output directory", len(leftovers), 0, op="<=", unit="count")]


def case_bad_cli(level, which):
    name, override, key = next(x for x in BAD_CLI if x[0] == which)
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run.nc"
        code, err, exists = cli_bad_input(override, out)
        leftovers = sorted(p.name for p in Path(d).iterdir())
    last = err.strip().splitlines()[-1] if err.strip() else ""
    rec = Record(case=f"cli_{name}", group="input")
    rec.outcome = f"exit {code}; '{last[:140]}'; files written: {leftovers or 'none'}"
    rec.judge(bad_cli_checks(code, last, key, exists, leftovers), f"simulate.py {' '.join(override)}")
    rec.guards = "n/a"
    rec.metrics = {"exit_code": code}
    return rec
