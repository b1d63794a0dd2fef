#!/usr/bin/env bash
# The image model's CPU recipe (docs/training.md, "The PyTorch recipe"), from what the repository holds:
# the committed point-cloud autoencoder (models/tmnet-lite-ae.tmw) gives the frozen deformation decoder
# and the latent targets; ResNet-18 learns to regress those latents from images (three learning-rate
# phases); the stage-1 error estimator then learns on the frozen deformation (two learning-rate
# phases); the result is exported as a two-stage model (stage 2's estimator starts from stage 1's,
# as in the authors' code). This is how the shipped default was made (sessions 11-13; session 13
# added stage 2: `D2_STEPS=1031,1500 E2_STEPS=600,600` reproduces its schedule). Since session 15 the
# committed autoencoder is `ae3` (test F@2 0.782 vs ae1's 0.680; `git show 3bc2d72:models/tmnet-lite-ae.tmw`
# is ae1), so a run builds on it. The session-16 default is the warm-started run on ae3 that
# docs/training.md ("The image model on ae3") lists command by command (LT_ENCODER below covers its
# latent phases; its estimator and stage-2 phases start from the previous file's heads, --init-heads).
#
# Optional (FT_STEPS set): between the two, ResNet-18 and the deformation decoder are fine-tuned
# end to end on the Chamfer loss of the vertices and of surface samples, batch norm frozen to its
# running statistics (the function trained is the one that ships), the decoder at a tenth of the
# encoder's learning rate, in two phases; the estimator then learns on the fine-tuned deformation.
# Measured in session 12 (docs/training.md, "End-to-end fine-tune"): 660 steps improved the
# deformation by 2.5 % and left the full model 3.6 % worse, so it is off by default.
#
# Stage 2 (D2_STEPS set, session 13): the authors' subnet 2 on the frozen stage 1. Stage 1 is pruned
# as the core prunes it (estimate1, max e^2 > tau1 / 10, the authors' cleanup), deform2 learns
# V2 = V1 + deform2([V1 ; z]) on the Chamfer loss of the kept surface's samples, then estimate2
# (started from estimate1) learns the distances of V2's kept surface (E2_STEPS); the export is then
# a true two-stage model.
#
# Every phase stops at a global step, so running the script again after any interruption resumes the
# phase that was running (each phase resumes from <run>/state.pt) and skips the finished ones.
#
#   bash train/torch/recipe.sh DATASET RUNROOT            # e.g. ~/.cache/tmnet-lite/datasets/v1 ~/.cache/tmnet-lite/torch
#
# Environment: LT_ENCODER=MODEL.tmw (warm start: ResNet-18 from that file, e.g. the shipped
# models/tmnet-lite-default.tmw, its fc refitted to the new latents, batch norm frozen; session 16:
# LT_ENCODER=models/tmnet-lite-default.tmw LT_STEPS=1500,2400,2400 LT_LR=3e-4,1e-4,1e-4; unset: from
# scratch), TMNET_WEIGHTS (default: tmnet-weights on PATH), LT_STEPS="A,B,C" (phase ends, default
# 1800,2800,3300), LT_LR="1e-3,3e-4,1e-4", EST_STEPS="A,B" (default 600,1200), EST_LR="1e-3,3e-4",
# FT_STEPS="A,B" (unset: no fine-tune; e.g. 900,1350), FT_LR="1e-4,3e-5", D2_STEPS="A,B" (unset: no
# trained stage 2; e.g. 1500,2000), D2_LR="3e-4,1e-4", E2_STEPS="A,B" (default 600,1200), E2_LR
# (default EST_LR), TAU (the thresholds stage 2 trains and exports with, default 0.1,0.05), THREADS
# (default 2); R3_STEPS=N (with D2_STEPS: the boundary refinement, the authors' subnet 3, N steps
# at R3_LR, default 1e-4, loss weights R3_WB / R3_WD, default the authors' 0.5 / 0.2).
set -euo pipefail
D=${1:?dataset directory}
R=${2:?run root}
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
P="$here/tmnet_train.py"
W=${TMNET_WEIGHTS:-tmnet-weights}
IFS=, read -r s1 s2 s3 <<< "${LT_STEPS:-1800,2800,3300}"
IFS=, read -r l1 l2 l3 <<< "${LT_LR:-1e-3,3e-4,1e-4}"
IFS=, read -r e1 e2 <<< "${EST_STEPS:-600,1200}"
IFS=, read -r el1 el2 <<< "${EST_LR:-1e-3,3e-4}"
TH=${THREADS:-2}
mkdir -p "$R"

[ -f "$R/ae.safetensors" ] || "$W" export "$repo/models/tmnet-lite-ae.tmw" -o "$R/ae.safetensors"

LT_WARM=()
if [ -n "${LT_ENCODER:-}" ]; then
    # Warm start (session 16): the image encoder of an earlier model file, its last layer refitted by
    # least squares to the new latents; batch norm frozen, since an exported file's batch norms are
    # folded (identity statistics) and batch statistics would change the function.
    [ -f "$R/encoder.safetensors" ] || "$W" export "$LT_ENCODER" -o "$R/encoder.safetensors"
    LT_WARM=(--init-encoder "$R/encoder.safetensors" --refit-fc 2 --freeze-bn)
fi
lt() { # phase end-step lr
    python3 "$P" latent --data "$D" --run "$R/lt" --init "$R/ae.safetensors" --batch 32 --aug 1 "${LT_WARM[@]}" \
        --lr "$2" --steps "$1" --val-every 300 --threads "$TH" 2>&1 | tee -a "$R/lt.log"
}
lt "$s1" "$l1"
lt "$s2" "$l2"
lt "$s3" "$l3"

IMG="$R/lt"
if [ -n "${FT_STEPS:-}" ]; then
    IFS=, read -r f1 f2 <<< "$FT_STEPS"
    IFS=, read -r fl1 fl2 <<< "${FT_LR:-1e-4,3e-5}"
    ft() { # phase end-step lr
        python3 "$P" finetune --data "$D" --run "$R/ft" --init "$R/lt" --batch 32 --aug 1 --freeze-bn \
            --w-sample 1 --head-lr-scale 0.1 --lr "$2" --steps "$1" --val-every 150 --threads "$TH" 2>&1 | tee -a "$R/ft.log"
    }
    ft "$f1" "$fl1"
    ft "$f2" "$fl2"
    IMG="$R/ft"
fi
ES="$R/es-$(basename "$IMG")"

es() { # phase end-step lr
    python3 "$P" estimate --data "$D" --run "$ES" --init "$IMG" --est-fourier 6 --batch 16 \
        --lr "$2" --steps "$1" --threads "$TH" 2>&1 | tee -a "$ES.log"
}
es "$e1" "$el1"
es "$e2" "$el2"

TAU=${TAU:-0.1,0.05}
if [ -n "${D2_STEPS:-}" ]; then
    IFS=, read -r d1 d2 <<< "$D2_STEPS"
    IFS=, read -r dl1 dl2 <<< "${D2_LR:-3e-4,1e-4}"
    IFS=, read -r g1 g2 <<< "${E2_STEPS:-600,1200}"
    IFS=, read -r gl1 gl2 <<< "${E2_LR:-$el1,$el2}"
    D2="$R/d2-$(basename "$ES")"
    E2="$R/e2-$(basename "$ES")"
    deform2_phase() { # end-step lr
        python3 "$P" deform2 --data "$D" --run "$D2" --init "$ES" --batch 16 --tau "$TAU" \
            --lr "$2" --steps "$1" --val-every 100 --threads "$TH" 2>&1 | tee -a "$D2.log"
    }
    estimate2_phase() { # end-step lr
        python3 "$P" estimate2 --data "$D" --run "$E2" --init "$D2" --batch 16 --tau "$TAU" \
            --lr "$2" --steps "$1" --threads "$TH" 2>&1 | tee -a "$E2.log"
    }
    deform2_phase "$d1" "$dl1"
    deform2_phase "$d2" "$dl2"
    estimate2_phase "$g1" "$gl1"
    estimate2_phase "$g2" "$gl2"
    python3 "$P" export --run "$E2" --out "$E2.safetensors" --stages 2 --tau "$TAU"
    "$W" convert "$E2.safetensors" -o "$E2.tmw" --dtype f16
    echo "two-stage model: $E2.tmw (choose tau on validation, docs/training.md)"
    if [ -n "${R3_STEPS:-}" ]; then
        R3="$R/r3-$(basename "$ES")"
        python3 "$P" refine --data "$D" --run "$R3" --init "$E2" --batch 16 --tau "$TAU" \
            --w-boundary "${R3_WB:-0.5}" --w-disp "${R3_WD:-0.2}" --lr "${R3_LR:-1e-4}" --steps "$R3_STEPS" \
            --val-every 100 --threads "$TH" 2>&1 | tee -a "$R3.log"
        python3 "$P" export --run "$R3" --out "$R3.safetensors" --stages 3 --tau "$TAU"
        "$W" convert "$R3.safetensors" -o "$R3.tmw" --dtype f16
        echo "three-stage model: $R3.tmw (compare with $E2.tmw on validation)"
    fi
fi

python3 "$P" export --run "$IMG" --out "$IMG-d1.safetensors" --heads deform1 --name "tmnet-lite-$(basename "$IMG")-deform1"
"$W" convert "$IMG-d1.safetensors" -o "$IMG-d1.tmw" --dtype f16
echo "deform-only model: $IMG-d1.tmw; export the full model with"
echo "  python3 $P export --run $ES --out $ES.safetensors --stages 2 --estimate2-from-estimate1 --tau T1,T2"
echo "after choosing T1,T2 on validation (docs/training.md)."
