"""Snakemake entry point of scripts/theory_accuracy.py (accuracy and cost of F, G per method)."""
import theory_accuracy
from granular.workflow import log_to

if "snakemake" in globals():
    sm = snakemake  # noqa: F821
    with log_to(sm.log[0]) as log:           # theory_accuracy prints its table into the log
        log(f"theory_accuracy.py --out {sm.output[0]}{' --quick' if sm.params.quick else ''}")
        theory_accuracy.main(["--out", sm.output[0]] + (["--quick"] if sm.params.quick else []))
