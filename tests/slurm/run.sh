#!/usr/bin/env bash
# End-to-end test of codebooks/slurm/ on a real, private, single-node Slurm cluster:
# a job array builds a sharded codebook, a dependent job merges it, and the result must be
# byte-identical to a single-process build. Then a failure drill: one array task is
# cancelled part-way, re-run alone with --resume, and the merge must still match.
#
#   bash tests/slurm/run.sh            # builds target/release/vtinv if VTINV is not set
#   VTINV=/path/to/vtinv bash tests/slurm/run.sh
#   KEEP=1 ...                         # keep the temporary directory (logs) afterwards
#
# Installs slurm-wlm and munge with apt-get when missing (needs root). Its own munged,
# slurmctld and slurmd run from a temporary directory with their own key, sockets, ports
# and state, so nothing of a system Slurm or munge is used or changed. Exit status is
# non-zero, with "SLURM TEST NOT RUN: <reason>", when Slurm cannot be set up.
set -euo pipefail

# Bound the whole run (package installation included), also when started by hand.
LIMIT=${SLURM_TEST_LIMIT:-600}
if [ -z "${VTINV_SLURM_TEST_TIMED:-}" ]; then
    export VTINV_SLURM_TEST_TIMED=1
    rc=0
    # --foreground: only the script gets the signal, so its trap can still cancel the jobs
    # and stop the daemons in order.
    timeout --foreground --kill-after=30 "$LIMIT" bash "$0" "$@" || rc=$?
    if [ "$rc" = 124 ]; then echo "SLURM TEST FAILED: over the ${LIMIT} s limit" >&2; fi
    exit "$rc"
fi

CALLER_DIR=$PWD
cd "$(dirname "$0")/../.."
REPO=$PWD
T0=$(date +%s)
SECONDS=0
now() { echo $(($(date +%s) - T0)); }
log() { echo "[slurm-test $(now)s] $*" >&2; }
notrun() {
    echo "SLURM TEST NOT RUN: $*" >&2
    exit 1
}
fail() {
    echo "SLURM TEST FAILED: $*" >&2
    show_logs
    exit 1
}
show_logs() {
    [ -n "${T:-}" ] && [ -d "$T" ] || return 0
    local f
    for f in "$T"/log/*.log "$T"/cb*/logs/*.out; do
        [ -f "$f" ] || continue
        echo "----- $f (last 30 lines)" >&2
        tail -n 30 "$f" >&2
    done
}

# ---------------------------------------------------------------- vtinv binary
if [ -n "${VTINV:-}" ]; then
    case $VTINV in /*) ;; *) VTINV=$CALLER_DIR/$VTINV ;; esac
else
    log "building vtinv (cargo build --release --bin vtinv)"
    cargo build --release --bin vtinv >&2
    VTINV=${CARGO_TARGET_DIR:-target}/release/vtinv
    case $VTINV in /*) ;; *) VTINV=$REPO/$VTINV ;; esac
fi
[ -x "$VTINV" ] || fail "vtinv binary $VTINV not found"
export VTINV

# ---------------------------------------------------------------- packages
INSTALL_S=0
need_pkgs() {
    local c
    for c in munged munge unmunge slurmctld slurmd sbatch squeue sinfo scancel scontrol; do
        command -v "$c" >/dev/null 2>&1 || return 0
    done
    return 1
}
if need_pkgs; then
    [ "$(id -u)" = 0 ] || notrun "slurm-wlm/munge missing and not root, cannot apt-get install"
    command -v apt-get >/dev/null || notrun "slurm-wlm/munge missing and no apt-get"
    log "installing slurm-wlm munge (apt-get)"
    t=$SECONDS
    export DEBIAN_FRONTEND=noninteractive
    apt_install() {
        timeout 240 apt-get install -y -q --no-install-recommends \
            -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold \
            slurm-wlm munge >&2
    }
    # Retry once after refreshing stale package lists.
    apt_install || { timeout 120 apt-get update -q >&2 && apt_install; } ||
        notrun "apt-get install slurm-wlm munge failed"
    INSTALL_S=$((SECONDS - t))
    log "packages installed in ${INSTALL_S} s"
    need_pkgs && notrun "slurm/munge commands still missing after installation"
fi

# ---------------------------------------------------------------- private cluster
T=$(mktemp -d /tmp/vtinv-slurm.XXXXXX)
chmod 700 "$T"
PIDS=()
cleanup() {
    local rc=$? p i
    trap - EXIT
    if [ -n "${SLURM_CONF:-}" ] && [ -f "$SLURM_CONF" ] && [ "${#PIDS[@]}" -gt 1 ]; then
        # Only our private cluster answers on this config: cancel everything it runs.
        # shellcheck disable=SC2046
        scancel --quiet $(squeue -h -o %A 2>/dev/null | sort -u) 2>/dev/null || true
        for i in $(seq 1 10); do
            [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break
            sleep 1
        done
    fi
    # Stop the daemons in reverse order of their start.
    for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
        p=${PIDS[i]}
        kill "$p" 2>/dev/null || continue
        for _ in $(seq 1 20); do kill -0 "$p" 2>/dev/null || break; sleep 0.5; done
        kill -9 "$p" 2>/dev/null || true
    done
    if [ "${KEEP:-0}" = 1 ]; then
        echo "kept $T" >&2
    else
        rm -rf "$T"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'echo "SLURM TEST FAILED: interrupted (signal)" >&2; exit 1' TERM INT HUP

mkdir -p "$T/munge" "$T/log" "$T/state" "$T/spool" "$T/run"
chmod 700 "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
SOCK=$T/munge/munge.socket
munged --foreground --force --key-file="$T/munge/munge.key" --socket="$SOCK" \
    --pid-file="$T/run/munged.pid" --seed-file="$T/munge/seed" \
    --log-file="$T/log/munged.log" >"$T/log/munged.out" 2>&1 &
PIDS+=($!)
for _ in $(seq 1 20); do
    munge -S "$SOCK" -n 2>/dev/null | unmunge -S "$SOCK" >/dev/null 2>&1 && break
    sleep 0.5
done
munge -S "$SOCK" -n 2>/dev/null | unmunge -S "$SOCK" >/dev/null 2>&1 ||
    { show_logs; cat "$T/log/munged.out" >&2; notrun "munged did not start"; }

HOST=$(hostname -s)
# A port pair nobody listens on, so that two runs on one host do not collide.
port_busy() { (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
PORT=${SLURM_TEST_PORT:-}
if [ -z "$PORT" ]; then
    for p in $(seq 16817 10 17807); do
        port_busy "$p" || port_busy $((p + 1)) || { PORT=$p; break; }
    done
    [ -n "$PORT" ] || notrun "no free port pair in 16817-17808"
fi
export SLURM_CONF=$T/slurm.conf
# Minimal single-node cluster for containers/VMs: no cgroups, no accounting database (so
# sacct does not work here; the test reads job states with squeue instead).
cat >"$SLURM_CONF" <<EOF
ClusterName=vtinvtest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCK
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool/slurmd-%n
SlurmctldPidFile=$T/run/slurmctld.pid
SlurmdPidFile=$T/run/slurmd.pid
SlurmctldLogFile=$T/log/slurmctld.log
SlurmdLogFile=$T/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
ReturnToService=2
MinJobAge=600
MailProg=/bin/true
KillWait=5
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=60
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -D -c -f "$SLURM_CONF" >"$T/log/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -f "$SLURM_CONF" -N "$HOST" >"$T/log/slurmd.out" 2>&1 &
PIDS+=($!)
state=
for _ in $(seq 1 60); do
    state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    sleep 1
done
if [ "$state" != idle ]; then
    show_logs
    tail -n 20 "$T"/log/*.out >&2 || true
    notrun "Slurm node $HOST not idle after 60 s (sinfo state '${state:-none}')"
fi
log "Slurm up: node $HOST idle (slurmctld port $PORT)"

# ---------------------------------------------------------------- helpers
# "JOBID STATE REASON" lines of a job (array tasks expanded), also after it ended.
job_states() { squeue -h -r -t all -j "$1" -o '%i %T %r' 2>/dev/null || true; }
# Wait until no task of job $1 is pending or running; $2 = time limit (s).
wait_job() {
    local t=$((SECONDS + $2)) s
    while :; do
        s=$(job_states "$1")
        [ -n "$s" ] && ! grep -Eq ' (PENDING|RUNNING|CONFIGURING|COMPLETING|SUSPENDED|REQUEUED)' <<<"$s" && return 0
        [ "$SECONDS" -ge "$t" ] && fail "job $1 not finished after $2 s: $(echo $s)"
        sleep 1
    done
}
# Fail unless every task of job $1 ended COMPLETED.
all_completed() {
    local s
    s=$(job_states "$1")
    [ -n "$s" ] || fail "job $1 unknown to squeue"
    grep -qv ' COMPLETED ' <<<"$s" && fail "job $1 did not complete: $(echo $s)"
    return 0
}
entries_of() { "$VTINV" codebook info --json "$1" | grep -o '"entries":[0-9]*' | head -n 1 | cut -d: -f2; }
record_bytes_of() { "$VTINV" codebook info --json "$1" | grep -o '"record_bytes":[0-9]*' | cut -d: -f2; }
SUBMIT=$REPO/codebooks/slurm/submit.sh

# ---------------------------------------------------------------- 1. array + merge
# Four warm-start groups of 1024 entries (`ForwardModel::group_size`), one per task: a shard
# owns whole groups, so a smaller N would leave some tasks with nothing to compute.
N=4096
SHARDS=4
SEED=7
CB=$T/cb
log "array: N=$N, $SHARDS shards, seed $SEED"
t=$SECONDS
read -r AJ MJ < <(ENTRIES=$N SHARDS=$SHARDS SEED=$SEED OUTDIR=$CB CPUS=1 "$SUBMIT")
[ -n "${MJ:-}" ] || fail "submit.sh did not print the job ids"
wait_job "$MJ" 180
ARRAY_S=$((SECONDS - t))
all_completed "$AJ"
all_completed "$MJ"
log "array $AJ and merge $MJ completed in ${ARRAY_S} s"
"$VTINV" codebook build --entries $N --seed $SEED --out "$T/ref.vtcb" 2>/dev/null
cmp "$CB/codebook.vtcb" "$T/ref.vtcb" || fail "merged Slurm codebook differs from the single-process build"
[ "$(entries_of "$CB/codebook.vtcb")" = $N ] || fail "merged codebook does not hold $N entries"
# Every task computed its own group: "..., 1024 computed in ...".
COMPUTED=$(grep -ho '[0-9]* computed in' "$CB"/logs/build-*.out | cut -d' ' -f1 | paste -sd' ')
[ "$COMPUTED" = "1024 1024 1024 1024" ] || fail "array tasks computed '$COMPUTED' entries, expected 1024 each"
# Rate of each single-threaded task, as vtinv reports it ("(12.3 entries/s)").
RATES=$(grep -ho '([0-9.]* entries/s)' "$CB"/logs/build-*.out | tr -d '(' | cut -d' ' -f1 | paste -sd' ')
log "OK: merged codebook byte-identical to the single build; per-task (1 core) rates: $RATES entries/s"
REC=$(record_bytes_of "$T/ref.vtcb")

# ---------------------------------------------------------------- 2. failure drill
# 2560 entries = warm-start groups of 1024, 1024 and 512; task 1 owns the last two, journalled
# as two chunks (a chunk holds whole groups): once the first is in its journal, the second
# (512 entries, several seconds on one core) leaves a window to cancel it.
N2=2560
S2=2
K=1
CB2=$T/cb2
log "drill: N=$N2, $S2 shards, cancel task $K once its journal holds a chunk"
t=$SECONDS
read -r AJ2 MJ2 < <(ENTRIES=$N2 SHARDS=$S2 SEED=$SEED OUTDIR=$CB2 CPUS=1 "$SUBMIT")
J=$CB2/part-$K-of-$S2.vtcb.partial
lim=$((SECONDS + 240))
while :; do
    size=$(stat -c %s "$J" 2>/dev/null || echo 0)
    [ "$size" -ge $((256 * REC)) ] && break
    [ -f "$CB2/part-$K-of-$S2.vtcb" ] && fail "task $K finished before it could be cancelled"
    [ "$SECONDS" -ge "$lim" ] && fail "journal $J did not grow within 240 s"
    sleep 0.2
done
scancel "${AJ2}_$K"
log "cancelled ${AJ2}_$K with a journal of $size bytes"
wait_job "$AJ2" 120
grep -q "^${AJ2}_$K CANCELLED" <<<"$(job_states "$AJ2")" ||
    fail "task ${AJ2}_$K not CANCELLED: $(job_states "$AJ2" | tr '\n' ';')"
grep -q "^${AJ2}_0 COMPLETED" <<<"$(job_states "$AJ2")" ||
    fail "task ${AJ2}_0 not COMPLETED: $(job_states "$AJ2" | tr '\n' ';')"
[ -f "$J" ] || fail "journal $J gone after the cancel"
[ -f "$CB2/part-$K-of-$S2.vtcb" ] && fail "cancelled task left a final part file"
# afterok can no longer be met: the merge job must wait, never run.
# (Its reason turns from Dependency to DependencyNeverSatisfied at the next scheduling pass.)
lim=$((SECONDS + 60))
until grep -q 'PENDING DependencyNeverSatisfied' <<<"$(job_states "$MJ2")"; do
    [ "$SECONDS" -ge "$lim" ] && fail "merge $MJ2 should pend on its dependency: $(job_states "$MJ2")"
    sleep 1
done
log "merge $MJ2: $(job_states "$MJ2")"
scancel "$MJ2"
# The merge names the missing shard, both the script and vtinv itself.
if OUTDIR=$CB2 SHARDS=$S2 ENTRIES=$N2 bash "$REPO/codebooks/slurm/merge.sbatch" 2>"$T/merge.err"; then
    fail "merge.sbatch succeeded with shard $K missing"
fi
grep -q "shard(s) $K of $S2 have no file" "$T/merge.err" || fail "merge.sbatch did not name shard $K: $(cat "$T/merge.err")"
if "$VTINV" codebook merge "$CB2/part-0-of-$S2.vtcb" --out "$T/bad.vtcb" 2>"$T/vmerge.err"; then
    fail "vtinv merge succeeded with shard $K missing"
fi
grep -q "missing shard(s) \[$K\] of $S2" "$T/vmerge.err" || fail "vtinv merge did not name shard $K: $(cat "$T/vmerge.err")"
log "missing shard named: $(cat "$T/vmerge.err" | tail -n 1)"

# Re-run only the failed task; it resumes from the journal.
read -r AJ3 MJ3 < <(ARRAY=$K ENTRIES=$N2 SHARDS=$S2 SEED=$SEED OUTDIR=$CB2 CPUS=1 "$SUBMIT")
wait_job "$MJ3" 180
all_completed "$AJ3"
all_completed "$MJ3"
DRILL_S=$((SECONDS - t))
log "re-run $AJ3 and merge $MJ3 completed; drill on Slurm took ${DRILL_S} s"
reused=$(grep -ho '[0-9]* chunk(s) reused' "$CB2/logs/build-${AJ3}_$K.out" | cut -d' ' -f1)
[ "${reused:-0}" -gt 0 ] || fail "re-run of task $K reused no chunk: $(tail -n 3 "$CB2/logs/build-${AJ3}_$K.out")"
[ -f "$J" ] && fail "journal $J left after the successful re-run"
"$VTINV" codebook build --entries $N2 --seed $SEED --out "$T/ref2.vtcb" 2>/dev/null
cmp "$CB2/codebook.vtcb" "$T/ref2.vtcb" || fail "drill: merged codebook differs from the single-process build"
[ "$(entries_of "$CB2/codebook.vtcb")" = $N2 ] || fail "drill: merged codebook does not hold $N2 entries"
log "OK: drill re-run reused $reused chunk(s); merged codebook byte-identical, $N2 entries"

echo "SLURM TEST PASSED: install ${INSTALL_S} s, array ${ARRAY_S} s, drill on Slurm ${DRILL_S} s, total $(now) s; 1-core task rates $RATES entries/s" >&2
