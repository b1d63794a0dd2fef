#!/usr/bin/env bash
# Peak resident set size of `tmnet-lite reconstruct` for the worst accepted input of each kind
# (docs/security.md, "Peak memory by input kind"). Prints a Markdown table.
#
#   bash scripts/peak-memory.sh [TMNET_LITE_BINARY]      # default: target/release/tmnet-lite
#
# Needs GNU time (/usr/bin/time) and python3 (the inputs are generated with the standard library;
# the JPEG row also needs Pillow and is skipped without it). The inputs go to a temporary folder
# that is removed afterwards (about 600 MB at the peak).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-target/release/tmnet-lite}
[ -x "$BIN" ] || { echo "no $BIN: cargo build --release -p tmnet-lite-cli" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "needs GNU time (/usr/bin/time; Debian package 'time')" >&2; exit 2; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT

python3 - "$T" <<'EOF'
import os, random, struct, sys, zlib
t = sys.argv[1]

def png(path, w, h):
    # A flat grey RGB image of w x h pixels (the largest the core accepts is 2^26 pixels).
    row = b"\x00" + b"\xc8" * (3 * w)
    z = zlib.compressobj(9)
    data = b"".join(z.compress(row) for _ in range(h)) + z.flush()
    def chunk(k, d):
        return struct.pack(">I", len(d)) + k + d + struct.pack(">I", zlib.crc32(k + d) & 0xffffffff)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                + chunk(b"IDAT", data) + chunk(b"IEND", b""))

png(os.path.join(t, "8192.png"), 8192, 8192)
try:
    from PIL import Image
    Image.new("RGB", (8192, 8192), (200, 200, 200)).save(os.path.join(t, "8192.jpg"), quality=10)
except ImportError:
    pass

rng = random.Random(1)
n = 1_000_000  # the default --max-points
pts = [(rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4)) for _ in range(n)]
with open(os.path.join(t, "cloud.ply"), "wb") as f:
    f.write(b"ply\nformat binary_little_endian 1.0\nelement vertex %d\n"
            b"property float x\nproperty float y\nproperty float z\nend_header\n" % n)
    f.write(b"".join(struct.pack("<3f", *p) for p in pts))
# The same points as text, each line padded so that the file is just under the 256 MiB limit.
pad = " " * ((256 << 20) // n - 34)
with open(os.path.join(t, "cloud.xyz"), "w") as f:
    for p in pts:
        f.write("%.6f %.6f %.6f%s\n" % (p[0], p[1], p[2], pad))
EOF

row() { # label, then the command
    local label=$1; shift
    if ! /usr/bin/time -o "$T/time" -f "%M %e" "$@" >/dev/null 2>"$T/err"; then
        echo "| $label | failed: $(tail -1 "$T/err") | |"; return
    fi
    read -r kb secs <"$T/time"
    printf '| %s | %s KB (%s MB) | %s s |\n' "$label" "$kb" "$((kb / 1024))" "$secs"
}

AE=models/tmnet-lite-ae.tmw
echo "| input (\`tmnet-lite reconstruct\`, $(basename "$BIN"), $(nproc) cores) | peak RSS | wall |"
echo "|---|---:|---:|"
row "examples/images/chair.png (137 x 137), bundled model" "$BIN" reconstruct examples/images/chair.png -o "$T/m.obj" -q
row "8192 x 8192 PNG (2^26 pixels, the core's limit)" "$BIN" reconstruct "$T/8192.png" -o "$T/m.obj" -q
[ -f "$T/8192.jpg" ] && row "8192 x 8192 JPEG" "$BIN" reconstruct "$T/8192.jpg" -o "$T/m.obj" -q
row "1,000,000 points, binary PLY (12 MB), $AE" "$BIN" reconstruct --points "$T/cloud.ply" --model "$AE" -o "$T/m.obj" -q
row "1,000,000 points, XYZ text padded to 256 MiB (the file limit)" "$BIN" reconstruct --points "$T/cloud.xyz" --model "$AE" -o "$T/m.obj" -q
row "--closed --closed-depth 8 --closed-samples 10000000 (worst accepted)" "$BIN" reconstruct examples/images/chair.png -o "$T/m.obj" -q --closed --closed-depth 8 --closed-samples 10000000
