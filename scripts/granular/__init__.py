"""granular: event-driven MD and the analytic model of van der Meer & Reimann's driven granular gas.

Library code: no snakemake import. Entry points live in ``scripts/*.py``.
"""
import hashlib
from pathlib import Path

_HERE = Path(__file__).resolve().parent


def code_version() -> str:
    """Provenance: a short hash of every source file of the package (written into each output file
    as ``code_version``). Reruns are decided by the rules' own fingerprints (granular.fingerprint)."""
    h = hashlib.sha256()
    for p in sorted(_HERE.rglob("*.py")):
        h.update(p.relative_to(_HERE).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]
