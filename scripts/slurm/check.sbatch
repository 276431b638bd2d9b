#!/usr/bin/env bash
# The batch's last job: rebuilds OUT/manifest.csv from every finished stimulus (the shards' work
# merged) and checks it: each stimulus there, its frames and contact sheet hashing to the SHA-256
# its record holds. Exits 1, listing them, when any is missing or corrupt.
#   sbatch --dependency=afterany:ARRAY_JOB scripts/slurm/check.sbatch SPEC.toml OUT
#SBATCH --job-name=markerskin-check
#SBATCH --output=markerskin-check-%j.out
#SBATCH --cpus-per-task=1
set -euo pipefail
exec "${MARKERSKIN:-markerskin}" render --experiment "$1" -o "$2" --check
