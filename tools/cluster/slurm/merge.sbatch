#!/usr/bin/env bash
# The merge of a campaign's shards, after every array task succeeded:
#   sbatch --dependency=afterok:ARRAY_JOB_ID tools/cluster/slurm/merge.sbatch
# Environment as campaign.sbatch. Writes OUT/campaign.json (the statistics; with COMPARE=1 also
# LinCov's comparison, and the job fails if a row disagrees), OUT/runs.parquet and
# OUT/statistics.parquet (README, "Campaign tables"); each appears whole or not at all.
# --merge refuses a truncated or altered shard (its checksum) and shards of another scenario,
# seed, size, format or build, and names a missing shard.
#SBATCH --job-name=lander-mc-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%j.out
set -euo pipefail
: "${LANDER:?set LANDER to the lander binary}" "${OUT:?set OUT}"
args=(mc --merge "$OUT" --out "$OUT")
if [ -n "${SCENARIO:-}" ]; then args+=(--scenario "$SCENARIO"); fi
if [ "${COMPARE:-0}" = 1 ]; then args+=(--compare); fi
# lander writes campaign.json and the tables whatever the verdict; the job's status is the
# comparison's (1: a row disagrees).
exec "$LANDER" "${args[@]}"
