# Used automatically by `snakemake` run from the repository root (workflow-specific profile).
# `jobs`, not `cores`: a `cores` entry here together with `-j2` on the command line lets a
# threads: 2 job (the speed benchmark) run beside another job (seen with Snakemake 9.27).
jobs: 2
resources:
  mem_mb: 6000          # total memory the scheduler may hand out on the 2-core reference machine
default-resources:
  mem_mb: 1000
  runtime: 30
# No `code` trigger: it reruns a rule on any edit of its script file, comments included. Every
# rule passes its code fingerprint (Snakefile: code_version) as a param instead.
rerun-triggers: [mtime, params, input, software-env]
rerun-incomplete: true
show-failed-logs: true
latency-wait: 10
