#!/usr/bin/env bash
# Regenerate weights-tool/tests/fixtures/trainer_run/: a real checkpoint of our own trainer
# (tmnet-lite-train, burn 0.22) and the trainer's own export of it, for tests/trainer.rs.
#
#     bash weights-tool/tests/gen_trainer_fixture.sh
#
# The architecture is tiny (ResNet widths 2/4/8/16, latent 8, heads 12-6, 64-pixel input) so the
# files stay around 100 KB (model.bpk pads every tensor to 256 bytes). The run trains 2 + 1 + 1 steps (subnet 1, 2, 3) on the built-in
# procedural data, so every batch norm has moved off its initial statistics and all three stages
# count as trained. `start` cannot set the ResNet widths, so the script writes config.json itself
# and uses `resume` (which reads it). The export is f32 with --recalibrate 0, so it folds exactly
# the statistics stored in ckpt/model.bpk. The committed trainer_export_f32.tmw predates issue #24:
# the trainer then folded batch norm in f32 with its own code, and tests/trainer.rs measures the
# tool's f64 fold against it. `train export` now calls the tool's convert_trainer, so a regenerated
# file is the tool's conversion itself (the test's rounding bounds then hold trivially).
#
# Environment: TRAIN_BIN (a built tmnet-lite-train; default: build it in $CARGO_TARGET_DIR, or
# /root/.cache/tmnet-lite/target-train).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="$here/fixtures/trainer_run"
if [ -z "${TRAIN_BIN:-}" ]; then
    export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/root/.cache/tmnet-lite/target-train}"
    (cd "$root" && cargo build --release -p tmnet-lite-train --bin tmnet-lite-train)
    TRAIN_BIN="$CARGO_TARGET_DIR/release/tmnet-lite-train"
fi
run="$(mktemp -d)/tiny"
mkdir -p "$run"
cat >"$run/config.json" <<'EOF'
{
  "arch": { "input_size": 64, "latent": 8, "head_widths": [12, 6], "enc_widths": [2, 4, 8, 16] },
  "schedule": [
    { "kind": "subnet1", "steps": 2, "lr": 0.002, "lr_drops": [] },
    { "kind": "subnet2", "steps": 1, "lr": 0.002, "lr_drops": [] },
    { "kind": "subnet3", "steps": 1, "lr": 0.002, "lr_drops": [] }
  ],
  "weights": { "s1_err": 1.0, "s1_edge": 0.05, "s1_smooth": 5e-7, "s1_normal": 0.001, "s2_err": 1.0,
               "s2_normal": 0.005, "s2_edge": 0.05, "s2_smooth": 2e-7, "s3_boundary": 0.5, "s3_disp": 0.2 },
  "batch": 2,
  "gt_points": 300,
  "samples": 300,
  "prune_samples": 600,
  "tau": [0.1, 0.05],
  "seed": 6185,
  "data": "synthetic:4",
  "categories": [],
  "max_views": 0,
  "ckpt_every": 100,
  "val_every": 100,
  "val_shapes": 1,
  "log_every": 1
}
EOF
"$TRAIN_BIN" resume --run-dir "$run" --threads 1
"$TRAIN_BIN" export --run-dir "$run" --out "$run/trainer_export_f32.tmw" --dtype f32 --recalibrate 0
rm -rf "$out"
mkdir -p "$out/ckpt"
cp "$run/config.json" "$out/"
cp "$run/ckpt/model.bpk" "$run/ckpt/state.json" "$out/ckpt/"
cp "$run/trainer_export_f32.tmw" "$out/"
rm -rf "$(dirname "$run")"
ls -l "$out" "$out/ckpt"
