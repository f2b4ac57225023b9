#!/usr/bin/env bash
# The workflow on a real (single-node) SLURM, against a local run of the same config.
#
#   bash tests/cluster/test_slurm.sh          (root on Debian; run by .ci/run; ~8 min on 2 cores)
#
# 1. brings up SLURM on this machine (tests/cluster/slurm_cluster.sh: installs the Debian packages
#    if missing, starts munged, slurmctld and slurmd);
# 2. runs tests/config_test.yaml twice, in two copies of the working tree: locally (`snakemake -j2`,
#    profiles/default) and through SLURM (`snakemake --workflow-profile profiles/slurm`);
# 3. checks (tests/cluster/check_slurm_run.py) that every job went through SLURM and that the
#    netCDF results equal the local run's value for value;
# 4. always (also on failure or Ctrl-C) cancels its SLURM jobs and stops only the daemons it
#    started, by PID. KEEP=1 keeps the work directory (logs, results) for a look afterwards.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
PY="${PYTHON:-python3}"
TIMEOUT_S="${SLURM_TEST_TIMEOUT_S:-1800}"   # a hanging status check must not hang CI
# shellcheck source=tests/cluster/slurm_cluster.sh
source "$ROOT/tests/cluster/slurm_cluster.sh"

WORK=$(mktemp -d "${TMPDIR:-/tmp}/granular-slurm.XXXXXX")
cleanup() {
    local rc=$?
    trap - EXIT INT TERM
    slurm_down
    if [ "$rc" -eq 0 ] && [ -z "${KEEP:-}" ]; then rm -rf "$WORK"; else echo "work directory kept: $WORK" >&2; fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

copy_tree() {  # the working tree's files (tracked and untracked, not ignored): no results/, no .snakemake/
    mkdir -p "$1"
    git -C "$ROOT" ls-files -co --exclude-standard -z | (cd "$ROOT" && tar --null -T - -cf -) | tar -xf - -C "$1"
}
show_tail() { echo "---- last lines of $1" >&2; tail -n 40 "$1" >&2 || true; }

ARGS=(--configfile tests/config_test.yaml --replace-workflow-config)
copy_tree "$WORK/local"
copy_tree "$WORK/slurm"

slurm_up "$WORK/cluster"

t0=$SECONDS
(cd "$WORK/local" && snakemake "${ARGS[@]}" --cores 2) >"$WORK/local.log" 2>&1 \
    || { show_tail "$WORK/local.log"; echo "local run failed" >&2; exit 1; }
t1=$SECONDS
# --cores: the most cores one SLURM job (a group of simulations) may ask for; this node's count
(cd "$WORK/slurm" && timeout "$TIMEOUT_S" snakemake --workflow-profile profiles/slurm "${ARGS[@]}" --cores "$(nproc)") \
    >"$WORK/slurm.log" 2>&1 || { show_tail "$WORK/slurm.log"; echo "SLURM run failed" >&2; exit 1; }
t2=$SECONDS
echo "local run $((t1 - t0)) s, SLURM run $((t2 - t1)) s"

"$PY" "$ROOT/tests/cluster/check_slurm_run.py" \
    --local "$WORK/local/results/test" --slurm "$WORK/slurm/results/test" \
    --slurm-log "$WORK/slurm.log" --slurm-logdir "$WORK/slurm/.snakemake/slurm_logs" \
    --jobcomp "$WORK/cluster/log/jobcomp.txt"
