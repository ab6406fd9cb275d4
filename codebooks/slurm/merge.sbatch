#!/usr/bin/env bash
#SBATCH --job-name=vtinv-cb-merge
#SBATCH --cpus-per-task=1
# Merge the shards written by build.sbatch into one codebook; run after the array with
# sbatch --dependency=afterok:ARRAYJOB (submit.sh does this). Same environment as
# build.sbatch, plus OUT (default $OUTDIR/codebook.vtcb).
set -euo pipefail

: "${SHARDS:?set SHARDS to the total shard count of the build}"
ENTRIES=${ENTRIES:-10000}
OUTDIR=${OUTDIR:-$PWD/codebook-parts}
VTINV=${VTINV:-vtinv}
OUT=${OUT:-$OUTDIR/codebook.vtcb}

parts=()
missing=()
for ((i = 0; i < SHARDS; i++)); do
    f="$OUTDIR/part-$i-of-$SHARDS.vtcb"
    if [ -f "$f" ]; then parts+=("$f"); else missing+=("$i"); fi
done
# vtinv names missing shards only among files it is given; a shard that never finished
# has no file at all, so name it here with the command that re-runs it.
if [ "${#missing[@]}" -gt 0 ]; then
    list=$(IFS=,; echo "${missing[*]}")
    echo "cannot merge: shard(s) $list of $SHARDS have no file in $OUTDIR" >&2
    echo "re-run them (same environment): sbatch --array=$list build.sbatch, then merge again" >&2
    exit 1
fi
"$VTINV" codebook merge "${parts[@]}" --out "$OUT"
# The merged file must hold exactly N entries: no shard lost, none counted twice.
n=$("$VTINV" codebook info --json "$OUT" | grep -o '"entries":[0-9]*' | head -n 1 | cut -d: -f2)
if [ "$n" != "$ENTRIES" ]; then
    echo "merged $OUT has $n entries, expected ENTRIES=$ENTRIES" >&2
    exit 1
fi
echo "merged $SHARDS shard(s) into $OUT: $n entries"
