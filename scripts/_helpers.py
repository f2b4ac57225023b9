"""The one way into a rule script (entry-script code, not library: it may use Snakemake).

A rule script defines ``main(snakemake, log)`` and ends with::

    if __name__ == "__main__":
        run(main, "<rule>", **default_wildcards)

Under Snakemake's ``script:``, ``run`` takes the ``snakemake`` object of the script's preamble; run
by hand (``python scripts/<script>.py [wildcard=value ...] [configfile=tests/config_test.yaml]``
[rule=<another rule of the script>])
it builds the same object with :func:`mock_snakemake`. Either way ``main`` logs through
:class:`log_to` into the rule's ``log:``. A user tool that also serves a rule passes its command
line as ``run(rule_main, "<rule>", cli=main)``.

scripts/ is on ``sys.path`` in both cases: Snakemake adds a local script's folder, Python the
folder of the script it runs.
"""
from __future__ import annotations

import gc
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# A job's start-up (imports, numba's cache) makes ~1e6 Python objects that live to its end, and the
# cyclic collector's passes over them cost ~0.5 CPU s per job (Fig. 1a's simulate job, 6 pairs
# interleaved: 2.42 -> 1.92 s at t_sample = 10 s). It is off until run() starts the rule's work;
# a test session that imports this module keeps its collector.
if "pytest" not in sys.modules:
    gc.disable()

# The thread counts Snakemake sets for a job with threads: 1 (snakemake/shell.py). Without them,
# OpenBLAS's threads spin on a second core after each np.dot of the error analysis (a Fig. 1a job
# of 6c63be2 used 28 CPU s instead of 16).
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "GOTO_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")}


def one_thread():
    """Default every BLAS/OpenMP thread count to 1, as Snakemake does; call before numpy loads."""
    for k, v in ONE_THREAD.items():
        os.environ.setdefault(k, v)


def without_numba_blas():
    """Tell numba there is no BLAS, before its first compile or cache load: numba checks for one by
    importing scipy.linalg (0.3 CPU s per job), and no kernel uses BLAS (np.dot and np.linalg in a
    kernel would then fail to compile, by name). For the simulate job, which needs no scipy."""
    sys.modules.setdefault("scipy.linalg.cython_blas", None)    # None: its import raises ImportError


class log_to:
    """Context manager: append stdout/stderr (and a returned ``log(msg)`` callable) to a log file.
    Without a path, ``log`` writes to stderr and nothing is redirected."""

    def __init__(self, path=None):
        self.path = path

    def __enter__(self):
        t0 = time.time()
        if self.path is None:
            self.fh = None
            out = sys.stderr
        else:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self.fh = out = open(self.path, "a", buffering=1)
            self._saved = sys.stdout, sys.stderr
            sys.stdout = sys.stderr = self.fh

        def log(msg):
            print(f"[{time.strftime('%H:%M:%S')} +{time.time() - t0:7.1f}s] {msg}", file=out, flush=True)

        return log

    def __exit__(self, exc_type, exc, tb):
        if self.fh is None:
            return False
        import traceback
        if exc is not None:
            traceback.print_exception(exc_type, exc, tb, file=self.fh)
        sys.stdout, sys.stderr = self._saved
        self.fh.close()
        return False


def mock_snakemake(rule: str, configfile=None, **wildcards):
    """The ``snakemake`` object rule ``rule`` passes to its script for these wildcards (input,
    output, params, wildcards, threads, resources, log, config, rule), from the Snakefile and
    config.yaml, or ``configfile`` in its place (as ``snakemake --configfile`` here). Paths are
    relative to the repository root, which becomes the working directory, as in a job."""
    from snakemake.api import SnakemakeApi
    from snakemake.dag import DAG
    from snakemake.iocontainers import Snakemake
    from snakemake.jobs import Job
    from snakemake.settings.types import (
        ConfigSettings,
        DAGSettings,
        OutputSettings,
        ResourceSettings,
    )

    configfiles = [Path(configfile).resolve()] if configfile else []
    with SnakemakeApi(OutputSettings(quiet={"all"})) as api:
        workflow_api = api.workflow(ResourceSettings(), ConfigSettings(configfiles=configfiles),
                                    snakefile=ROOT / "Snakefile", workdir=ROOT)
        workflow_api.dag(DAGSettings())            # parses the Snakefile
        workflow = workflow_api._workflow          # (the API has no public accessor)
        rule_ = workflow.get_rule(rule)
        job = Job(rule_, DAG(workflow, rules=[rule_]), wildcards_dict={k: str(v) for k, v in wildcards.items()})
        smk = Snakemake(job.input, job.output, job.params, job.wildcards, job.threads, job.resources, job.log,
                        workflow.config, rule_.name, None, str(ROOT / "scripts"))
    os.chdir(ROOT)
    for path in [*smk.output, *smk.log]:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
    return smk


def run(main, rule: str, cli=None, collect=True, **wildcards):
    """Call ``main(snakemake, log)`` with Snakemake's object, or else ``cli()`` (a user tool's
    command line; its return value is the exit code), or else the mock of ``rule`` for the
    wildcards given here and as ``name=value`` arguments (``configfile=`` and ``rule=`` among them).
    The objects of the start-up are frozen and the cyclic garbage collector is switched back on,
    unless ``collect`` is False (a job that makes few Python objects: it stays off)."""
    import __main__
    if collect:
        gc.freeze()
        gc.enable()
    smk = getattr(__main__, "snakemake", None)
    if smk is None and cli is not None:
        sys.exit(cli())
    if smk is None:
        if any("=" not in a for a in sys.argv[1:]):
            sys.exit(f"usage: {sys.argv[0]} [wildcard=value ...] [configfile=FILE] [rule=RULE]\n\n{__main__.__doc__}")
        wildcards.update(a.split("=", 1) for a in sys.argv[1:])
        smk = mock_snakemake(wildcards.pop("rule", rule), **wildcards)
    with log_to(smk.log[0] if len(smk.log) else None) as log:
        out = main(smk, log)
        log(job_cost_line())               # the job's exact CPU time, for the cost table
        return out


JOB_COST_TAG = "[job cost]"   # the last line of every rule job's log (:func:`run`)


def job_cost_line() -> str:
    """This process's CPU seconds since it started (self and waited-for children, user + system)
    and peak RSS, as the log line :func:`read_job_cost` reads (the cost table's CPU time)."""
    import resource
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    own, kids = s.ru_utime + s.ru_stime, c.ru_utime + c.ru_stime
    return (f"{JOB_COST_TAG} cpu_time={own + kids:.3f} self={own:.3f} children={kids:.3f} "
            f"max_rss={max(s.ru_maxrss, c.ru_maxrss) / 1024:.1f}")      # ru_maxrss is in KiB on Linux


def read_job_cost(log_path) -> dict | None:
    """The last :func:`job_cost_line` of a job's log as floats (cpu_time [s], max_rss [MB], ...),
    or None (no log, or a job that failed or ran before the line existed)."""
    p = Path(log_path) if log_path else None
    if p is None or not p.is_file():
        return None
    lines = [x for x in p.read_text(errors="replace").splitlines() if JOB_COST_TAG in x]
    return read_job_cost_line(lines[-1]) if lines else None


def read_job_cost_line(line: str) -> dict:
    """One :func:`job_cost_line` (anything before its tag ignored) as a dict of floats."""
    return {k: float(v) for k, v in (kv.split("=", 1) for kv in line.split(JOB_COST_TAG, 1)[1].split())}
