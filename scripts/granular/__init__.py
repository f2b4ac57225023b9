"""granular: event-driven MD and the analytic model of van der Meer & Reimann's driven granular gas.

Library code: no snakemake import. Entry points live in ``scripts/*.py``.
"""
import hashlib
from pathlib import Path

_HERE = Path(__file__).resolve().parent


def code_version(*modules: str) -> str:
    """A short fingerprint of the library's source files (all ``*.py`` here, or the named ones).

    The workflow passes it to rules as a ``params:`` value, so editing the engine reruns the
    simulations that depend on it (Snakemake's code trigger only sees the script file itself).
    """
    files = sorted(_HERE.glob("*.py")) if not modules else [_HERE / m for m in modules]
    h = hashlib.sha256()
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]
