# Single-node SLURM on this machine, for tests/cluster/test_slurm.sh. Source it, then
#   slurm_up DIR     install slurmctld, slurmd, slurm-client and munge if missing (Debian, root),
#                    write DIR/slurm.conf (+ /etc/slurm/slurm.conf), start munged, slurmctld, slurmd
#   slurm_down       cancel this cluster's jobs, stop only the daemons slurm_up started (by PID),
#                    remove /etc/slurm/slurm.conf if slurm_up wrote it
# Why /etc/slurm/slurm.conf: the plugin's job steps (snakemake-executor-plugin-slurm-jobstep) drop
# every SLURM_* variable, SLURM_CONF included, before calling srun; srun then only finds the default
# path. An existing /etc/slurm/slurm.conf that slurm_up did not write (a real SLURM host) is never
# touched: slurm_up refuses to run.

SLURM_TEST_MARK="# written by granular tests/cluster/slurm_cluster.sh"
SLURM_PIDS=()
SLURM_CLUSTER=""
SLURM_WROTE_ETC=0

_log() { echo "[slurm_cluster] $*" >&2; }

slurm_install() {
    local need=()
    for exe in munged slurmctld slurmd sbatch squeue; do
        command -v "$exe" >/dev/null 2>&1 || need+=("$exe")
    done
    [ ${#need[@]} -eq 0 ] && return 0
    if [ "$(id -u)" != 0 ]; then
        _log "missing ${need[*]}; install the Debian packages slurmctld slurmd slurm-client munge (needs root)"
        return 1
    fi
    _log "installing slurmctld slurmd slurm-client munge (missing: ${need[*]})"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q slurmctld slurmd slurm-client munge >/dev/null 2>&1 \
        || { apt-get update -q >/dev/null && apt-get install -y -q slurmctld slurmd slurm-client munge >/dev/null; }
}

_alive() {  # a running process (not gone, not a zombie)
    local st; st=$(ps -o stat= -p "$1" 2>/dev/null); [ -n "$st" ] && [[ $st != Z* ]]
}

_wait_for() {  # _wait_for SECONDS CMD...: poll CMD until it succeeds
    local t=$1; shift
    for _ in $(seq $((t * 4))); do "$@" >/dev/null 2>&1 && return 0; sleep 0.25; done
    return 1
}

slurm_up() {
    local D=$1 host cpus mem_mb
    slurm_install || return 1
    if [ -e /etc/slurm/slurm.conf ] && ! head -1 /etc/slurm/slurm.conf | grep -qF "$SLURM_TEST_MARK"; then
        _log "/etc/slurm/slurm.conf exists and is not ours: this host already has SLURM; not touching it"
        return 1
    fi
    mkdir -p "$D"/{munge,spool/ctld,spool/d,log}
    SLURM_CLUSTER="granulartest$$"      # tags every job process (see _our_job_procs)
    chmod 700 "$D/munge"
    host=$(hostname -s)
    cpus=$(nproc)
    mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))

    # munge: own key, socket and daemon (the system's munged, if any, is left alone)
    dd if=/dev/urandom of="$D/munge/munge.key" bs=1024 count=1 status=none
    chmod 600 "$D/munge/munge.key"
    munged -F --force --key-file="$D/munge/munge.key" --socket="$D/munge/munge.socket" \
        --pid-file="$D/munge/munged.pid" --seed-file="$D/munge/seed" \
        --log-file="$D/log/munged.log" >"$D/log/munged.out" 2>&1 &
    SLURM_PIDS+=($!)
    _wait_for 10 munge -S "$D/munge/munge.socket" -n || { _log "munged did not start"; return 1; }

    cat >"$D/slurm.conf" <<EOF
$SLURM_TEST_MARK (for $D); removed by slurm_down
ClusterName=$SLURM_CLUSTER
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$D/munge/munge.socket
SlurmctldPort=46817
SlurmdPort=46818
StateSaveLocation=$D/spool/ctld
SlurmdSpoolDir=$D/spool/d
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
MpiDefault=none
SwitchType=switch/none
# no accounting database; slurmctld keeps finished jobs for an hour (squeue sees them), and
# writes every finished job to a text file (the test's record of what ran through SLURM)
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$D/log/jobcomp.txt
MinJobAge=3600
# a cancelled job's processes get SIGKILL 5 s after SIGTERM (default 30 s)
KillWait=5
ReturnToService=2
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    mkdir -p /etc/slurm
    cp "$D/slurm.conf" /etc/slurm/slurm.conf
    SLURM_WROTE_ETC=1
    export SLURM_CONF="$D/slurm.conf"

    slurmctld -D -f "$D/slurm.conf" >"$D/log/slurmctld.out" 2>&1 &
    SLURM_PIDS+=($!)
    _wait_for 20 scontrol ping || { _log "slurmctld did not start"; cat "$D/log/slurmctld.out" >&2; return 1; }
    slurmd -D -f "$D/slurm.conf" >"$D/log/slurmd.out" 2>&1 &
    SLURM_PIDS+=($!)
    _wait_for 30 bash -c "sinfo -h -N -o %t | grep -qE '^(idle|mix|alloc)'" \
        || { _log "slurmd did not register"; sinfo -N >&2; cat "$D/log/slurmd.out" >&2; return 1; }
    _log "up: node $host, $cpus CPUs, ${mem_mb} MB; daemons ${SLURM_PIDS[*]}"
}

_our_job_procs() {  # processes of this cluster's jobs: slurmd puts SLURM_CLUSTER_NAME in their environment
    [ -n "$SLURM_CLUSTER" ] || return 0
    local e p
    for e in /proc/[0-9]*/environ; do
        p=${e#/proc/}; p=${p%/environ}
        [ "$p" = $$ ] && continue
        { tr '\0' '\n' <"$e"; } 2>/dev/null | grep -qx "SLURM_CLUSTER_NAME=$SLURM_CLUSTER" && echo "$p"
    done
    return 0
}

slurm_down() {
    local left
    if [ ${#SLURM_PIDS[@]} -gt 0 ] && command -v scancel >/dev/null; then
        scancel --user="$(id -un)" >/dev/null 2>&1 || true     # only this private cluster's jobs
        # proctrack/linuxproc loses a job's processes once their parent exits, so wait for the
        # processes themselves (SIGTERM, SIGKILL after KillWait), then kill what is left
        for _ in $(seq 60); do [ -z "$(_our_job_procs)" ] && break; sleep 0.25; done
        left=$(_our_job_procs)
        if [ -n "$left" ]; then
            _log "killing job processes that outlived scancel: $(echo $left)"
            kill -9 $left 2>/dev/null || true
        fi
    fi
    local pid
    for ((k = ${#SLURM_PIDS[@]} - 1; k >= 0; k--)); do     # slurmd, slurmctld, munged
        pid=${SLURM_PIDS[k]}
        kill "$pid" 2>/dev/null || continue
        for _ in $(seq 60); do _alive "$pid" || break; sleep 0.25; done
        _alive "$pid" && kill -9 "$pid" 2>/dev/null
        wait "$pid" 2>/dev/null || true
    done
    [ ${#SLURM_PIDS[@]} -gt 0 ] && _log "stopped daemons ${SLURM_PIDS[*]}"
    SLURM_PIDS=()
        SLURM_CLUSTER=""
    if [ "$SLURM_WROTE_ETC" = 1 ] && head -1 /etc/slurm/slurm.conf 2>/dev/null | grep -qF "$SLURM_TEST_MARK"; then
        rm -f /etc/slurm/slurm.conf
    fi
    SLURM_WROTE_ETC=0
}
