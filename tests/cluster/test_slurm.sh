#!/usr/bin/env bash
# The workflow on a real (single-node) SLURM, against a local run of the same config.
#
#   bash tests/cluster/test_slurm.sh          (root on Debian; run by .ci/run; ~8 min on 2 cores)
#
# 1. brings up SLURM on this machine (tests/cluster/slurm_cluster.sh: installs the Debian packages
#    if missing, starts munged, slurmctld and slurmd);
# 2. runs tests/config_test.yaml twice, in two copies of the working tree: through SLURM
#    (`snakemake --workflow-profile profiles/slurm`) and locally (`snakemake -j2`, profiles/default);
# 3. checks (tests/cluster/check_slurm_run.py) that every job went through SLURM and that the
#    netCDF results equal the local run's value for value;
# 4. always (also on failure, timeout or Ctrl-C) cancels its SLURM jobs, stops only the daemons it
#    started, by PID, and fails if any process of its work directory is left. The work directory
#    (logs, results) is kept after a failure; KEEP=1 keeps it always, KEEP=0 never.
#    SLURM_TEST_TIMEOUT_S bounds the SLURM run (default 1800 s).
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
    sleep 1
    local left
    left=$(pgrep -f "$WORK" || true)          # nothing started here may outlive the test
    if [ -n "$left" ]; then
        echo "processes left behind (killed now): $(ps -o pid=,args= -p "${left//$'\n'/,}" | cut -c1-120)" >&2
        kill -9 $left 2>/dev/null || true
        rc=1
    fi
    # the work directory (logs, results) stays after a failure, or always with KEEP=1; KEEP=0: never
    if [ "${KEEP:-}" = 1 ] || { [ "$rc" -ne 0 ] && [ "${KEEP:-}" != 0 ]; }; then
        echo "work directory kept: $WORK" >&2
    else
        rm -rf "$WORK"
    fi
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
# --cores: the most cores one SLURM job (a group of simulations) may ask for; this node's count
(cd "$WORK/slurm" && timeout -k 30 "$TIMEOUT_S" snakemake --workflow-profile profiles/slurm "${ARGS[@]}" --cores "$(nproc)") \
    >"$WORK/slurm.log" 2>&1 || { show_tail "$WORK/slurm.log"; echo "SLURM run failed" >&2; exit 1; }
t1=$SECONDS
(cd "$WORK/local" && snakemake "${ARGS[@]}" --cores 2) >"$WORK/local.log" 2>&1 \
    || { show_tail "$WORK/local.log"; echo "local run failed" >&2; exit 1; }
t2=$SECONDS
echo "SLURM run $((t1 - t0)) s, local run $((t2 - t1)) s"

"$PY" "$ROOT/tests/cluster/check_slurm_run.py" \
    --local "$WORK/local/results/test" --slurm "$WORK/slurm/results/test" \
    --slurm-log "$WORK/slurm.log" --slurm-logdir "$WORK/slurm/.snakemake/slurm_logs" \
    --jobcomp "$WORK/cluster/log/jobcomp.txt"
