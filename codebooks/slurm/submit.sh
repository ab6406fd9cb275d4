#!/usr/bin/env bash
# Submit a sharded codebook build as a Slurm job array plus a merge job that runs only if
# every array task succeeded (afterok). Prints "ARRAYJOB MERGEJOB" on stdout.
#
#   SHARDS=16 ENTRIES=100000 SEED=1 OUTDIR=/shared/cb VTINV=/shared/bin/vtinv \
#     CPUS=4 codebooks/slurm/submit.sh [extra sbatch options, e.g. --partition=x --time=2:00:00]
#
# ARRAY=3,7 submits only those array tasks (re-run of failed shards, which resume) and a
# new merge job after them. The other variables are those of build.sbatch.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
export SHARDS=${SHARDS:?set SHARDS (total shard count)}
export ENTRIES=${ENTRIES:-10000}
export SEED=${SEED:-1}
export OUTDIR=${OUTDIR:-$PWD/codebook-parts}
export OUT=${OUT:-$OUTDIR/codebook.vtcb}
CPUS=${CPUS:-1}
ARRAY=${ARRAY:-0-$((SHARDS - 1))}
# The job runs from a copy of the script on the compute node: pass an absolute binary path.
VTINV=$(command -v "${VTINV:-vtinv}") || { echo "vtinv binary not found (set VTINV)" >&2; exit 2; }
export VTINV
case $OUTDIR in /*) ;; *) OUTDIR=$PWD/$OUTDIR ;; esac
case $OUT in /*) ;; *) OUT=$PWD/$OUT ;; esac
mkdir -p "$OUTDIR/logs"

# --parsable prints "jobid" or "jobid;cluster".
array_job=$(sbatch --parsable --array="$ARRAY" --cpus-per-task="$CPUS" \
    --output="$OUTDIR/logs/build-%A_%a.out" --export=ALL "$@" "$here/build.sbatch")
array_job=${array_job%%;*}
merge_job=$(sbatch --parsable --dependency=afterok:"$array_job" \
    --output="$OUTDIR/logs/merge-%j.out" --export=ALL "$@" "$here/merge.sbatch")
merge_job=${merge_job%%;*}
echo "submitted build array $array_job (tasks $ARRAY of $SHARDS), merge $merge_job -> $OUT" >&2
echo "$array_job $merge_job"
