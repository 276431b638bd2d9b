#!/usr/bin/env bash
# One task of a markerskin stimulus batch on Slurm: task I of an N-task array renders shard I/N
# (shards are numbered from 1, as the array is) into the shared output folder. Finished stimuli
# are skipped and a stimulus is written under OUT/.partial/ until it is renamed into place, so a
# requeued or rerun task completes the batch with nothing duplicated or torn.
#   sbatch --array=1-N scripts/slurm/render-array.sbatch SPEC.toml OUT [render options, e.g. --cpu]
# MARKERSKIN names the binary (default: markerskin on the PATH). scripts/slurm/submit.sh submits
# this and the checking job after it.
#SBATCH --job-name=markerskin-render
#SBATCH --output=markerskin-render-%A_%a.out
#SBATCH --cpus-per-task=1
#SBATCH --requeue
set -euo pipefail
spec=$1
out=$2
shift 2
: "${SLURM_ARRAY_TASK_ID:?submit with sbatch --array=1-N}"
exec "${MARKERSKIN:-markerskin}" render --experiment "$spec" -o "$out" \
    --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" "$@"
