#!/usr/bin/env bash
# The image model's CPU recipe (docs/training.md, "The PyTorch recipe"), from what the repository holds:
# the committed point-cloud autoencoder (models/tmnet-lite-ae.tmw) gives the frozen deformation decoder
# and the latent targets; ResNet-18 learns to regress those latents from images (three learning-rate
# phases); the stage-1 error estimator then learns on the frozen deformation; the result is exported
# as a two-stage model (stage 2's estimator starts from stage 1's, as in the authors' code).
#
# Every phase stops at a global step, so running the script again after any interruption resumes the
# phase that was running (each phase resumes from <run>/state.pt) and skips the finished ones.
#
#   bash train/torch/recipe.sh DATASET RUNROOT            # e.g. ~/.cache/tmnet-lite/datasets/v1 ~/.cache/tmnet-lite/torch
#
# Environment: TMNET_WEIGHTS (default: tmnet-weights on PATH), LT_STEPS="A,B,C" (phase ends, default
# 1800,2800,3300), LT_LR="1e-3,3e-4,1e-4", EST_STEPS (default 600), THREADS (default 2).
set -euo pipefail
D=${1:?dataset directory}
R=${2:?run root}
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
P="$here/tmnet_train.py"
W=${TMNET_WEIGHTS:-tmnet-weights}
IFS=, read -r s1 s2 s3 <<< "${LT_STEPS:-1800,2800,3300}"
IFS=, read -r l1 l2 l3 <<< "${LT_LR:-1e-3,3e-4,1e-4}"
EST=${EST_STEPS:-600}
TH=${THREADS:-2}
mkdir -p "$R"

[ -f "$R/ae.safetensors" ] || "$W" export "$repo/models/tmnet-lite-ae.tmw" -o "$R/ae.safetensors"

lt() { # phase end-step lr
    python3 "$P" latent --data "$D" --run "$R/lt" --init "$R/ae.safetensors" --batch 32 --aug 1 \
        --lr "$2" --steps "$1" --val-every 300 --threads "$TH" 2>&1 | tee -a "$R/lt.log"
}
lt "$s1" "$l1"
lt "$s2" "$l2"
lt "$s3" "$l3"

python3 "$P" estimate --data "$D" --run "$R/es" --init "$R/lt" --est-fourier 6 --batch 16 \
    --steps "$EST" --threads "$TH" 2>&1 | tee -a "$R/es.log"

python3 "$P" export --run "$R/lt" --out "$R/lt-d1.safetensors" --heads deform1 --name tmnet-lite-lt-deform1
"$W" convert "$R/lt-d1.safetensors" -o "$R/lt-d1.tmw" --dtype f16
echo "deform-only model: $R/lt-d1.tmw; export the full model with"
echo "  python3 $P export --run $R/es --out $R/es.safetensors --stages 2 --estimate2-from-estimate1 --tau T1,T2"
echo "after choosing T1,T2 on validation (docs/training.md)."
