#!/usr/bin/env bash
# wasm suite, on wasm32 under Node:
#  1. natively: a subset of the core's tests and the native mesh of the seeded test model + image;
#  2. wasm-bindgen-test (+simd128 build): the same core subset (kernels vs scalar references on
#     every ISA of the build, weights format, sampling, reconstruction), the bindings (JS errors for
#     bad input, no traps) and native-vs-wasm mesh equality;
#  3. wasm-bindgen-test (+simd128,+relaxed-simd build): the core subset only (wasm/tests/core.rs:
#     kernels vs references with the relaxed multiply-add, a whole reconstruction), plus whether
#     this engine fuses f32x4.relaxed_madd (printed);
#  4. the shipped modules (relaxed, simd and baseline; wasm-opt'd and checked against the
#     unoptimised ones where wasm-opt can read them): each reconstructs the native mesh (same faces,
#     vertices within 1e-4), and sizes stay within the budget (400 KB gzipped, without weights).
# Node runs relaxed-simd modules with the flags scripts/lib-wasm.sh finds (Node 20:
# --experimental-wasm-relaxed-simd; passed to wasm-bindgen-test-runner through NODE_ARGS).
# Installs the wasm32 target and wasm-bindgen-cli (exactly the Cargo.lock version) when missing.
# TMNET_WASM_FULL=1 also runs step 2 for the baseline (non-SIMD) build, and every wasm test (not only
# the core subset) for the relaxed build.
set -euo pipefail
source "$(dirname "$0")/lib-wasm.sh"
cd "$ROOT"
export CARGO_TERM_COLOR=never

ensure_wasm_target
ensure_wasm_bindgen_cli
command -v node >/dev/null || die "node is needed to run the wasm tests (Debian: apt-get install nodejs)"

NATIVE_MESH="$WASM_BASE/tmnet-wasm-native-mesh.bin"
mkdir -p "$WASM_BASE"
log "native: cargo test -p tmnet-lite-wasm --test native --test core (writes $NATIVE_MESH)"
TMNET_NATIVE_MESH="$NATIVE_MESH" cargo test -q -p tmnet-lite-wasm --test native --test core

# run_wasm_tests FLAVOUR [CARGO TEST SELECTION...] (default: --tests)
run_wasm_tests() {
  local flavour="$1" flags node_args=""
  shift
  flags="$(flavour_rustflags "$flavour")"
  [ $# -gt 0 ] || set -- --tests
  if [ "$flavour" = relaxed ]; then
    ensure_node_relaxed_flags
    if [ "$NODE_RELAXED_FLAGS" = unsupported ]; then
      log "wasm32 ($flavour): skipped, node $(node --version) cannot run relaxed-simd modules"
      return 0
    fi
    node_args="$NODE_RELAXED_FLAGS"
  fi
  log "wasm32 ($flavour): cargo test -p tmnet-lite-wasm --target $WASM_TARGET $* under Node${node_args:+ ($node_args)}"
  # No debuginfo in the test profile: faster to link and to post-process; opt-level 1 (the
  # tests are small, the builds are most of this suite's time; results are the same at every
  # level, as Rust does not reassociate or contract floating point). Same target dir as the
  # release build of this flavour (scripts/lib-wasm.sh), so build scripts and proc macros are shared.
  TMNET_NATIVE_MESH="$NATIVE_MESH" \
  CARGO_PROFILE_TEST_DEBUG=false \
  CARGO_PROFILE_TEST_OPT_LEVEL=1 \
  CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner \
  WASM_BINDGEN_TEST_TIMEOUT=300 \
  NODE_ARGS="$node_args" \
  RUSTFLAGS="$flags" \
    cargo test -p tmnet-lite-wasm --target "$WASM_TARGET" "$@" --target-dir "$WASM_BASE/wasm-$flavour" -- --nocapture
}

run_wasm_tests simd
if [ "${TMNET_WASM_FULL:-0}" = 1 ]; then
  run_wasm_tests nosimd
  run_wasm_tests relaxed
else
  run_wasm_tests relaxed --test core
fi

build_demo
for flavour in relaxed simd nosimd; do
  if [ "$flavour" = relaxed ] && [ "$NODE_RELAXED_FLAGS" = unsupported ]; then
    log "compare-native: relaxed skipped (node $(node --version) cannot run relaxed-simd modules)"
    continue
  fi
  node_for "$flavour" "$ROOT/scripts/wasm-tool.mjs" compare-native "$PKG/$flavour" "$NATIVE_MESH"
done
log "wasm suite passed"
