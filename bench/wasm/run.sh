#!/usr/bin/env bash
# The wasm part of bench/run.sh: builds our module (simd128, wasm-bindgen --target nodejs) into
# bench/wasm/pkg, installs onnxruntime-web from bench/wasm/package-lock.json, runs bench.mjs.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
OUT="${BENCH_OUT:-$ROOT/bench/out}"
# shellcheck source=../../scripts/lib-wasm.sh
source "$ROOT/scripts/lib-wasm.sh"
ensure_wasm_target
ensure_wasm_bindgen_cli
TDIR="$WASM_BASE/wasm-simd"
log "cargo build -p tmnet-lite-wasm (simd128)"
(cd "$ROOT" && RUSTFLAGS="-C target-feature=+simd128" cargo build -q -p tmnet-lite-wasm --lib --release --target "$WASM_TARGET" --target-dir "$TDIR")
wasm-bindgen "$TDIR/$WASM_TARGET/release/tmnet_lite_wasm.wasm" --target nodejs --out-dir "$HERE/pkg" --out-name tmnet_lite_wasm
(cd "$HERE" && if [ ! -d node_modules/onnxruntime-web ]; then npm ci --no-audit --no-fund >&2; fi)
node "$HERE/bench.mjs" "$OUT"
