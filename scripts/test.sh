#!/usr/bin/env bash
# Builds and runs every test suite: native, no_std, wasm (Node), browser (headless Chromium), C, and
# the front-end parity check (CLI, C API and wasm give the same mesh bytes).
# Installs what it needs on a fresh Debian machine (rustup targets, wasm-bindgen-cli pinned to
# Cargo.lock, Debian and npm packages). Usage: bash scripts/test.sh [--quick]
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
export CARGO_TERM_COLOR=never
export TMNET_SHARED="${TMNET_SHARED:-$ROOT/../shared}"
QUICK=0
[ "${1:-}" = "--quick" ] && QUICK=1

step() { echo; echo "==== $* ($(date +%T))"; }
have_member() { grep -q "\"$1\"" Cargo.toml; }

step "toolchain"
rustup target add wasm32-unknown-unknown thumbv7em-none-eabihf >/dev/null 2>&1 || rustup target add wasm32-unknown-unknown thumbv7em-none-eabihf
rustc --version

step "native tests, with the trainer (--features train)"
# One cargo invocation for every native suite, the trainer's included: a second invocation with
# another package set or feature set rebuilds the crates whose features unify differently (the
# core, the CLI, image, clap, ...), which cost minutes on CI. burn is only ever built here. The
# trainer's suites: trainer/core equivalence, recalibration, and the smoke test (50 steps on the
# built-in procedural data through `tmnet-lite train`, killed and resumed, exported, an example
# image reconstructed with the export). The wasm package's native tests run in
# scripts/test-wasm.sh (they write the mesh the wasm build is compared against).
# The CLI's parity test (cli/tests/parity.rs) writes its OBJ for scripts/test-parity.sh.
SMOKE_REPORT="$ROOT/target/train-smoke.txt"
PARITY_DIR="${CARGO_TARGET_DIR:-$ROOT/target}/parity"
rm -f "$SMOKE_REPORT" "$PARITY_DIR/cli.obj"
TMNET_PARITY_DIR="$PARITY_DIR" TMNET_SMOKE_REPORT="$SMOKE_REPORT" cargo test -p tmnet-lite -p tmnet-lite-tests -p tmnet-lite-weights -p tmnet-lite-fsio -p tmnet-lite-data -p tmnet-lite-eval \
  -p tmnet-lite-capi -p tmnet-lite-cli -p tmnet-lite-train --features tmnet-lite-cli/train 2>&1 | tail -n 400
[ -s "$SMOKE_REPORT" ] || { echo "the training smoke test did not run (no $SMOKE_REPORT)"; exit 1; }
echo "training smoke test: $(cat "$SMOKE_REPORT")"
# The kernel benchmark (`cargo bench -p tmnet-lite --bench kernels`) is not a test target: type-check
# it so an API change cannot leave it broken.
cargo check -q -p tmnet-lite --benches
# The invocation above unifies the core's features over every package, so the dev-dependencies'
# `internals` (the unstable kernels/SIMD/stages API of the tests and benches) is on for the front
# ends too. Check their libraries and binaries alone, on the core's public facade.
cargo check -q -p tmnet-lite-cli -p tmnet-lite-wasm -p tmnet-lite-capi -p tmnet-lite-eval -p tmnet-lite-data -p tmnet-lite-weights -p tmnet-lite-bench-segment

step "core without std: thumbv7em-none-eabihf and wasm32"
cargo build -p tmnet-lite --no-default-features --target thumbv7em-none-eabihf
cargo build -p tmnet-lite --no-default-features --target wasm32-unknown-unknown
RUSTFLAGS="-C target-feature=+simd128" cargo build -p tmnet-lite --no-default-features --target wasm32-unknown-unknown --target-dir target/simd128
# A bare-metal binary (panic handler, bump allocator, `_start`) that parses a model, builds an
# Engine, frames an image and reconstructs: linking it proves the whole engine builds without std.
cargo build --manifest-path tests/ensure-no-std/Cargo.toml --target thumbv7em-none-eabihf --release \
  --target-dir "${CARGO_TARGET_DIR:-$ROOT/target}/ensure-no-std"

# test-parity.sh last: it compares the CLI's, the C API's and the wasm build's meshes, reusing what
# the other suites built.
for s in scripts/test-c.sh scripts/test-wasm.sh scripts/test-browser.sh scripts/test-parity.sh; do
  step "$s"
  QUICK=$QUICK bash "$s"
done
step "all suites passed"
