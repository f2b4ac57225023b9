"""Make the library under scripts/ importable, keep numba's cache inside the checkout, register the
markers, and hold the helpers that several test modules share (plain functions, no fixtures)."""
import os
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / "results" / ".numba_cache"))


def pytest_configure(config):
    config.addinivalue_line("markers", "e2e: runs the workflow (or a part of it) for real; slow")
    config.addinivalue_line("markers", "unit: fast (under about a second each), in-process")
    config.addinivalue_line("markers", "slow: runs simulations or subprocesses for seconds or more")
    config.addinivalue_line("markers", "slurm: needs or mimics a Slurm cluster")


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
