"""scripts/_helpers.py: the mock of a rule's ``snakemake`` object is the job Snakemake plans."""
import os
import subprocess

import pytest


from conftest import ROOT

TEST_CONFIG = ROOT / "tests/config_test.yaml"


def _planned(target):
    """{input, output, log, wildcards} of the job `snakemake -n` plans for ``target``."""
    p = subprocess.run(["snakemake", "-n", "-p", "--forceall", target, "--configfile", str(TEST_CONFIG)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    block = p.stdout.split(f"output: {target}")[0].rsplit("\nrule ", 1)[1] + f"output: {target}\n" + \
        p.stdout.split(f"output: {target}", 1)[1].split("\n\n")[0]
    return dict(ln.strip().split(": ", 1) for ln in block.splitlines()[1:] if ": " in ln)


@pytest.mark.slow
@pytest.mark.parametrize("rule, wildcards", [("aggregate", {"scene": "fig4"}), ("theory", {"scene": "fig4"})])
def test_mock_snakemake_is_the_planned_job(rule, wildcards):
    from _helpers import mock_snakemake
    cwd = os.getcwd()
    try:
        m = mock_snakemake(rule, configfile=TEST_CONFIG, **wildcards)
    finally:
        os.chdir(cwd)
    plan = _planned(m.output[0])
    assert plan.get("input", "").split(", ") == list(m.input) or (not m.input and "input" not in plan)
    assert plan["log"] == m.log[0] and plan["wildcards"] == ", ".join(f"{k}={v}" for k, v in wildcards.items())
    assert m.rule == rule and m.params.scene == "fig4" and m.params.code_version
