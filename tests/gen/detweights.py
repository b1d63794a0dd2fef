"""Deterministic weights ("detweights") for SVR_TMNet, reproducible without torch.

Normative spec: tests/gen/README.md, section "detweights". Rust twin: tests/src/detweights.rs.
This module needs only numpy (torch is used by callers to load the result into the model).

Run as a script to (re)write the per-tensor checksum lists that the Rust test compares against:
    python3 tests/gen/detweights.py            # -> tests/fixtures/detweights/*.tsv
"""
import hashlib
import math
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tmnet_rng import SplitMix64, fnv1a64  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURES = os.path.join(HERE, "..", "fixtures")

DEFAULT_SEED = 0x7E57_DE70_0000_0001  # detweights seed used for every committed fixture
NUM_BATCHES_TRACKED = 6185

# ---- gains and overrides (mirror of the README tables; keep in sync with tests/src/detweights.rs) ----
GAIN_STEM = 4.0                # encoder.conv1.weight (the input image is dark: 86% black pixels)
GAIN_BLOCK_CONV1 = math.sqrt(6.0)  # encoder.layerL.B.conv1.weight (He-uniform: Var = 2 / fan_in)
GAIN_BLOCK_CONV2 = 1.2         # encoder.layerL.B.conv2.weight (damped so the residual stream stays O(1))
GAIN_DOWNSAMPLE = 1.2          # encoder.layerL.0.downsample.0.weight
GAIN_FC = 2.0                  # encoder.fc.weight
GAIN_HEAD = math.sqrt(6.0)     # head conv1..conv3
XYZ_SCALE = 4.0                # head conv1.weight[:, 0:3, :] (xyz input columns): u * XYZ_SCALE
CONV4_GAIN = {                 # head conv4.weight gain (scale = gain / sqrt(fan_in))
    "decoder.0": 0.5,
    "decoder2.0": 0.25,
    "estimate": 1.5,
    "estimate2": 1.5,
    "refine": 0.15,
}
# head conv4.bias: element-wise constants (no RNG use), per architecture preset
# (preset = "full" for enc_width 64 / latent 1024, "small" for enc_width 16 / latent 64; none otherwise).
#   decoder.0: centres V1 (cancels the mean of the ReLU features seen through conv4)
#   estimate / estimate2: put the golden stage-1 / stage-2 errors across e = 0.1 / e = 0.0707
CONV4_BIAS_CONST = {
    "full": {
        "decoder.0": (-1.6, -1.4, -0.1),
        "estimate": (-1.5,),
        "estimate2": (-4.0,),
    },
    "small": {
        "decoder.0": (0.0, -0.4, 0.0),
        "estimate": (-4.25,),
        "estimate2": (-5.25,),
    },
}


def preset_of(cfg):
    if (cfg.enc_width, cfg.latent) == (64, 1024):
        return "full"
    if (cfg.enc_width, cfg.latent) == (16, 64):
        return "small"
    return None


def arch_keys(cfg):
    """[(name, shape, dtype)] in SVR_TMNet state_dict order for an ArchCfg-like object with
    enc_width, latent; derived purely from the architecture (no torch)."""
    w, lat = cfg.enc_width, cfg.latent
    c1 = 3 + lat
    head = (c1, c1 // 2, c1 // 4)
    out = []

    def bn(prefix, c):
        out.extend([(prefix + ".weight", (c,), "float32"), (prefix + ".bias", (c,), "float32"),
                    (prefix + ".running_mean", (c,), "float32"), (prefix + ".running_var", (c,), "float32"),
                    (prefix + ".num_batches_tracked", (), "int64")])

    out.append(("encoder.conv1.weight", (w, 3, 7, 7), "float32"))
    bn("encoder.bn1", w)
    inpl = w
    for li, planes in enumerate((w, 2 * w, 4 * w, 8 * w)):
        for b in range(2):
            p = "encoder.layer%d.%d" % (li + 1, b)
            cin = inpl if b == 0 else planes
            out.append((p + ".conv1.weight", (planes, cin, 3, 3), "float32"))
            bn(p + ".bn1", planes)
            out.append((p + ".conv2.weight", (planes, planes, 3, 3), "float32"))
            bn(p + ".bn2", planes)
            if b == 0 and li > 0:
                out.append((p + ".downsample.0.weight", (planes, cin, 1, 1), "float32"))
                bn(p + ".downsample.1", planes)
        inpl = planes
    out.append(("encoder.fc.weight", (lat, 8 * w), "float32"))
    out.append(("encoder.fc.bias", (lat,), "float32"))
    for h, k in (("decoder.0", 3), ("decoder2.0", 3), ("estimate", 1), ("estimate2", 1), ("refine", 2)):
        ins = (head[0], head[0], head[1], head[2])
        outs = (head[0], head[1], head[2], k)
        for i in range(4):
            out.append(("%s.conv%d.weight" % (h, i + 1), (outs[i], ins[i], 1), "float32"))
            out.append(("%s.conv%d.bias" % (h, i + 1), (outs[i],), "float32"))
        for i in range(3):
            bn("%s.bn%d" % (h, i + 1), head[i])
    return out


_BN_RE = re.compile(r"(^|\.)(bn\d+|downsample\.1)\.(weight|bias|running_mean|running_var)$")
HEAD_PREFIXES = ("decoder.0", "decoder2.0", "estimate2", "estimate", "refine")


def head_of(name):
    for h in HEAD_PREFIXES:
        if name.startswith(h + "."):
            return h
    return None


def encoder_gain(name):
    if name == "encoder.fc.weight":
        return GAIN_FC
    if name == "encoder.conv1.weight":
        return GAIN_STEM
    if name.endswith(".downsample.0.weight"):
        return GAIN_DOWNSAMPLE
    if name.endswith(".conv2.weight"):
        return GAIN_BLOCK_CONV2
    if name.endswith(".conv1.weight"):
        return GAIN_BLOCK_CONV1
    raise AssertionError(name)


def rule_for(name, shape, preset=None):
    """Returns (kind, params) -- see README 'detweights' table."""
    if name.endswith(".num_batches_tracked"):
        return ("nbt", None)
    m = _BN_RE.search(name)
    if m:
        return ("bn_" + m.group(3), None)
    h = head_of(name)
    consts = CONV4_BIAS_CONST.get(preset, {})
    if h is not None and name == h + ".conv4.bias" and h in consts:
        return ("const", consts[h])
    if len(shape) >= 2:
        fan_in = int(np.prod(shape[1:]))
        if h is None:
            gain = encoder_gain(name)
        elif name.endswith(".conv4.weight"):
            gain = CONV4_GAIN[h]
        else:
            gain = GAIN_HEAD
        scale = gain / math.sqrt(fan_in)
        if h is not None and name.endswith(".conv1.weight"):
            return ("weight_xyz", (scale, XYZ_SCALE))
        return ("weight", scale)
    return ("bias", 0.1)


def tensor_for(seed, name, shape, preset=None):
    """One tensor (numpy float32 / int64, C order) per the spec."""
    kind, p = rule_for(name, shape, preset)
    n = int(np.prod(shape)) if len(shape) else 1
    if kind == "nbt":
        return np.array(NUM_BATCHES_TRACKED, dtype=np.int64).reshape(shape)
    if kind == "const":
        assert len(p) == n, (name, p, shape)
        return np.array(p, dtype=np.float64).reshape(shape).astype(np.float32)
    rng = SplitMix64(seed ^ fnv1a64(name.encode("utf-8")))
    u = rng.next_f64_block(n) * 2.0 - 1.0
    if kind == "bn_weight":
        v = 1.0 + 0.2 * u
    elif kind == "bn_bias":
        v = 0.1 * u
    elif kind == "bn_running_mean":
        v = 0.1 * u
    elif kind == "bn_running_var":
        v = 0.75 + 0.25 * u
    elif kind == "weight":
        v = u * p
    elif kind == "weight_xyz":
        scale, xyz = p
        v = u.reshape(shape).copy()
        cols = np.zeros(shape, dtype=bool)
        cols[:, :3] = True
        v = np.where(cols, v * xyz, v * scale)
    elif kind == "bias":
        v = p * u
    else:
        raise AssertionError(kind)
    return np.asarray(v, dtype=np.float64).reshape(shape).astype(np.float32)


def state_dict(seed, cfg):
    """[(name, ndarray)] in state_dict order."""
    preset = preset_of(cfg)
    return [(name, tensor_for(seed, name, shape, preset)) for name, shape, _ in arch_keys(cfg)]


def le_bytes(a):
    a = np.ascontiguousarray(a)
    return a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()


def checksum_lines(seed, cfg):
    lines = []
    for name, a in state_dict(seed, cfg):
        shape = "x".join(str(s) for s in a.shape) if a.ndim else "scalar"
        lines.append("%s\t%s\t%s\t%s" % (name, shape, a.dtype.name, hashlib.sha256(le_bytes(a)).hexdigest()))
    return lines


def write_checksums(seed, cfg, tag):
    d = os.path.join(FIXTURES, "detweights")
    os.makedirs(d, exist_ok=True)
    path = os.path.join(d, "checksums_%s_seed%016x.tsv" % (tag, seed))
    with open(path, "w") as f:
        f.write("# detweights (tests/gen/README.md) seed=0x%016x arch=%s enc_width=%d latent=%d\n"
                % (seed, tag, cfg.enc_width, cfg.latent))
        f.write("# name\tshape\tdtype\tsha256(little-endian bytes)\n")
        for line in checksum_lines(seed, cfg):
            f.write(line + "\n")
    return path


if __name__ == "__main__":
    from tmnet_torch import FULL, SMALL, read_key_list
    assert [(n, s, d) for n, s, d in arch_keys(FULL)] == read_key_list(), "arch_keys != svr_tmnet_keys.txt"
    for cfg, tag in ((FULL, "full"), (SMALL, "small")):
        p = write_checksums(DEFAULT_SEED, cfg, tag)
        print("wrote", os.path.relpath(p, os.path.join(HERE, "..", "..")))
    # a second seed for the small arch, so the Rust test also covers seed mixing
    p = write_checksums(1, SMALL, "small")
    print("wrote", os.path.relpath(p, os.path.join(HERE, "..", "..")))
    # an architecture without a preset (no conv4.bias constants)
    from tmnet_torch import ArchCfg
    p = write_checksums(2, ArchCfg(enc_width=8, latent=32), "custom_w8_l32")
    print("wrote", os.path.relpath(p, os.path.join(HERE, "..", "..")))
