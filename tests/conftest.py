"""Shared test set-up: put scripts/ on sys.path (the library ``granular`` and the scripts), keep
numba's cache inside the checkout, register the markers, and hold what several test modules share:
plain helpers (``ROOT``, ``load``, ``minimal_repo``/``copy_repo``, ``snakemake``, ``TEST_ARGS``,
``planned_jobs``, ``BAD_CONFIGS``) and fixtures (``repo_copy``).

Markers: every test carries exactly one of

    unit   fast (under about a second each), in-process: no subprocess, no MD run of seconds
    slow   MD runs of seconds, subprocesses (CLIs, Snakemake dry runs), Monte Carlo references
    e2e    runs the workflow (or a part of it) for real; minutes

and ``slurm`` on top where it tests the SLURM profile or the live-SLURM checks. A module whose
tests are all of one kind says so with ``pytestmark``; in a mixed module each test is marked
(pytest adds marks up, so a test-level mark cannot override a module-level one). A collected test
without exactly one of unit/slow/e2e is reported in a warning.

    python3 -m pytest -q tests                  # everything (the README's command)
    python3 -m pytest -q -m unit tests          # the fast unit tests only (seconds)
    python3 -m pytest -q -m "not e2e" tests     # all but the real workflow runs
    python3 -m pytest -q -m slurm tests         # the SLURM profile and checks

No marker is deselected by default (no ``addopts``), so the first command runs every test.
"""
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / "results" / ".numba_cache"))

from snakemake_log import parse_jobs  # noqa: E402  (tests/snakemake_log.py)

KINDS = ("unit", "slow", "e2e")


def pytest_configure(config):
    config.addinivalue_line("markers", "e2e: runs the workflow (or a part of it) for real; slow")
    config.addinivalue_line("markers", "unit: fast (under about a second each), in-process")
    config.addinivalue_line("markers", "slow: runs simulations or subprocesses for seconds or more")
    config.addinivalue_line("markers", "slurm: needs or mimics a Slurm cluster")


def pytest_collection_modifyitems(config, items):
    """Warn about a test that is not exactly one of unit/slow/e2e (it would be missed by, or
    counted twice in, the marker selections)."""
    bad = [item.nodeid for item in items
           if sum(item.get_closest_marker(k) is not None for k in KINDS) != 1]
    if bad:
        warnings.warn(pytest.PytestWarning(
            f"{len(bad)} test(s) without exactly one of the markers {'/'.join(KINDS)}: "
            + ", ".join(bad[:10]) + (" ..." if len(bad) > 10 else "")))


def load(path):
    """A YAML file's contents."""
    return yaml.safe_load(Path(path).read_text())


def minimal_repo(dst: Path) -> Path:
    """A copy of the workflow (Snakefile, rules, scripts, envs, profiles, tests) in ``dst``,
    without results/ or .snakemake/."""
    dst.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "results", ".snakemake")
    for name in ("Snakefile", "config.yaml"):
        shutil.copy2(ROOT / name, dst / name)
    for name in ("scripts", "envs", "profiles", "tests", "rules"):
        if (ROOT / name).exists():
            shutil.copytree(ROOT / name, dst / name, ignore=ignore)
    return dst


copy_repo = minimal_repo      # a copy of the workflow without results/ or .snakemake/


@pytest.fixture(scope="module")
def repo_copy(tmp_path_factory):
    """One copy of the workflow per test module (minimal_repo), for dry runs that only add files."""
    return minimal_repo(tmp_path_factory.mktemp("repo") / "repo")


# =========================================================================== snakemake (subprocess)
def snakemake(cwd, *args, timeout=600):
    """``python -m snakemake *args`` in ``cwd``: the CompletedProcess (stdout, stderr as text)."""
    cmd = [sys.executable, "-m", "snakemake", *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)


TEST_ARGS = ("--configfile", "tests/config_test.yaml", "--replace-workflow-config")


def planned_jobs(cwd, *args):
    """(rule, output) of every job a dry run would execute."""
    r = snakemake(cwd, "-n", *args)
    assert r.returncode == 0, r.stdout + r.stderr
    return sorted((j["rule"], j["outputs"][0] if j["outputs"] else "") for j in parse_jobs(r.stdout + r.stderr))


# =========================================================================== bad configs
def _fig4(cfg):
    return cfg["scenes"]["fig4"]


def _spheres_do_not_fit(cfg):
    _fig4(cfg)["physics"].update(boundary="periodic", drive="static", a=0.0, g=0.0, L=1.0e-2, r_p=1.0e-3)
    _fig4(cfg).update(grid={"N": [100000]})
    _fig4(cfg).pop("theory", None)


def _only_fig4(bad):
    """tests/config_test.yaml cut to its fig4 scene (no stability section), then ``bad`` applied."""
    def edit(cfg):
        cfg["scenes"] = {"fig4": _fig4(cfg)}
        cfg.pop("stability", None)
        bad(cfg)
    return edit


# one bad value each in a one-scene config: name -> (edit, the key the error names)
BAD_CONFIGS = {
    "restitution": (_only_fig4(lambda c: _fig4(c)["physics"].update(e_p=1.5)), "e_p"),
    "radius_vs_box": (_only_fig4(lambda c: _fig4(c)["physics"].update(r_p=3.0e-2)), "r_p"),
    "spheres_do_not_fit": (_only_fig4(_spheres_do_not_fit), "N"),
    "negative_amplitude": (_only_fig4(lambda c: _fig4(c)["physics"].update(a=-1.0e-3)), "a"),
    "non_numeric": (_only_fig4(lambda c: _fig4(c)["physics"].update(e_w="abc")), "e_w"),
    "unknown_drive": (_only_fig4(lambda c: _fig4(c)["physics"].update(drive="square")), "drive"),
}
