#!/bin/bash
# A distributed pointao conversion as a Slurm array job: one array task a
# subset of the plan, then the merge as a job that waits for the array.
#
#   pointao plan /shared/tiles -o /shared/work/plan.json --subsets 16
#   jid=$(sbatch --parsable --array=0-15 --export=ALL,WORK=/shared/work slurm_convert.sbatch)
#   sbatch --dependency=afterok:$jid --export=ALL,WORK=/shared/work,OUT=/shared/dataset,MERGE=1 slurm_convert.sbatch
#
# WORK (the plan and the parts) and the inputs must be on storage every node
# mounts at the same path. A failed or preempted task is rerun with
# `sbatch --array=<its ids> ...` (or by Slurm itself with --requeue); a part
# already complete for the plan is kept, a half-written one never counts.
# POINTAO names the binary if it is not on PATH.
#SBATCH --job-name=pointao-convert
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --output=pointao-%A_%a.out
set -euo pipefail
: "${WORK:?set WORK to the folder holding plan.json}"
POINTAO=${POINTAO:-pointao}
plan="$WORK/plan.json"
subsets=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["subsets"])' "$plan")
part() { printf '%s/part-%05d' "$WORK" "$1"; }

if [ "${MERGE:-0}" = 1 ]; then
    : "${OUT:?set OUT to the dataset folder to write}"
    parts=()
    for ((i = 0; i < subsets; i++)); do parts+=("$(part "$i")"); done
    exec "$POINTAO" merge -q --plan "$plan" -o "$OUT" --threads "${SLURM_CPUS_PER_TASK:-$(nproc)}" "${parts[@]}"
fi

: "${SLURM_ARRAY_TASK_ID:?submit with --array=0-$((subsets - 1))}"
# --force: a part of an older plan at this path is replaced; one complete for this plan is kept.
exec "$POINTAO" convert -q --force --plan "$plan" --subset "$SLURM_ARRAY_TASK_ID" \
    --threads "${SLURM_CPUS_PER_TASK:-$(nproc)}" -o "$(part "$SLURM_ARRAY_TASK_ID")"
