"""Make the library under scripts/ importable, and keep numba's cache inside the checkout."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / "results" / ".numba_cache"))


def pytest_configure(config):
    config.addinivalue_line("markers", "e2e: runs the workflow (or a part of it) for real; slow")
