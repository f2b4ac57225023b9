# Run the workflow on a SLURM cluster through snakemake-executor-plugin-slurm (pinned in envs/):
#   snakemake --workflow-profile profiles/slurm [--cores N]
# Every rule declares mem_mb, runtime (minutes) and threads (= SLURM cpus-per-task), from the
# measured peaks in paper_figures/COST.md (tests/test_cluster.py checks that they cover them).
# Tested against a live single-node SLURM by tests/cluster/test_slurm.sh (README: "Running on a
# cluster").
executor: slurm
jobs: 50                       # SLURM jobs (or job groups) queued or running at once
latency-wait: 60               # shared file systems may show a job's outputs late
rerun-incomplete: true
show-failed-logs: true
rerun-triggers: [mtime, params, input, software-env]   # code fingerprints are params (Snakefile)

default-resources:
  mem_mb: 1000
  runtime: 30                  # minutes
  # A real site: name the partition (per rule: set-resources) and the account, e.g.
  # slurm_partition: "short"
  # slurm_account: "my_project"      (and delete `slurm-no-account: true` below)

# Many short simulations: submit them in groups, not one SLURM job each. The rules simulate,
# stability_case and validation_scene are in groups of their own names (Snakefile, rules/*.smk).
# A group job asks for the summed cores and memory of the jobs it runs side by side, capped at
# `cores` (scoped local: a cap per SLURM job, not a cap on the whole run); beyond the cap its jobs
# run in series and the runtimes add up. Set `cores` to the cores of one node (or less).
cores: 8
set-resource-scopes:
  - _cores=local
group-components:
  - simulate=8
  - stability=8
  - validation=4

# Without an accounting database (slurmdbd), sacct never reports the jobs and the run hangs:
# ask squeue instead (slurmctld keeps finished jobs for MinJobAge seconds, which must exceed 3x
# the interval below, else the plugin falls back to sacct). No account on a site without one.
slurm-status-command: squeue
slurm-no-account: true
slurm-init-seconds-before-status-checks: 5
slurm-keep-successful-logs: true   # the SLURM job logs are the record of what ran where
