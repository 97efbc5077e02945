#!/usr/bin/env bash
# Slurm job array: each task runs a deterministic 1/N of the grid (N = array size),
# then one dependent job merges the shards. Submit with:
#   sbatch --array=0-15 deploy/slurm-sweep.sh
#   sbatch --dependency=afterok:<array job id> --wrap \
#     'stickslip merge sweep/part-*.csv --out sweep/map.csv'
#SBATCH --job-name=stickslip-sweep
#SBATCH --cpus-per-task=2
#SBATCH --time=00:30:00
#SBATCH --output=sweep/slurm-%A_%a.out
set -euo pipefail
mkdir -p sweep
# SLURM_ARRAY_TASK_ID (K) and SLURM_ARRAY_TASK_COUNT (N) select the shard; the
# array must be 0-based and contiguous (--array=0-(N-1)).
stickslip sweep scenarios/paper-fig3-u7.4.toml \
  --grid controller.u=7.2:8.4:100 --grid operation.wob=60:140:100 \
  --jobs "${SLURM_CPUS_PER_TASK:-2}" \
  --out "sweep/part-${SLURM_ARRAY_TASK_ID}.csv"
