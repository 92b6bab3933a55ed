#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, for trying `regionink batch` on a real array
# and for the CI test (tests/slurm.rs):
#
#   scripts/slurm/local-cluster.sh start    # installs nothing: needs Debian's slurm-wlm and munge
#   scripts/slurm/local-cluster.sh status
#   scripts/slurm/local-cluster.sh stop
#
# As root, without systemd and without cgroups (containers, CI machines). What that takes:
# - munge: the package's key (/etc/munge/munge.key, made here if missing); /run/munge,
#   /var/lib/munge, /var/log/munge owned by `munge`; munged started as that user.
# - slurm.conf (written to /etc/slurm/slurm.conf unless one not written by this script is
#   there): SlurmUser and SlurmdUser root; ProctrackType=proctrack/linuxproc and
#   TaskPlugin=task/none (the cgroup plugins need a cgroup hierarchy and systemd);
#   JobAcctGatherType=jobacct_gather/none and AccountingStorageType=accounting_storage/none (no
#   slurmdbd); SelectType=select/cons_tres with CR_Core; MpiDefault=none; ReturnToService=2 (a
#   node that was down comes back on its own); state and spool under /var/spool, pid files
#   under /run; one node, this machine (`hostname -s`), with its cores and most of its memory,
#   in one default partition.
# - slurmctld, then slurmd, started as daemons; `sinfo` shows the node idle within seconds.
#   slurmd logs a harmless PMIx error (no PMIx here).
set -euo pipefail

conf=/etc/slurm/slurm.conf
marker="# written by regionink scripts/slurm/local-cluster.sh"
host=$(hostname -s)

need_root() {
    if [ "$(id -u)" -ne 0 ]; then
        echo "local-cluster.sh: run as root (the daemons run as root here)" >&2
        exit 2
    fi
}

have() { command -v "$1" >/dev/null 2>&1; }

start_munge() {
    if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        return
    fi
    mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
    if [ ! -s /etc/munge/munge.key ]; then
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown munge:munge /etc/munge /etc/munge/munge.key /run/munge /var/lib/munge /var/log/munge
    chmod 0700 /etc/munge /var/lib/munge /var/log/munge
    chmod 0400 /etc/munge/munge.key
    chmod 0755 /run/munge
    su -s /bin/sh munge -c /usr/sbin/munged
    for _ in $(seq 50); do
        munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && return
        sleep 0.1
    done
    echo "local-cluster.sh: munged did not start (see /var/log/munge/munged.log)" >&2
    exit 1
}

write_conf() {
    if [ -f "$conf" ] && ! grep -qF "$marker" "$conf"; then
        echo "local-cluster.sh: $conf exists and is not ours: using it as it is" >&2
        return
    fi
    local cpus memory
    cpus=$(nproc)
    memory=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.8 }' /proc/meminfo)
    mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
    cat > "$conf" <<CONF
$marker
ClusterName=regionink
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CryptoType=crypto/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=5
NodeName=$host CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=main Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
}

running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

idle() { sinfo -h -n "$host" -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; }

start() {
    need_root
    for p in munged slurmctld slurmd sinfo sbatch; do
        if ! have "$p" && [ ! -x "/usr/sbin/$p" ]; then
            echo "local-cluster.sh: $p is missing: apt-get install slurm-wlm munge" >&2
            exit 2
        fi
    done
    start_munge
    write_conf
    running /run/slurmctld.pid || /usr/sbin/slurmctld
    running /run/slurmd.pid || /usr/sbin/slurmd
    for _ in $(seq 100); do
        if idle; then
            echo "slurm: node $host up ($(sinfo -h -n "$host" -o '%T, %c CPUs'))"
            return
        fi
        # A node that was down before comes back through ReturnToService; one left drained
        # by an earlier stop is resumed here.
        scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true
        sleep 0.2
    done
    echo "local-cluster.sh: the node did not come up; see /var/log/slurm/" >&2
    sinfo >&2 || true
    exit 1
}

stop() {
    need_root
    scancel --user=root >/dev/null 2>&1 || true
    for pidfile in /run/slurmd.pid /run/slurmctld.pid; do
        if running "$pidfile"; then
            kill "$(cat "$pidfile")"
            for _ in $(seq 50); do running "$pidfile" || break; sleep 0.1; done
        fi
    done
    pkill -x munged 2>/dev/null || true
    echo "slurm: stopped"
}

status() {
    if idle; then
        sinfo
    else
        echo "slurm: not running (scripts/slurm/local-cluster.sh start)"
        exit 1
    fi
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    status) status ;;
    *)
        echo "usage: $0 start|stop|status" >&2
        exit 2
        ;;
esac
