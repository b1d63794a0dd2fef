#!/usr/bin/env bash
# wasm suite: the core (a representative subset of its tests) and the bindings on wasm32 under Node
# via wasm-bindgen-test, for the +simd128 build and the baseline build; native-vs-wasm mesh
# equality; and the size of the shipped module (budget: 400 KB gzipped, without weights).
# Installs the wasm32 target and wasm-bindgen-cli (exactly the Cargo.lock version) when missing.
# QUICK=1 skips the baseline (non-SIMD) test run.
set -euo pipefail
source "$(dirname "$0")/lib-wasm.sh"
cd "$ROOT"
export CARGO_TERM_COLOR=never

ensure_wasm_target
ensure_wasm_bindgen_cli
command -v node >/dev/null || die "node is needed to run the wasm tests (Debian: apt-get install nodejs)"

# Native half of the comparison: writes the mesh the wasm tests compare with.
NATIVE_MESH="$WASM_BASE/tmnet-wasm-native-mesh.bin"
mkdir -p "$WASM_BASE"
log "native: cargo test -p tmnet-lite-wasm (writes $NATIVE_MESH)"
TMNET_NATIVE_MESH="$NATIVE_MESH" cargo test -q -p tmnet-lite-wasm --test native --test core

run_wasm_tests() {
  local flavour="$1" flags="$2"
  log "wasm32 ($flavour): cargo test -p tmnet-lite-wasm --target $WASM_TARGET under Node"
  # No debuginfo in the test profile: faster to link and to post-process. Same target dir as the
  # release build of this flavour (scripts/lib-wasm.sh), so build scripts and proc macros are shared.
  TMNET_NATIVE_MESH="$NATIVE_MESH" \
  CARGO_PROFILE_TEST_DEBUG=false \
  CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner \
  WASM_BINDGEN_TEST_TIMEOUT=300 \
  RUSTFLAGS="$flags" \
    cargo test -p tmnet-lite-wasm --target "$WASM_TARGET" --tests --target-dir "$WASM_BASE/wasm-$flavour"
}

run_wasm_tests simd "-C target-feature=+simd128"
if [ "${QUICK:-0}" != 1 ]; then
  run_wasm_tests nosimd ""
fi

# The shipped module: both flavours (each wasm-opt'd module checked against the unoptimised one),
# sizes against the budget.
build_demo
log "wasm suite passed"
