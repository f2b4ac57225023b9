# Used automatically by `snakemake` run from the repository root (workflow-specific profile).
cores: 2
resources:
  mem_mb: 6000          # total memory the scheduler may hand out on the 2-core reference machine
default-resources:
  mem_mb: 1000
  runtime: 30
rerun-incomplete: true
show-failed-logs: true
printshellcmds: true
latency-wait: 10
