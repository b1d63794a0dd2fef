#!/usr/bin/env bash
# Front-end parity suite (run by scripts/test.sh after the C and wasm suites; also runs on its own):
# one bundled example image (examples/images/chair.png) through the CLI, the C API and the wasm
# build gives identical OBJ bytes. Every front end frames the image with the core's framing
# (tmnet_lite::framing: the silhouette from the alpha channel, crop, centre, composite) and runs the
# default model with the default options on the generic kernels and one thread: the one ISA every
# front end has (the native AVX2 / AVX-512 and wasm simd128 kernels agree with it to about 1e-4, not
# bit for bit; scripts/test-wasm.sh checks that).
#
#  1. CLI: `cargo test -p tmnet-lite-cli --test parity` runs `tmnet-lite reconstruct`, checks its OBJ
#     against the core called directly and writes it to $OUT/cli.obj (scripts/test.sh's native step
#     already ran it with TMNET_PARITY_DIR=$OUT; it is only run here when that file is missing);
#  2. C: examples/c/reconstruct.c (release static library) on the same image as a PAM;
#  3. wasm: the built web/pkg modules (baseline and simd; relaxed where Node runs it) in Node,
#     scripts/wasm-tool.mjs parity.
# Skipped (exit 0, with a note) when models/tmnet-lite-default.tmw is absent.
set -euo pipefail
source "$(dirname "$0")/lib-wasm.sh"
cd "$ROOT"
export CARGO_TERM_COLOR=never
TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
OUT="${TMNET_PARITY_DIR:-$TARGET_DIR/parity}"
MODEL="$ROOT/models/tmnet-lite-default.tmw"
IMAGE="$ROOT/examples/images/chair.png"
fail() { echo "test-parity: FAIL: $*" >&2; exit 1; }

if [ ! -f "$MODEL" ]; then
  echo "test-parity: skipped (no $MODEL)"
  exit 0
fi
mkdir -p "$OUT"

# 1. The CLI.
if [ ! -s "$OUT/cli.obj" ] || [ "$OUT/cli.obj" -ot "$MODEL" ]; then
  log "cli: cargo test -p tmnet-lite-cli --test parity (writes $OUT/cli.obj)"
  TMNET_PARITY_DIR="$OUT" cargo test -q -p tmnet-lite-cli --test parity
fi
[ -s "$OUT/cli.obj" ] || fail "no $OUT/cli.obj from the CLI's parity test"
echo "cli: $(grep -c '^f ' "$OUT/cli.obj") faces, $(wc -c <"$OUT/cli.obj") OBJ bytes ($OUT/cli.obj)"

# 2. The C API.
cargo build -q --release -p tmnet-lite-capi --lib
cargo build -q --profile test -p tmnet-lite-capi --examples
"$TARGET_DIR/debug/examples/png_to_pam" "$IMAGE" "$OUT/chair.pam" >/dev/null
make -s -C examples/c SKIP_CARGO=1 TARGET_DIR="$TARGET_DIR" BUILD="$OUT/c"
"$OUT/c/reconstruct" "$MODEL" "$OUT/chair.pam" "$OUT/c.obj" --isa generic --threads 1 >"$OUT/c.log" ||
  { cat "$OUT/c.log" >&2; fail "the C example failed"; }
grep -q '^mask_source 2$' "$OUT/c.log" || fail "the C API did not take the silhouette from the alpha channel"
cmp -s "$OUT/cli.obj" "$OUT/c.obj" || fail "the C API's OBJ ($OUT/c.obj) differs from the CLI's ($OUT/cli.obj)"
echo "c api: OBJ identical to the CLI's"

# 3. The wasm build (built by scripts/test-wasm.sh; built here when missing).
[ -f "$PKG/nosimd/tmnet_lite_wasm.js" ] && [ -f "$PKG/simd/tmnet_lite_wasm.js" ] || build_demo
for flavour in nosimd simd relaxed; do
  [ -f "$PKG/$flavour/tmnet_lite_wasm.js" ] || fail "no web/pkg/$flavour"
  if [ "$flavour" = relaxed ]; then
    ensure_node_relaxed_flags
    if [ "$NODE_RELAXED_FLAGS" = unsupported ]; then
      echo "wasm ($flavour): skipped, node $(node --version) cannot run relaxed-simd modules"
      continue
    fi
  fi
  node_for "$flavour" scripts/wasm-tool.mjs parity "$PKG/$flavour" "$MODEL" "$OUT/chair.pam" "$OUT/wasm-$flavour.obj"
  cmp -s "$OUT/cli.obj" "$OUT/wasm-$flavour.obj" || fail "the wasm ($flavour) OBJ ($OUT/wasm-$flavour.obj) differs from the CLI's"
  echo "wasm ($flavour): OBJ identical to the CLI's"
done
echo "test-parity: CLI, C API and wasm give identical OBJ bytes for $(basename "$IMAGE")"
