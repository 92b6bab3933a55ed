#!/usr/bin/env bash
# The Slurm array template of `regionink batch`: every array task runs the same command, and
# batch takes its shard from SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT (tasks I, I+N, ...
# of the jobs file). Submit from the folder the jobs file's paths are relative to:
#
#   sbatch --array=0-3 scripts/slurm/batch.sbatch JOBS.ron [batch options]
#   regionink batch JOBS.ron --status         # done, failed, running, pending, the slowest
#
# $REGIONINK names the binary (default: `regionink` on PATH); every array task must see the
# same jobs file, graph, models and cache folder (a shared file system). Re-submitting the same
# array does only what is not done. See docs/FARM.md.
#SBATCH --job-name=regionink
#SBATCH --cpus-per-task=1
#SBATCH --output=regionink-%A_%a.log
set -euo pipefail
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "batch.sbatch: submit it as an array: sbatch --array=0-3 $0 JOBS.ron" >&2
    exit 2
fi
exec "${REGIONINK:-regionink}" batch --quiet --threads "${SLURM_CPUS_PER_TASK:-1}" "$@"
