#!/usr/bin/env bash
# Submits a stimulus batch to Slurm: an N-task array of render-array.sbatch, then check.sbatch
# once every task has ended (afterany: it reports what a failed task left missing). Prints the
# two job ids.
#   scripts/slurm/submit.sh N SPEC.toml OUT [render options, e.g. --cpu]
# Extra sbatch options (a partition, a time limit) go in SBATCH_* variables, e.g.
# SBATCH_PARTITION=gpu SBATCH_TIMELIMIT=2:00:00.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
n=$1
spec=$(realpath "$2")
mkdir -p "$3"
out=$(realpath "$3")
shift 3
array=$(sbatch --parsable --array="1-$n" --chdir="$out" "$here/render-array.sbatch" "$spec" "$out" "$@")
array=${array%%;*}
check=$(sbatch --parsable --dependency="afterany:$array" --chdir="$out" "$here/check.sbatch" "$spec" "$out")
echo "$array $check"
