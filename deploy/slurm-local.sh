#!/bin/bash
# A single-node Slurm cluster on this machine, to run deploy/slurm-sweep.sh for real without a
# cluster. Needs Debian's (or Ubuntu's) slurm-wlm and munge, and root:
#   apt-get install -y slurm-wlm munge
#   deploy/slurm-local.sh start DIR     # config, state and logs all in DIR; nothing in /etc
#   export SLURM_CONF=DIR/slurm.conf    # then sbatch, squeue, sacct -c talk to it
#   deploy/slurm-local.sh stop DIR      # stops slurmd, slurmctld and munged; DIR can go
# `start` writes DIR/slurm.conf (one node, this host, with all its CPUs, in partition `local`;
# job records for `sacct -c` in DIR/jobcomp.txt), starts munged on its own socket and key, then
# slurmctld and slurmd, and waits for the node to be idle. The ports are SLURM_LOCAL_PORT and
# the next one (default 16817 and 16818), away from a real cluster's 6817/6818.
# docs/deploy.md shows a whole run: an array job of three shards, merged, compared with one run.
set -euo pipefail

usage() {
    echo "usage: $0 start|stop DIR" >&2
    exit 2
}
[ $# -eq 2 ] || usage
action="$1"
mkdir -p "$2"
dir="$(cd "$2" && pwd)"

stop() {
    for pidfile in "$dir/slurmd.pid" "$dir/slurmctld.pid" "$dir/munge/munged.pid"; do
        [ -f "$pidfile" ] || continue
        pid="$(cat "$pidfile")"
        if kill "$pid" 2>/dev/null; then
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        fi
        rm -f "$pidfile"
    done
}

start() {
    for tool in munged slurmctld slurmd sinfo; do
        command -v "$tool" >/dev/null || { echo "$0: $tool not found (apt-get install slurm-wlm munge)" >&2; exit 1; }
    done
    local port="${SLURM_LOCAL_PORT:-16817}"
    local host cpus memory
    host="$(hostname -s)"
    cpus="$(nproc)"
    memory="$(awk '/MemTotal/ { print int($2 / 1024 / 2) }' /proc/meminfo)"
    mkdir -p "$dir/munge" "$dir/state" "$dir/spool"
    chmod 755 "$dir/munge"
    [ -f "$dir/munge/munge.key" ] || { dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none; }
    chmod 400 "$dir/munge/munge.key"
    munged --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
        --pid-file="$dir/munge/munged.pid" --log-file="$dir/munge/munged.log" \
        --seed-file="$dir/munge/munged.seed"
    cat > "$dir/slurm.conf" <<EOF
ClusterName=tpm-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/affinity
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.txt
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld
    slurmd
    for _ in $(seq 100); do
        if [ "$(sinfo -h -n "$host" -o %t 2>/dev/null)" = idle ]; then
            sinfo
            return 0
        fi
        sleep 0.2
    done
    echo "$0: the node did not come up idle; logs in $dir" >&2
    tail -n 20 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
    stop
    exit 1
}

case "$action" in
    start) start ;;
    stop) stop ;;
    *) usage ;;
esac
