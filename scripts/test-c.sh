#!/usr/bin/env bash
# C API suite (run by scripts/test.sh; also runs on its own: bash scripts/test-c.sh).
#
# Builds the tmnet-lite C library (staticlib + cdylib, release) and the helper examples, makes a
# small random-weights model and a raw RGBA image, compiles examples/c/reconstruct.c and
# capi/tests/c/misuse.c with gcc, and runs them
#   * plain (static and shared library),
#   * under AddressSanitizer (C side instrumented, ASAN_OPTIONS=detect_leaks=1),
#   * under valgrind memcheck (--error-exitcode=1 --leak-check=full),
# checking the mesh (counts, indices, the OBJ equal byte for byte to the Rust engine's own output,
# the PLY header). Fails on any error. Installs gcc, make and valgrind with apt-get when missing.
# The header drift check is `cargo test -p tmnet-lite-capi --test header` (in the workspace tests).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
export CARGO_TERM_COLOR=never
SHARED="${TMNET_SHARED:-$ROOT/../shared}"
TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
LIBDIR="$TARGET_DIR/release"
OUT="$TARGET_DIR/c-api-test"
START=$(date +%s)

step() { echo "---- $* ($(( $(date +%s) - START ))s)"; }
die() { echo "test-c: FAIL: $*" >&2; exit 1; }

# ---- tools -------------------------------------------------------------------------------------
APT_UPDATED=0
need() {
  local cmd=$1 pkg=$2
  command -v "$cmd" >/dev/null 2>&1 && return 0
  echo "installing $pkg (for $cmd)"
  if [ "$APT_UPDATED" = 0 ]; then apt-get update -qq; APT_UPDATED=1; fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$pkg" >/dev/null
}
need gcc gcc
need make make
need valgrind valgrind
# AddressSanitizer's runtime ships with Debian's gcc (libasan); check that it links.
echo 'int main(void){return 0;}' > /tmp/tmnet-asan-probe.c
if ! gcc -fsanitize=address /tmp/tmnet-asan-probe.c -o /tmp/tmnet-asan-probe 2>/dev/null; then
  need_pkg=$(apt-cache search '^libasan[0-9]+$' 2>/dev/null | awk '{print $1}' | sort -V | tail -n1)
  [ -n "$need_pkg" ] || { apt-get update -qq; need_pkg=$(apt-cache search '^libasan[0-9]+$' | awk '{print $1}' | sort -V | tail -n1); }
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$need_pkg" >/dev/null
  gcc -fsanitize=address /tmp/tmnet-asan-probe.c -o /tmp/tmnet-asan-probe || die "gcc -fsanitize=address does not link"
fi
rm -f /tmp/tmnet-asan-probe /tmp/tmnet-asan-probe.c
gcc --version | head -n1
valgrind --version

# ---- build -------------------------------------------------------------------------------------
step "cargo build --release -p tmnet-lite-capi --lib (staticlib, cdylib)"
cargo build --release -p tmnet-lite-capi --lib
[ -f "$LIBDIR/libtmnet_lite_capi.a" ] || die "no $LIBDIR/libtmnet_lite_capi.a"
[ -f "$LIBDIR/libtmnet_lite_capi.so" ] || die "no $LIBDIR/libtmnet_lite_capi.so"
# The helper examples (test model, PNG -> PAM, reference OBJ) in the test profile: `cargo test
# --workspace` (scripts/test.sh) has already built them there, with the dev-dependencies they share
# with the tests, so this is usually a no-op (in release it would rebuild cbindgen and syn).
step "cargo build --profile test -p tmnet-lite-capi --examples (helpers)"
cargo build --profile test -p tmnet-lite-capi --examples
EXDIR="$TARGET_DIR/debug/examples"

rm -rf "$OUT"
mkdir -p "$OUT"

# The ISA the compared runs use: valgrind has no AVX-512, and the reference must use the same one.
if grep -qw avx2 /proc/cpuinfo && grep -qw fma /proc/cpuinfo; then ISA=avx2; else ISA=generic; fi
SEED=7
SAMPLES=1000

step "inputs: test model, sample image, reference OBJ from the Rust engine (isa $ISA)"
"$EXDIR/make_test_model" "$OUT/test.tmw"
IMAGE=""
for cand in "$SHARED/data/images/renders/p2m_chair_0.png" "$ROOT"/examples/images/*.png "$SHARED"/data/images/renders/*.png; do
  if [ -f "$cand" ]; then IMAGE=$cand; break; fi
done
[ -n "$IMAGE" ] || die "no sample PNG (set TMNET_SHARED, or add examples/images/*.png)"
"$EXDIR/png_to_pam" "$IMAGE" "$OUT/input.pam"
"$EXDIR/reference_obj" "$OUT/test.tmw" "$OUT/input.pam" "$OUT/reference.obj" "$SEED" "$SAMPLES" 1 "$ISA"

step "compile with gcc: plain, ASAN, shared library"
ASAN_CFLAGS="-O1 -g -fsanitize=address -fno-omit-frame-pointer"
make -s -C examples/c SKIP_CARGO=1 TARGET_DIR="$TARGET_DIR" BUILD="$OUT/plain"
make -s -C examples/c SKIP_CARGO=1 TARGET_DIR="$TARGET_DIR" BUILD="$OUT/asan" CFLAGS="$ASAN_CFLAGS" LDFLAGS="-fsanitize=address"
make -s -C examples/c SKIP_CARGO=1 TARGET_DIR="$TARGET_DIR" BUILD="$OUT/shared" LINK=shared
C_WARN="-std=c11 -Wall -Wextra -Werror -Icapi/include"
SYS_LIBS="-lpthread -ldl -lm -lrt -lutil"
gcc -O2 -g $C_WARN -o "$OUT/plain/misuse" capi/tests/c/misuse.c "$LIBDIR/libtmnet_lite_capi.a" $SYS_LIBS
gcc $ASAN_CFLAGS $C_WARN -o "$OUT/asan/misuse" capi/tests/c/misuse.c "$LIBDIR/libtmnet_lite_capi.a" $SYS_LIBS
gcc -O2 -g $C_WARN -o "$OUT/plain/leak_canary" capi/tests/c/leak_canary.c "$LIBDIR/libtmnet_lite_capi.a" $SYS_LIBS
gcc $ASAN_CFLAGS $C_WARN -o "$OUT/asan/leak_canary" capi/tests/c/leak_canary.c "$LIBDIR/libtmnet_lite_capi.a" $SYS_LIBS
# The header also compiles as C++ (cpp_compat) when a C++ compiler is present.
if command -v g++ >/dev/null 2>&1; then
  echo '#include "tmnet_lite.h"
int main() { return tmnet_version() == nullptr; }' > "$OUT/cxx.cpp"
  g++ -std=c++11 -Wall -Werror -Icapi/include -o "$OUT/cxx" "$OUT/cxx.cpp" "$LIBDIR/libtmnet_lite_capi.a" $SYS_LIBS
  "$OUT/cxx"
fi

# ---- runners -----------------------------------------------------------------------------------
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:exitcode=86"
VALGRIND=(valgrind -q --error-exitcode=1 --leak-check=full --show-leak-kinds=definite,indirect,possible
  --errors-for-leak-kinds=definite,indirect,possible)

# check_mesh NAME STDOUT OBJ [PLY] [REFERENCE]: counts, index range, OBJ and PLY consistency.
check_mesh() {
  local name=$1 log=$2 obj=$3 ply=${4:-} ref=${5:-}
  local nv nf ov of
  nv=$(awk '$1=="vertices"{print $2}' "$log")
  nf=$(awk '$1=="faces"{print $2}' "$log")
  [ -n "$nv" ] && [ -n "$nf" ] || die "$name: no vertex/face counts in its output"
  [ "$nv" -gt 0 ] && [ "$nf" -gt 0 ] || die "$name: empty mesh ($nv vertices, $nf faces)"
  ov=$(grep -c '^v ' "$obj" || true)
  of=$(grep -c '^f ' "$obj" || true)
  [ "$ov" = "$nv" ] && [ "$of" = "$nf" ] || die "$name: OBJ has $ov v / $of f lines, the API said $nv / $nf"
  awk -v n="$nv" '$1=="f"{for(i=2;i<=4;i++) if($i<1||$i>n){print "bad index " $i; exit 1}}' "$obj" || die "$name: OBJ index out of range"
  if [ -n "$ply" ]; then
    local pv pf
    pv=$(head -c 400 "$ply" | awk '$1=="element"&&$2=="vertex"{print $3}')
    pf=$(head -c 400 "$ply" | awk '$1=="element"&&$2=="face"{print $3}')
    [ "$pv" = "$nv" ] && [ "$pf" = "$nf" ] || die "$name: PLY header says $pv / $pf, the API said $nv / $nf"
  fi
  if [ -n "$ref" ]; then
    cmp -s "$obj" "$ref" || die "$name: OBJ differs from the Rust engine's ($ref)"
  fi
  echo "$name: ok ($nv vertices, $nf faces$([ -n "$ref" ] && echo ', OBJ identical to the engine'"'"'s'))"
}

# run_example NAME WRAPPER... -- ARGS...: run reconstruct, keep its stdout.
run_example() {
  local name=$1; shift
  local wrap=()
  while [ "$1" != "--" ]; do wrap+=("$1"); shift; done
  shift
  local dir="$OUT/run-$name"
  mkdir -p "$dir"
  if ! timeout 600 "${wrap[@]}" "$@" > "$dir/stdout" 2> "$dir/stderr"; then
    cat "$dir/stdout" "$dir/stderr" >&2
    die "$name: exited with an error"
  fi
  if grep -q 'ERROR: \(AddressSanitizer\|LeakSanitizer\)' "$dir/stderr"; then cat "$dir/stderr" >&2; die "$name: sanitizer report"; fi
}

COMPARED=(--isa "$ISA" --threads 1 --seed "$SEED" --samples "$SAMPLES")

# ---- the checkers are live ---------------------------------------------------------------------
# A program that forgets its engine must be reported by both leak checkers: otherwise a clean run
# below would prove nothing about the library's own allocations.
step "leak canary: LeakSanitizer and valgrind must report a forgotten engine"
if "$OUT/asan/leak_canary" "$OUT/test.tmw" 2> "$OUT/canary-asan.stderr"; then die "LeakSanitizer did not report the leaked engine"; fi
grep -q 'ERROR: LeakSanitizer: detected memory leaks' "$OUT/canary-asan.stderr" || { cat "$OUT/canary-asan.stderr" >&2; die "leak canary (ASAN): no leak report"; }
if "${VALGRIND[@]}" "$OUT/plain/leak_canary" "$OUT/test.tmw" 2> "$OUT/canary-valgrind.stderr"; then die "valgrind did not report the leaked engine"; fi
grep -q 'definitely lost' "$OUT/canary-valgrind.stderr" || { cat "$OUT/canary-valgrind.stderr" >&2; die "leak canary (valgrind): no leak report"; }
echo "both leak checkers report the forgotten engine"

# ---- the example -------------------------------------------------------------------------------
step "example, plain (static library)"
d="$OUT/run-plain"
run_example plain env -- "$OUT/plain/reconstruct" "$OUT/test.tmw" "$OUT/input.pam" "$d.obj" --ply "$d.ply" "${COMPARED[@]}"
check_mesh plain "$d/stdout" "$d.obj" "$d.ply" "$OUT/reference.obj"
grep -E '^(isa|total_ms|pruned1|pruned2|refined_vertices) ' "$d/stdout" | tr '\n' ' '; echo

step "example, plain: model from memory, default threads and ISA; shared library"
d="$OUT/run-memory"
run_example memory env -- "$OUT/plain/reconstruct" "$OUT/test.tmw" "$OUT/input.pam" "$d.obj" --from-memory --seed "$SEED" --samples "$SAMPLES"
check_mesh memory "$d/stdout" "$d.obj"
d="$OUT/run-shared"
run_example shared env -- "$OUT/shared/reconstruct" "$OUT/test.tmw" "$OUT/input.pam" "$d.obj" "${COMPARED[@]}"
check_mesh shared "$d/stdout" "$d.obj" "" "$OUT/reference.obj"

step "example under AddressSanitizer"
d="$OUT/run-asan"
run_example asan env -- "$OUT/asan/reconstruct" "$OUT/test.tmw" "$OUT/input.pam" "$d.obj" --ply "$d.ply" "${COMPARED[@]}"
check_mesh asan "$d/stdout" "$d.obj" "$d.ply" "$OUT/reference.obj"
d="$OUT/run-asan-threads"
run_example asan-threads env -- "$OUT/asan/reconstruct" "$OUT/test.tmw" "$OUT/input.pam" "$d.obj" --from-memory --threads 2 --seed "$SEED" --samples "$SAMPLES"
check_mesh asan-threads "$d/stdout" "$d.obj"

step "example under valgrind memcheck"
d="$OUT/run-valgrind"
run_example valgrind "${VALGRIND[@]}" -- "$OUT/plain/reconstruct" "$OUT/test.tmw" "$OUT/input.pam" "$d.obj" --ply "$d.ply" "${COMPARED[@]}"
check_mesh valgrind "$d/stdout" "$d.obj" "$d.ply" "$OUT/reference.obj"
[ ! -s "$d/stderr" ] || { cat "$d/stderr" >&2; die "valgrind: unexpected output on stderr"; }

# ---- misuse ------------------------------------------------------------------------------------
step "misuse test: plain, ASAN, valgrind"
timeout 300 "$OUT/plain/misuse" "$OUT/test.tmw" "$OUT/misuse-plain" || die "misuse (plain)"
timeout 300 "$OUT/asan/misuse" "$OUT/test.tmw" "$OUT/misuse-asan" 2> "$OUT/misuse-asan.stderr" || { cat "$OUT/misuse-asan.stderr" >&2; die "misuse (ASAN)"; }
timeout 600 "${VALGRIND[@]}" "$OUT/plain/misuse" "$OUT/test.tmw" "$OUT/misuse-valgrind" 2> "$OUT/misuse-valgrind.stderr" || { cat "$OUT/misuse-valgrind.stderr" >&2; die "misuse (valgrind)"; }

# ---- the real model, when it exists ------------------------------------------------------------
DEFAULT_MODEL="$ROOT/models/tmnet-lite-default.tmw"
if [ -f "$DEFAULT_MODEL" ]; then
  # Plain (compared with the engine) and ASAN; not under valgrind, which takes about a minute on
  # the full-size network.
  step "default model ($DEFAULT_MODEL): plain and ASAN"
  "$EXDIR/reference_obj" "$DEFAULT_MODEL" "$OUT/input.pam" "$OUT/reference-default.obj" - - 1 "$ISA"
  d="$OUT/run-default"
  run_example default env -- "$OUT/plain/reconstruct" "$DEFAULT_MODEL" "$OUT/input.pam" "$d.obj" --ply "$d.ply" --isa "$ISA" --threads 1
  check_mesh default "$d/stdout" "$d.obj" "$d.ply" "$OUT/reference-default.obj"
  d="$OUT/run-default-asan"
  run_example default-asan env -- "$OUT/asan/reconstruct" "$DEFAULT_MODEL" "$OUT/input.pam" "$d.obj" --samples 2000
  check_mesh default-asan "$d/stdout" "$d.obj"
else
  echo "(no $DEFAULT_MODEL: the real-model run is skipped)"
fi

step "C API suite passed"
