#!/usr/bin/env bash
# The image model's CPU recipe (docs/training.md, "The PyTorch recipe"), from what the repository holds:
# the committed point-cloud autoencoder (models/tmnet-lite-ae.tmw) gives the frozen deformation decoder
# and the latent targets; ResNet-18 learns to regress those latents from images (three learning-rate
# phases); ResNet-18 and the deformation decoder are then fine-tuned end to end on the Chamfer loss
# of the vertices and of surface samples (the evaluation samples the surface), batch norm frozen to
# its running statistics (the function trained is the one that ships), the decoder at a tenth of the
# encoder's learning rate, in two phases; the stage-1 error estimator then
# learns on the frozen, fine-tuned deformation; the result is exported as a two-stage model (stage
# 2's estimator starts from stage 1's, as in the authors' code).
#
# Every phase stops at a global step, so running the script again after any interruption resumes the
# phase that was running (each phase resumes from <run>/state.pt) and skips the finished ones.
#
#   bash train/torch/recipe.sh DATASET RUNROOT            # e.g. ~/.cache/tmnet-lite/datasets/v1 ~/.cache/tmnet-lite/torch
#
# Environment: TMNET_WEIGHTS (default: tmnet-weights on PATH), LT_STEPS="A,B,C" (phase ends, default
# 1800,2800,3300), LT_LR="1e-3,3e-4,1e-4", FT_STEPS="A,B" (default 900,1350), FT_LR="1e-4,3e-5",
# EST_STEPS (default 900), THREADS (default 2).
set -euo pipefail
D=${1:?dataset directory}
R=${2:?run root}
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
P="$here/tmnet_train.py"
W=${TMNET_WEIGHTS:-tmnet-weights}
IFS=, read -r s1 s2 s3 <<< "${LT_STEPS:-1800,2800,3300}"
IFS=, read -r l1 l2 l3 <<< "${LT_LR:-1e-3,3e-4,1e-4}"
IFS=, read -r f1 f2 <<< "${FT_STEPS:-900,1350}"
IFS=, read -r fl1 fl2 <<< "${FT_LR:-1e-4,3e-5}"
EST=${EST_STEPS:-900}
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

ft() { # phase end-step lr
    python3 "$P" finetune --data "$D" --run "$R/ft" --init "$R/lt" --batch 32 --aug 1 --freeze-bn \
        --w-sample 1 --head-lr-scale 0.1 --lr "$2" --steps "$1" --val-every 150 --threads "$TH" 2>&1 | tee -a "$R/ft.log"
}
ft "$f1" "$fl1"
ft "$f2" "$fl2"

python3 "$P" estimate --data "$D" --run "$R/es-ft" --init "$R/ft" --est-fourier 6 --batch 16 \
    --steps "$EST" --threads "$TH" 2>&1 | tee -a "$R/es-ft.log"

python3 "$P" export --run "$R/ft" --out "$R/ft-d1.safetensors" --heads deform1 --name tmnet-lite-ft-deform1
"$W" convert "$R/ft-d1.safetensors" -o "$R/ft-d1.tmw" --dtype f16
echo "deform-only model: $R/ft-d1.tmw; export the full model with"
echo "  python3 $P export --run $R/es-ft --out $R/es-ft.safetensors --stages 2 --estimate2-from-estimate1 --tau T1,T2"
echo "after choosing T1,T2 on validation (docs/training.md)."
