#!/usr/bin/env bash
# One shard of a Monte Carlo campaign per Slurm array task:
#   sbatch --array=0-$((K-1)) tools/cluster/slurm/campaign.sbatch
# with, in the environment (sbatch exports it): LANDER (the lander binary, on a path every node
# sees), RUNS, SEED, OUT (a directory every node sees). The array's task count is the number of
# shards K; task I flies the runs i = I mod K and writes OUT/shard-I-of-K.bin atomically (a task
# killed meanwhile leaves no shard; rerunning that one task completes the campaign).
#SBATCH --job-name=lander-mc
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
: "${LANDER:?set LANDER to the lander binary}" "${RUNS:?set RUNS}" "${SEED:?set SEED}" "${OUT:?set OUT}"
scenario=()
if [ -n "${SCENARIO:-}" ]; then scenario=(--scenario "$SCENARIO"); fi
exec "$LANDER" mc --runs "$RUNS" --seed "$SEED" "${scenario[@]}" \
    --shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT" --out "$OUT" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" --json >/dev/null
