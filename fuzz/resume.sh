#!/usr/bin/env bash
# Resume fuzz targets from their committed corpora, one after another, with the flags of
# docs/security.md, and print each run's final libFuzzer statistics.
#
#   bash fuzz/resume.sh weights=1500 checkpoint=1500 ...   # target=seconds
#   bash fuzz/resume.sh all=300                            # every target, 300 s each
#   bash fuzz/resume.sh --parallel weights=1800 image=1800  # the targets at the same time
#
# Logs: $FUZZ_LOG_DIR (default ~/.cache/tmnet-lite/logs/fuzz), one file per target and run.
# Needs nightly and cargo-fuzz (`cargo install cargo-fuzz`). Crashes land in fuzz/artifacts/.
set -euo pipefail
cd "$(dirname "$0")"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/tmnet-lite/target-fuzz}"
log_dir="${FUZZ_LOG_DIR:-$HOME/.cache/tmnet-lite/logs/fuzz}"
mkdir -p "$log_dir"

flags_for() {
    case "$1" in
        weights) echo "-max_len=32768" ;;
        checkpoint | safetensors) echo "-max_len=131072" ;;
        image) echo "-max_len=4096" ;;
        pipeline) echo "-max_len=2048 -len_control=0" ;;
        *) echo "unknown target '$1' (weights, checkpoint, safetensors, image, pipeline)" >&2; return 1 ;;
    esac
}

parallel=0
if [ "${1:-}" = --parallel ]; then parallel=1; shift; fi
jobs=()
for arg in "$@"; do
    t="${arg%%=*}" s="${arg#*=}"
    if [ "$t" = all ]; then
        for x in weights checkpoint safetensors image pipeline; do jobs+=("$x=$s"); done
    else
        flags_for "$t" >/dev/null
        jobs+=("$arg")
    fi
done
[ ${#jobs[@]} -gt 0 ] || { sed -n 2,9p "$0"; exit 2; }

# The large seeds are not committed (docs/security.md): write them back first.
cargo +nightly run -q --release --bin make-seeds
cargo +nightly fuzz build

run_one() { # target seconds log
    # shellcheck disable=SC2046
    cargo +nightly fuzz run "$1" "corpus/$1" -- -max_total_time="$2" -timeout=10 -rss_limit_mb=2048 \
        $(flags_for "$1") -print_final_stats=1 >"$3" 2>&1 || { echo "   $1 stopped with status $? (see $3)"; }
}
report() { # target log
    echo "== $1 ($2)"
    grep -E "^(stat::number_of_executed_units|stat::average_exec_per_sec|stat::new_units_added|stat::peak_rss_mb)|Done [0-9]+ runs|cov: " "$2" | tail -n 5 | sed 's/^/   /'
    ls "artifacts/$1" 2>/dev/null | sed 's/^/   artifact: /' || true
}

logs=()
for job in "${jobs[@]}"; do
    t="${job%%=*}" s="${job#*=}"
    log="$log_dir/$t-$(date -u +%Y%m%dT%H%M%S).log"
    logs+=("$t=$log")
    if [ "$parallel" = 1 ]; then
        echo "== $t for $s s -> $log (in parallel)"
        run_one "$t" "$s" "$log" &
    else
        echo "== $t for $s s -> $log"
        run_one "$t" "$s" "$log"
        report "$t" "$log"
    fi
done
if [ "$parallel" = 1 ]; then
    wait
    for tl in "${logs[@]}"; do report "${tl%%=*}" "${tl#*=}"; done
fi
