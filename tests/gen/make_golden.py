"""Golden encoder / head outputs for SVR_TMNet with detweights (eval mode, float32, CPU).

Writes tests/fixtures/golden/{encoder_full,encoder_small,encoder_small_adaptive,heads_full,heads_small}.{json,bin}
(bundle format: tests/gen/bundle.py). Usage: python3 tests/gen/make_golden.py
"""
import os
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import detweights as D  # noqa: E402
import tmnet_torch as T  # noqa: E402
from bundle import write_bundle  # noqa: E402
from tmnet_rng import SplitMix64, fnv1a64  # noqa: E402

GOLDEN = os.path.join(HERE, "..", "fixtures", "golden")
INPUT = os.path.join(T.REF, "p2m_sample_1a0bc9ab_00_tmnet_input.npy")
POINTS_TAG = b"tmnet-lite/golden/points37"
GEN = "tests/gen/make_golden.py"


def points37():
    """37 points: SplitMix64 state fnv1a64("tmnet-lite/golden/points37"), 111 draws u = next_f64()*2-1 in
    C order of [37,3], p = float32(1.25 * u) (computed in f64, rounded once)."""
    u = SplitMix64(fnv1a64(POINTS_TAG)).next_f64_block(37 * 3) * 2.0 - 1.0
    return (1.25 * u).reshape(37, 3).astype(np.float32)


def load_model(cfg):
    m = T.SVR_TMNet(cfg).eval()
    m.load_state_dict({k: torch.from_numpy(v) for k, v in D.state_dict(D.DEFAULT_SEED, cfg)})
    return m


def encoder_bundle(name, cfg, x, include_input, input_desc):
    m = load_model(cfg)
    taps = {}
    with torch.no_grad():
        z = m.encode(torch.from_numpy(x)[None], taps)[0]
    arrays = []
    meta = {"arch": {"enc_width": cfg.enc_width, "latent": cfg.latent, "pool": cfg.pool},
            "detweights_seed": "0x%016x" % D.DEFAULT_SEED, "input": input_desc,
            "input_shape": list(x.shape), "taps": {}}
    if include_input:
        arrays.append(("input", x))
    arrays.append(("z", z.numpy()))
    for k in ("stem", "layer1", "layer2", "layer3", "layer4"):
        t = taps[k][0]
        a = t.numpy()
        meta["taps"][k] = {"shape": list(a.shape), "sum_f64": float(a.astype(np.float64).sum()),
                           "abs_sum_f64": float(np.abs(a.astype(np.float64)).sum()),
                           "min": float(a.min()), "max": float(a.max())}
        arrays.append((k + ".first64", a.reshape(-1)[:64].copy()))
        arrays.append((k + ".channel_mean", t.mean(dim=(1, 2)).numpy()))  # torch f32 mean per channel
    arrays.append(("layer4", taps["layer4"][0].numpy()))
    arrays.append(("pooled", taps["pooled"][0].numpy()))
    meta["z_sum_f64"] = float(z.numpy().astype(np.float64).sum())
    meta["notes"] = ("stem = maxpool(relu(bn1(conv1(x)))); layerN = output of encoder.layerN; "
                     "*.first64 = first 64 values of the C-order [C,H,W] map; *.channel_mean = torch mean over H,W; "
                     "pooled = avgpool output [8*enc_width]; z = fc output [latent]")
    idx = write_bundle(GOLDEN, name, arrays, meta, GEN)
    print("%-24s z[0:4]=%s |z|max=%.4f  %7d bytes  sha256 %s" % (name, np.round(z.numpy()[:4], 5), float(z.abs().max()),
                                                                 idx["blob_bytes"], idx["blob_sha256"][:16]))
    return m, z


def heads_bundle(name, m, z, cfg):
    P = points37()
    arrays = [("points", P), ("z", z.numpy())]
    meta = {"arch": {"enc_width": cfg.enc_width, "latent": cfg.latent},
            "detweights_seed": "0x%016x" % D.DEFAULT_SEED,
            "points": "37x3 f32: SplitMix64(fnv1a64('tmnet-lite/golden/points37')), p = f32(1.25*(2*next_f64()-1)), C order",
            "notes": "<head>.pre = conv4 output (before tanh/sigmoid) [37,K]; <head>.out = head output [37,K]; "
                     "input y = cat(points^T, z) (xyz channels first). decoder2.0.out is the raw offset "
                     "(generate.py adds the input points)."}
    with torch.no_grad():
        for h in T.HEADS:
            pre = m.run_head(h, z, torch.from_numpy(P), pre=True).numpy()
            out = m.run_head(h, z, torch.from_numpy(P)).numpy()
            arrays += [(h + ".pre", pre), (h + ".out", out)]
    idx = write_bundle(GOLDEN, name, arrays, meta, GEN)
    print("%-24s %7d bytes  sha256 %s" % (name, idx["blob_bytes"], idx["blob_sha256"][:16]))


def main():
    torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))
    x = np.load(INPUT)
    assert x.shape == (3, 224, 224) and x.dtype == np.float32
    T.assert_official_keys(T.SVR_TMNet(T.FULL))
    m, z = encoder_bundle("encoder_full", T.FULL, x, True, "p2m_sample_1a0bc9ab_00_tmnet_input.npy [3,224,224]")
    heads_bundle("heads_full", m, z, T.FULL)
    m, z = encoder_bundle("encoder_small", T.SMALL, x, False,
                          "p2m_sample_1a0bc9ab_00_tmnet_input.npy [3,224,224] (tensor 'input' of encoder_full)")
    heads_bundle("heads_small", m, z, T.SMALL)
    xs = np.ascontiguousarray(x[:, ::2, ::2])
    encoder_bundle("encoder_small_adaptive", T.ArchCfg(16, 64, "adaptive"), xs, False,
                   "encoder_full 'input'[:, ::2, ::2] -> [3,112,112]; adaptive (global) average pool")


if __name__ == "__main__":
    main()
