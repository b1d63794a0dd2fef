"""Real torch.save checkpoints of the full SVR_TMNet detweights, shipped as sparse skeletons.

For each variant this writes (with the installed torch) the real file under $TMNET_CKPT_DIR
(default /root/.cache/tmnet-lite/torch_ckpt/, ~78 MiB each, NOT committed), then commits
    tests/fixtures/torch_ckpt/<name>.skel         every byte of the file that is not raw storage data
    tests/fixtures/torch_ckpt/<name>.layout.json  where the storage bytes go + sha256 of the real file
tests/src/sparse.rs rebuilds the byte-identical file from detweights (no torch) and checks the sha256.

Variants:
  svr_tmnet_legacy_cuda   torch.save(..., _use_new_zipfile_serialization=False) (PyTorch <= 1.5 format,
                          what the authors' PyTorch 1.0 wrote), storage location tag 'cuda:0'
  svr_tmnet_legacy_alias  same, but estimate2 is the estimate module (shared storages, like the authors'
                          log/SVR_subnet2/network.pth: network.estimate2 = network.estimate)
  svr_tmnet_zip           default torch.save (zip, PyTorch >= 1.6), location 'cpu'
The location tag is faked by temporarily replacing torch.serialization.location_tag (the legacy saver looks
it up at call time), so no GPU is needed; the result loads with torch.load(map_location='cpu').

The layout is read back with a stub unpickler (no torch objects are built): legacy = 5 pickles
(magic, protocol, sys_info, state_dict, storage-key list) then per key: int64 LE numel + raw data;
zip = stored (uncompressed) entries '<prefix>/data/<key>'.

Usage: python3 tests/gen/torch_ckpt_fixtures.py
"""
import hashlib
import io
import json
import os
import pickle
import struct
import sys
import zipfile

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import detweights as D  # noqa: E402
import tmnet_torch as T  # noqa: E402

OUT = os.path.join(HERE, "..", "fixtures", "torch_ckpt")
CKPT_DIR = os.environ.get("TMNET_CKPT_DIR", "/root/.cache/tmnet-lite/torch_ckpt")
ELEM = {"FloatStorage": ("f32", 4), "LongStorage": ("i64", 8)}


# ---------------------------------------------------------------------------------------------- stub unpickler
class _StorageType:
    def __init__(self, name):
        self.name = name


class _TensorRef:
    def __init__(self, pid, offset, size, stride):
        self.pid, self.offset, self.size, self.stride = pid, offset, tuple(size), tuple(stride)


def _rebuild_tensor_v2(storage, offset, size, stride, *rest):
    return _TensorRef(storage, offset, size, stride)


class StubUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module == "torch._utils" and name == "_rebuild_tensor_v2":
            return _rebuild_tensor_v2
        if module == "torch" and name.endswith("Storage"):
            return _StorageType(name)
        if module == "collections" and name == "OrderedDict":
            import collections
            return collections.OrderedDict
        raise pickle.UnpicklingError("unexpected global %s.%s" % (module, name))

    def persistent_load(self, pid):
        # legacy: ('storage', type, key, location, numel, view_metadata); zip: ('storage', type, key, location, numel)
        assert pid[0] == "storage", pid
        return {"type": pid[1].name if isinstance(pid[1], _StorageType) else str(pid[1]),
                "key": pid[2], "location": pid[3], "numel": pid[4]}


def tensor_map(state):
    """storage key -> (first tensor name, dtype, numel, [all names]) from an unpickled stub state_dict."""
    m = {}
    for name, t in state.items():
        assert isinstance(t, _TensorRef), name
        assert t.offset == 0, (name, t.offset)
        k = t.pid["key"]
        dt, _ = ELEM[t.pid["type"]]
        if k in m:
            assert m[k]["numel"] == t.pid["numel"]
            m[k]["names"].append(name)
        else:
            m[k] = {"tensor": name, "dtype": dt, "numel": t.pid["numel"], "names": [name],
                    "location": t.pid["location"]}
    return m


def legacy_segments(data):
    f = io.BytesIO(data)
    magic = StubUnpickler(f).load()
    assert magic == 0x1950A86A20F9469CFC6C, magic
    assert StubUnpickler(f).load() == 1001
    StubUnpickler(f).load()  # sys_info
    state = StubUnpickler(f).load()
    keys = StubUnpickler(f).load()
    tm = tensor_map(state)
    assert sorted(tm) == sorted(keys), "storage list != storages referenced"
    segs = []
    pos = f.tell()
    for k in keys:
        (numel,) = struct.unpack_from("<q", data, pos)
        info = tm[k]
        assert numel == info["numel"], (k, numel, info)
        esz = 4 if info["dtype"] == "f32" else 8
        pos += 8
        segs.append(dict(offset=pos, length=numel * esz, storage_key=k, **info))
        pos += numel * esz
    assert pos == len(data), "trailing bytes"
    return state, segs


def zip_segments(data):
    z = zipfile.ZipFile(io.BytesIO(data))
    names = z.namelist()
    pkl = [n for n in names if n.endswith("/data.pkl")]
    assert len(pkl) == 1
    prefix = pkl[0][: -len("data.pkl")]
    state = StubUnpickler(io.BytesIO(z.read(pkl[0]))).load()
    tm = tensor_map(state)
    segs = []
    for info in z.infolist():
        if not info.filename.startswith(prefix + "data/"):
            continue
        assert info.compress_type == zipfile.ZIP_STORED
        key = info.filename[len(prefix + "data/"):]
        h = data[info.header_offset: info.header_offset + 30]
        assert h[:4] == b"PK\x03\x04"
        nlen, xlen = struct.unpack_from("<HH", h, 26)
        off = info.header_offset + 30 + nlen + xlen
        t = tm[key]
        esz = 4 if t["dtype"] == "f32" else 8
        assert info.file_size == t["numel"] * esz
        segs.append(dict(offset=off, length=info.file_size, storage_key=key, **t))
    assert sorted(s["storage_key"] for s in segs) == sorted(tm)
    return state, sorted(segs, key=lambda s: s["offset"])


# ---------------------------------------------------------------------------------------------- writers
def save(sd, path, legacy, location):
    orig = torch.serialization.location_tag
    if location != "cpu":
        torch.serialization.location_tag = lambda storage: location
    try:
        if legacy:
            torch.save(sd, path, _use_new_zipfile_serialization=False)
        else:
            torch.save(sd, path)
    finally:
        torch.serialization.location_tag = orig


def skeletonize(name, path, legacy, seed, expect_alias):
    data = open(path, "rb").read()
    state, segs = legacy_segments(data) if legacy else zip_segments(data)
    want = dict(D.state_dict(seed, T.FULL))
    assert list(state.keys()) == [k for k, _, _ in D.arch_keys(T.FULL)], "key order"
    skel = bytearray()
    pos = 0
    for s in segs:
        chunk = data[s["offset"]: s["offset"] + s["length"]]
        for n in s["names"]:
            assert chunk == D.le_bytes(want[n]), "storage %s != detweights %s" % (s["storage_key"], n)
        skel += data[pos: s["offset"]]
        pos = s["offset"] + s["length"]
    skel += data[pos:]
    n_alias = sum(len(s["names"]) - 1 for s in segs)
    assert (n_alias > 0) == expect_alias, n_alias
    layout = {
        "format": "tmnet-lite-sparse-v1",
        "file": os.path.basename(path), "file_bytes": len(data), "file_sha256": hashlib.sha256(data).hexdigest(),
        "skeleton": name + ".skel", "skeleton_bytes": len(skel), "skeleton_sha256": hashlib.sha256(skel).hexdigest(),
        "torch_version": torch.__version__, "container": "legacy" if legacy else "zip",
        "detweights": {"seed": "0x%016x" % seed, "arch": "full", "enc_width": 64, "latent": 1024},
        "tensors": len(state), "storages": len(segs), "aliased_tensors": n_alias,
        "segments": [{"offset": s["offset"], "length": s["length"], "storage_key": s["storage_key"],
                      "tensor": s["tensor"], "dtype": s["dtype"], "numel": s["numel"],
                      "location": s["location"], "aliases": s["names"][1:]} for s in segs],
    }
    os.makedirs(OUT, exist_ok=True)
    open(os.path.join(OUT, name + ".skel"), "wb").write(bytes(skel))
    with open(os.path.join(OUT, name + ".layout.json"), "w") as f:
        json.dump(layout, f, indent=0)
        f.write("\n")
    print("%-24s %9d bytes sha256 %s  skeleton %6d bytes, %d storages, %d aliased"
          % (name, len(data), layout["file_sha256"], len(skel), len(segs), n_alias))
    return layout


def check_loads(path, seed, alias):
    sd = torch.load(path, map_location="cpu", weights_only=True)
    want = dict(D.state_dict(seed, T.FULL))
    assert list(sd.keys()) == list(want.keys())
    for k, v in sd.items():
        assert np.array_equal(v.numpy(), want[k]), k
    if alias:
        assert sd["estimate.conv1.weight"].data_ptr() == sd["estimate2.conv1.weight"].data_ptr()
    m = T.SVR_TMNet(T.FULL)
    m.load_state_dict(sd)


def main():
    os.makedirs(CKPT_DIR, exist_ok=True)
    seed = D.DEFAULT_SEED
    sdw = {k: torch.from_numpy(v) for k, v in D.state_dict(seed, T.FULL)}

    model = T.SVR_TMNet(T.FULL)
    T.assert_official_keys(model)
    model.load_state_dict(sdw)
    sd = model.state_dict()  # OrderedDict with _metadata, as the authors' torch.save(network.state_dict())

    alias_model = T.SVR_TMNet(T.FULL)
    alias_model.load_state_dict(sdw)
    alias_model.estimate2 = alias_model.estimate  # train_subnet2.py:87
    sd_alias = alias_model.state_dict()
    assert list(sd_alias.keys()) == list(sd.keys())
    # the aliased checkpoint must hold the estimate values under estimate2 too: make detweights agree by
    # construction -> the alias file is checked against detweights with estimate2.* := estimate.*
    variants = [
        ("svr_tmnet_legacy_cuda", sd, True, "cuda:0", False),
        ("svr_tmnet_legacy_alias", sd_alias, True, "cuda:0", True),
        ("svr_tmnet_zip", sd, False, "cpu", False),
    ]
    for name, s, legacy, loc, alias in variants:
        path = os.path.join(CKPT_DIR, name + ".pth")
        save(s, path, legacy, loc)
        if alias:
            skeletonize_alias(name, path, seed)
        else:
            skeletonize(name, path, legacy, seed, False)
            check_loads(path, seed, False)


def skeletonize_alias(name, path, seed):
    """Alias variant: estimate2.* share estimate.* storages, so their values are detweights(estimate.*)."""
    orig = D.state_dict

    def aliased(seed_, cfg):
        out = orig(seed_, cfg)
        d = dict(out)
        return [(k, d["estimate" + k[len("estimate2"):]] if k.startswith("estimate2.") else v) for k, v in out]

    D.state_dict = aliased
    try:
        lay = skeletonize(name, path, True, seed, True)
        sd = torch.load(path, map_location="cpu", weights_only=True)
        assert sd["estimate.conv1.weight"].data_ptr() == sd["estimate2.conv1.weight"].data_ptr()
        want = dict(aliased(seed, T.FULL))
        for k, v in sd.items():
            assert np.array_equal(v.numpy(), want[k]), k
        assert lay["aliased_tensors"] == 23
    finally:
        D.state_dict = orig


if __name__ == "__main__":
    main()
