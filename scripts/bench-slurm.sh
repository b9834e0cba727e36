#!/usr/bin/env bash
# The Slurm executor against the local one: `arena paper --quick` on this machine (--jobs =
# the cores) and through a one-node Slurm cluster started here (--executor slurm --wait,
# --cpus-run 1: as many stages at once as the local executor), interleaved (local, slurm,
# local, …). Prints each round's wall time, whether its ticks.csv, telemetry.csv and
# segments.csv are byte-identical between the two executors, the medians, and per stage of the
# Slurm rounds the delay from submission (or, for a stage that waits for others, from the end of
# the last of them) to its start, read from DIR/slurm/seed_*/*/job.json and state.json.
#
#   scripts/bench-slurm.sh [ROUNDS]      # default 3
#
# Needs root, the release binaries, python3 and Debian's slurmctld, slurmd, slurm-client and
# munge. The cluster is the e2e test's (tests/e2e/slurm.rs: loopback only, proctrack/linuxproc,
# task/none, no accounting); it is stopped by PID and its files removed on exit.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
arena="${CARGO_TARGET_DIR:-$root/target}/release/arena"
rounds="${1:-3}"
for tool in munged slurmctld slurmd sbatch squeue scancel sinfo python3; do
    command -v "$tool" >/dev/null || PATH="$PATH:/usr/sbin" command -v "$tool" >/dev/null ||
        { echo "needs $tool (apt-get install slurmctld slurmd slurm-client munge)" >&2; exit 1; }
done
export PATH="$PATH:/usr/sbin"
tmp="$(mktemp -d)"
pids=()
cleanup() {
    SLURM_CONF="$tmp/slurm.conf" scancel --user=root 2>/dev/null || true
    sleep 2
    for ((i = ${#pids[@]} - 1; i >= 0; i--)); do kill "${pids[$i]}" 2>/dev/null || true; done
    sleep 1
    rm -rf "$tmp"
}
trap cleanup EXIT
mkdir -p "$tmp"/{state,spool,log}
head -c 1024 /dev/urandom >"$tmp/munge.key"
chmod 600 "$tmp/munge.key"
munged --foreground --force --socket="$tmp/munge.sock" --key-file="$tmp/munge.key" \
    --log-file="$tmp/log/munged.log" --pid-file="$tmp/munged.pid" \
    --seed-file="$tmp/munged.seed" >"$tmp/log/munged.out" 2>&1 &
pids+=($!)
for _ in $(seq 1 50); do [ -S "$tmp/munge.sock" ] && break; sleep 0.1; done
node="$(slurmd -C | head -1 | cut -d' ' -f2-)"
port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
cat >"$tmp/slurm.conf" <<EOF
ClusterName=arena-bench
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$(port)
SlurmdPort=$(port)
CommunicationParameters=NoCtldInAddrAny,NoInAddrAny
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/munge.sock
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
ReturnToService=2
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
DependencyParameters=kill_invalid_depend
NodeName=localhost NodeAddr=127.0.0.1 $node State=UNKNOWN
PartitionName=arena Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$tmp/slurm.conf"
slurmctld -D -c -f "$SLURM_CONF" >"$tmp/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -N localhost -f "$SLURM_CONF" >"$tmp/log/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 1 240); do
    [ "$(sinfo --noheader --Node --format=%T 2>/dev/null)" = idle ] && break
    sleep 0.25
done
[ "$(sinfo --noheader --Node --format=%T)" = idle ] || { echo "the node is not idle" >&2; exit 1; }

wall() { # $@: command; prints its wall time in seconds
    local start end
    start=$(date +%s.%N)
    "$@" >/dev/null 2>&1 || { echo "failed: $*" >&2; exit 1; }
    end=$(date +%s.%N)
    awk -v a="$start" -v b="$end" 'BEGIN { print b - a }'
}
median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

echo "round  local (s)  slurm (s)   (arena paper --quick, $(nproc) cores)"
locals=() slurms=()
for i in $(seq 1 "$rounds"); do
    l=$(wall "$arena" paper --quick --quiet --out "$tmp/local_$i")
    s=$(wall "$arena" paper --quick --quiet --out "$tmp/slurm_$i" --executor slurm --cpus-run 1 --wait)
    same=yes
    for f in "$tmp/local_$i"/seed_*/*/ticks.csv "$tmp/local_$i"/seed_*/*/telemetry.csv "$tmp/local_$i"/seed_*/*/segments.csv; do
        cmp -s "$f" "${f/local_$i/slurm_$i}" || same="NO ($f)"
    done
    printf '%5d  %9.1f  %9.1f   records identical: %s\n' "$i" "$l" "$s" "$same"
    locals+=("$l") slurms+=("$s")
done
printf 'median %9.1f  %9.1f\n' "$(printf '%s\n' "${locals[@]}" | median)" "$(printf '%s\n' "${slurms[@]}" | median)"

python3 - "$tmp" <<'EOF'
import glob, json, os, statistics, sys
first, waited = [], []
for run in sorted(glob.glob(os.path.join(sys.argv[1], "slurm_*"))):
    jobs = {}
    for d in glob.glob(os.path.join(run, "slurm", "seed_*", "*")):
        job = json.load(open(os.path.join(d, "job.json")))
        state = json.load(open(os.path.join(d, "state.json")))
        jobs[job["job_id"]] = (job, state)
    for job, state in jobs.values():
        if job["after_job_ids"]:
            released = max(jobs[i][1]["ended_unix_secs"] for i in job["after_job_ids"])
            waited.append(state["started_unix_secs"] - released)
        else:
            first.append(state["started_unix_secs"] - job["submitted_unix_secs"])
def show(name, xs):
    if xs:
        print(f"{name}: median {statistics.median(xs):.2f} s, max {max(xs):.2f} s, n {len(xs)}")
show("submission to start (stages without dependencies)", first)
show("last dependency's end to start (the other stages)", waited)
EOF
