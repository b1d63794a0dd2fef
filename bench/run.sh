#!/usr/bin/env bash
# The performance harness of issue #10, one command: `bash bench/run.sh` (docs/performance.md).
#
# 1. builds the Rust side (tests/examples/bench_engine.rs, release, no target-cpu flags: the
#    kernels pick AVX-512 / AVX2 at run time) and writes the authors' configuration with the
#    deterministic test weights as .tmw (f32 and f16) plus the golden encoder input;
# 2. exports the same weights (tests/gen/detweights.py, bit-identical) to ONNX (bench/peer.py);
# 3. runs ours and ONNX Runtime (1 and 2 threads) side by side, best of rounds (bench/run.py),
#    and prints the ratio, GFLOP/s and peak-RSS tables;
# 4. runs the wasm comparison in Node (bench/wasm/, onnxruntime-web pinned in its package-lock).
#
# Needs: cargo, python3 with torch, numpy, onnx, onnxruntime (pip install torch numpy onnx
# onnxruntime); for step 4 node >= 18 and npm, the wasm32-unknown-unknown target and
# wasm-bindgen-cli (scripts/lib-wasm.sh installs them).
# Environment: BENCH_ROUNDS (3), BENCH_REPS (5), BENCH_WASM=0 to skip step 4, CARGO_TARGET_DIR.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(dirname "$HERE")"
OUT="${BENCH_OUT:-$HERE/out}"
TARGET="${CARGO_TARGET_DIR:-$ROOT/target}"
mkdir -p "$OUT"
cd "$ROOT"

python3 -c 'import torch, numpy, onnx, onnxruntime' 2>/dev/null || {
  echo "[bench] python3 needs torch, numpy, onnx and onnxruntime: pip install torch numpy onnx onnxruntime" >&2
  exit 1
}

echo "[bench] building bench_engine (release)" >&2
cargo build --release -q -p tmnet-lite-tests --example bench_engine
BIN="$TARGET/release/examples/bench_engine"

if [ ! -f "$OUT/authors_f32.tmw" ] || [ ! -f "$OUT/input.f32" ]; then
  echo "[bench] writing the authors' configuration with the deterministic weights" >&2
  "$BIN" prepare "$OUT" >&2
fi
if [ ! -f "$OUT/encoder.onnx" ] || [ ! -f "$OUT/mlp_deform1_folded.onnx" ]; then
  echo "[bench] exporting the same weights to ONNX" >&2
  python3 -W ignore "$HERE/peer.py" "$OUT"
fi

BENCH_BIN="$BIN" BENCH_OUT="$OUT" python3 -W ignore "$HERE/run.py"

if [ "${BENCH_WASM:-1}" != 0 ]; then
  bash "$HERE/wasm/run.sh"
fi
