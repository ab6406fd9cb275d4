#!/usr/bin/env bash
#SBATCH --job-name=vtinv-cb-build
#SBATCH --cpus-per-task=1
# One shard of a codebook build per array task: task K builds shard K/SHARDS.
# Submit with submit.sh (sets the array, the logs and the merge job), or by hand:
#   SHARDS=16 ENTRIES=100000 SEED=1 OUTDIR=/shared/cb VTINV=/path/vtinv \
#     sbatch --array=0-15 --cpus-per-task=4 build.sbatch
# Re-run failed shards with the same environment and --array=3,7 (the build resumes).
#
# Parameters come from the environment (sbatch exports it by default; the script
# itself is copied to the spool directory, so it cannot locate files next to it):
#   SHARDS   total shard count of the build (required)
#   ENTRIES  total entries N of the build (default 10000)
#   SEED     sampling seed (default 1)
#   OUTDIR   shared directory for the parts (default ./codebook-parts)
#   VTINV    vtinv binary (default: vtinv on PATH)
#   THREADS  worker threads (default: the task's allocated CPUs)
set -euo pipefail

# SHARDS must not be taken from SLURM_ARRAY_TASK_COUNT: a re-run with --array=3,7 has a
# count of 2, and shard 3/2 would be a different (invalid) build.
: "${SHARDS:?set SHARDS to the total shard count of the build}"
: "${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=0-$((SHARDS - 1))}"
ENTRIES=${ENTRIES:-10000}
SEED=${SEED:-1}
OUTDIR=${OUTDIR:-$PWD/codebook-parts}
VTINV=${VTINV:-vtinv}
THREADS=${THREADS:-${SLURM_CPUS_PER_TASK:-1}}
I=$SLURM_ARRAY_TASK_ID

if [ "$I" -ge "$SHARDS" ]; then
    echo "array task $I is outside shards 0..$((SHARDS - 1)) (SHARDS=$SHARDS)" >&2
    exit 2
fi
mkdir -p "$OUTDIR"
out="$OUTDIR/part-$I-of-$SHARDS.vtcb"
echo "job ${SLURM_ARRAY_JOB_ID:-?}_$I on $(hostname -s): shard $I/$SHARDS of N=$ENTRIES seed=$SEED, $THREADS thread(s) -> $out"
# --resume always: a first run has no journal, a re-run picks up the finished chunks of
# $out.partial left by a killed, timed-out or preempted attempt.
exec "$VTINV" codebook build --entries "$ENTRIES" --seed "$SEED" \
    --shard "$I/$SHARDS" --resume --threads "$THREADS" --out "$out"
