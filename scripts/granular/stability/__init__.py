"""Numerical-stability suite: stiff and extreme cases that must never hang, never return a NaN and
never return a plausible-looking wrong number.

Every case states its expected behaviour once, as checks (granular.checks), against something
independent of the code under test, and returns a :class:`Record`: what happened, the conservation
and overlap checks, guard counts, times, and ``passed``. :func:`run_case` runs a case in a forked
child under a wall-clock guard, so even a kernel that never returns (Numba code cannot be
interrupted) becomes a failed row, not a hung job.

Levels: ``quick`` (seconds; the tests and the tiny workflow config) and ``full`` (the ``stability``
section of config.yaml). Each case's run length is what its checks need.

Modules: ``record`` (Record, its netCDF form), ``report`` (STABILITY.md), ``runner`` (registry
CASES, guarded runner, case files, summary), ``common`` and ``probes`` (helpers), the cases in
``dense_cases``, ``driven_cases``, ``exact_cases`` (engine), ``theory_cases`` and ``input_cases``.
Entry points: ``scripts/stability.py`` (one case, or the summary), ``scripts/render_stability.py``.

The names below load their module on first use, so that importing one module of the package (a
theory case, say) does not import the others: a case's code fingerprint covers its own code only.
"""
import importlib

_EXPORTS = {
    "Record": "record", "records_to_dataset": "record", "dataset_to_records": "record",
    "render_markdown": "report",
    "LEVELS": "runner", "CASES": "runner", "case_names": "runner", "run_case": "runner",
    "run_case_inline": "runner", "write_case": "runner", "combine": "runner",
}


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_EXPORTS))
