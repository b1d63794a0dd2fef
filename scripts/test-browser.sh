#!/usr/bin/env bash
# Browser suite: builds the demo (scripts/web.sh --build-only), serves it from a local static server
# and drives it with headless Chromium (playwright-core, the system /usr/bin/chromium; no browser is
# ever downloaded): a sample image in, the native face count out, canvas not blank, screenshot.
# Installs chromium (Debian) and web/node_modules (npm ci) when missing.
# Output (screenshots, downloads): $TMNET_BROWSER_OUT or target/browser-test/.
set -euo pipefail
source "$(dirname "$0")/lib-wasm.sh"
cd "$ROOT"
export CARGO_TERM_COLOR=never

CHROMIUM="${CHROMIUM:-/usr/bin/chromium}"
if [ ! -x "$CHROMIUM" ]; then
  apt_ensure chromium chromium || die "chromium is needed (Debian: apt-get install -y chromium)"
  CHROMIUM="$(command -v chromium)"
fi
command -v node >/dev/null || die "node is needed (Debian: apt-get install nodejs npm)"
ensure_web_node_modules
build_demo

OUT="${TMNET_BROWSER_OUT:-$ROOT/target/browser-test}"
log "headless Chromium: $("$CHROMIUM" --version 2>/dev/null | head -n1)"
CHROMIUM="$CHROMIUM" node "$ROOT/web/test/browser.test.mjs" --out "$OUT"
