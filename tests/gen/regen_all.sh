#!/usr/bin/env bash
# Regenerates every committed fixture under tests/fixtures/ (needs python3 with torch + numpy, and the
# shared data at $TMNET_SHARED, default /work/shared). Then re-run: cargo test -p tmnet-lite-tests
set -euo pipefail
cd "$(dirname "$0")"
python3 tmnet_torch.py             # key-list self-check (svr_tmnet_keys.txt)
python3 detweights.py              # tests/fixtures/detweights/*.tsv
python3 make_golden.py             # tests/fixtures/golden/{encoder,heads}_*.{json,bin}
python3 make_golden_ae.py          # tests/fixtures/golden/ae_small.{json,bin} (PointNet autoencoder)
python3 reference_pipeline.py      # tests/fixtures/golden/{pipeline_*,prune_cases,template}.{json,bin}
python3 torch_ckpt_fixtures.py     # tests/fixtures/torch_ckpt/*.{skel,layout.json} (+ real .pth in $TMNET_CKPT_DIR)
python3 mobilenet_checksums.py     # tests/fixtures/mobilenetv2_checksums.tsv
